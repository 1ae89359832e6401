//! The study server's database (SQLite through rusqlite, bundled; WAL, `synchronous = FULL`):
//! one row per web session (its token, slot, schedule, link parameters, state), one per
//! stored trial (the `TrialRecord` as JSON, keyed by session and trial index), one per answered
//! questionnaire (its CSV cells). A write returns only once SQLite has committed it, so the
//! server acknowledges nothing that a crash could lose; nothing stored is ever overwritten.
//! [`SqliteStore`] is a session's storage behind the runner's [`SessionStore`] trait.

use std::sync::{Arc, Mutex};

use protocols::Protocol;
use protocols::questionnaire::{Answer, Questionnaire};
use protocols::record::TrialRecord;
use protocols::schedule::Schedule;
use rusqlite::{Connection, OptionalExtension, params};

use crate::runner::store::SessionStore;

/// The database, shared by the server's requests (one connection: SQLite serialises writers).
#[derive(Clone)]
pub struct Database {
    connection: Arc<Mutex<Connection>>,
}

impl std::fmt::Debug for Database {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Database")
    }
}

/// Why the database refused or failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DbError {
    #[error("the study database: {0}")]
    Sql(String),
    #[error(
        "the study database belongs to study `{found}` (protocol {found_sha}); this protocol is `{expected}` ({expected_sha})"
    )]
    OtherStudy {
        found: String,
        found_sha: String,
        expected: String,
        expected_sha: String,
    },
    #[error(
        "trial {index} is stored already with other answers; stored rows are never overwritten"
    )]
    Conflict { index: usize },
}

impl From<rusqlite::Error> for DbError {
    fn from(e: rusqlite::Error) -> Self {
        DbError::Sql(e.to_string())
    }
}

/// A web session as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionRow {
    pub token: String,
    pub participant_id: String,
    /// The participant index whose schedule it runs (0-based; a returned slot is reused).
    pub slot: u32,
    pub created_utc: String,
    pub schedule: Schedule,
    /// The study link's URL parameters (`PROLIFIC_PID`, …), as given.
    pub link: std::collections::BTreeMap<String, String>,
    pub state: SessionState,
    /// Unix seconds of the last request or heartbeat.
    pub seen_s: f64,
    pub consent: Option<(String, String)>,
}

/// Where a web session is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SessionState {
    Active,
    Completed,
    /// The participant did not agree to the consent.
    Declined,
    /// The stimuli did not load within the protocol's budget (`slow_preload = "end"`).
    PreloadFailed,
    /// No heartbeat for longer than the slot's time: its slot went to someone else.
    Returned,
}

impl SessionState {
    pub fn as_str(self) -> &'static str {
        match self {
            SessionState::Active => "active",
            SessionState::Completed => "completed",
            SessionState::Declined => "declined",
            SessionState::PreloadFailed => "preload_failed",
            SessionState::Returned => "returned",
        }
    }

    fn parse(text: &str) -> Self {
        match text {
            "completed" => SessionState::Completed,
            "declined" => SessionState::Declined,
            "preload_failed" => SessionState::PreloadFailed,
            "returned" => SessionState::Returned,
            _ => SessionState::Active,
        }
    }
}

impl Database {
    /// Opens (or creates) the database of `protocol`'s study at `path`; a database of another
    /// study or protocol version is refused.
    pub fn open(path: &std::path::Path, protocol: &Protocol) -> Result<Self, DbError> {
        let connection = Connection::open(path)?;
        connection.pragma_update(None, "journal_mode", "WAL")?;
        connection.pragma_update(None, "synchronous", "FULL")?;
        connection.busy_timeout(std::time::Duration::from_secs(5))?;
        connection.execute_batch(
            "CREATE TABLE IF NOT EXISTS study (key TEXT PRIMARY KEY, value TEXT NOT NULL);
             CREATE TABLE IF NOT EXISTS sessions (
                 token TEXT PRIMARY KEY,
                 participant_id TEXT NOT NULL UNIQUE,
                 slot INTEGER NOT NULL,
                 created_utc TEXT NOT NULL,
                 schedule TEXT NOT NULL,
                 link TEXT NOT NULL,
                 link_key TEXT,
                 state TEXT NOT NULL,
                 seen_s REAL NOT NULL,
                 consent_utc TEXT,
                 consent_sha256 TEXT);
             CREATE INDEX IF NOT EXISTS sessions_link_key ON sessions (link_key);
             CREATE TABLE IF NOT EXISTS trials (
                 token TEXT NOT NULL,
                 trial_index INTEGER NOT NULL,
                 record TEXT NOT NULL,
                 PRIMARY KEY (token, trial_index));
             CREATE TABLE IF NOT EXISTS trial_logs (
                 token TEXT NOT NULL,
                 trial_index INTEGER NOT NULL,
                 frames TEXT,
                 page_events TEXT NOT NULL,
                 PRIMARY KEY (token, trial_index));
             CREATE TABLE IF NOT EXISTS environments (
                 token TEXT NOT NULL,
                 at_utc TEXT NOT NULL,
                 environment TEXT NOT NULL);
             CREATE TABLE IF NOT EXISTS questionnaires (
                 token TEXT NOT NULL,
                 questionnaire TEXT NOT NULL,
                 cells TEXT NOT NULL,
                 completed_utc TEXT NOT NULL,
                 PRIMARY KEY (token, questionnaire));",
        )?;
        let stored: Option<(String, String)> = connection
            .query_row(
                "SELECT (SELECT value FROM study WHERE key = 'study_id'),
                        (SELECT value FROM study WHERE key = 'protocol_sha256')",
                [],
                |row| {
                    Ok((
                        row.get::<_, Option<String>>(0)?,
                        row.get::<_, Option<String>>(1)?,
                    ))
                },
            )
            .map(|(a, b)| a.zip(b))?;
        match stored {
            None => {
                connection.execute(
                    "INSERT INTO study (key, value) VALUES ('study_id', ?1), ('protocol_sha256', ?2)",
                    params![protocol.study.id, protocol.sha256],
                )?;
            }
            Some((found, found_sha))
                if found != protocol.study.id || found_sha != protocol.sha256 =>
            {
                return Err(DbError::OtherStudy {
                    found,
                    found_sha,
                    expected: protocol.study.id.clone(),
                    expected_sha: protocol.sha256.clone(),
                });
            }
            Some(_) => {}
        }
        Ok(Self {
            connection: Arc::new(Mutex::new(connection)),
        })
    }

    fn with<T>(&self, f: impl FnOnce(&Connection) -> Result<T, DbError>) -> Result<T, DbError> {
        let connection = self
            .connection
            .lock()
            .map_err(|_| DbError::Sql("a request failed while holding the database".into()))?;
        f(&connection)
    }

    /// The lowest slot no active or finished session holds, after returning the slots of
    /// active sessions not seen for `slot_timeout_s` (they become `returned`).
    pub fn free_slot(&self, now_s: f64, slot_timeout_s: f64) -> Result<u32, DbError> {
        self.with(|c| {
            c.execute(
                "UPDATE sessions SET state = 'returned' WHERE state = 'active' AND seen_s < ?1",
                params![now_s - slot_timeout_s],
            )?;
            let mut statement =
                c.prepare("SELECT slot FROM sessions WHERE state != 'returned' ORDER BY slot")?;
            let held: Vec<u32> = statement
                .query_map([], |row| row.get(0))?
                .collect::<Result<_, _>>()?;
            Ok((0u32..)
                .find(|s| held.binary_search(s).is_err())
                .unwrap_or(0))
        })
    }

    /// Stores a new session; `link_key` identifies the participant for single-use links.
    pub fn insert_session(&self, row: &SessionRow, link_key: Option<&str>) -> Result<(), DbError> {
        let schedule =
            serde_json::to_string(&row.schedule).map_err(|e| DbError::Sql(e.to_string()))?;
        let link = serde_json::to_string(&row.link).map_err(|e| DbError::Sql(e.to_string()))?;
        self.with(|c| {
            c.execute(
                "INSERT INTO sessions (token, participant_id, slot, created_utc, schedule, link, link_key, state, seen_s)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)",
                params![
                    row.token,
                    row.participant_id,
                    row.slot,
                    row.created_utc,
                    schedule,
                    link,
                    link_key,
                    row.state.as_str(),
                    row.seen_s
                ],
            )?;
            Ok(())
        })
    }

    /// The number of sessions ever started (the next participant id's serial).
    pub fn session_count(&self) -> Result<u32, DbError> {
        self.with(|c| Ok(c.query_row("SELECT COUNT(*) FROM sessions", [], |r| r.get(0))?))
    }

    /// The session a single-use link's participant already has.
    pub fn session_of_link(&self, link_key: &str) -> Result<Option<String>, DbError> {
        self.with(|c| {
            Ok(c.query_row(
                "SELECT token FROM sessions WHERE link_key = ?1 ORDER BY created_utc LIMIT 1",
                params![link_key],
                |r| r.get(0),
            )
            .optional()?)
        })
    }

    pub fn session(&self, token: &str) -> Result<Option<SessionRow>, DbError> {
        self.with(|c| {
            let row = c
                .query_row(
                    "SELECT token, participant_id, slot, created_utc, schedule, link, state, seen_s, consent_utc, consent_sha256
                     FROM sessions WHERE token = ?1",
                    params![token],
                    |r| {
                        Ok((
                            r.get::<_, String>(0)?,
                            r.get::<_, String>(1)?,
                            r.get::<_, u32>(2)?,
                            r.get::<_, String>(3)?,
                            r.get::<_, String>(4)?,
                            r.get::<_, String>(5)?,
                            r.get::<_, String>(6)?,
                            r.get::<_, f64>(7)?,
                            r.get::<_, Option<String>>(8)?,
                            r.get::<_, Option<String>>(9)?,
                        ))
                    },
                )
                .optional()?;
            let Some((token, participant_id, slot, created_utc, schedule, link, state, seen_s, cu, cs)) = row
            else {
                return Ok(None);
            };
            Ok(Some(SessionRow {
                token,
                participant_id,
                slot,
                created_utc,
                schedule: serde_json::from_str(&schedule).map_err(|e| DbError::Sql(e.to_string()))?,
                link: serde_json::from_str(&link).map_err(|e| DbError::Sql(e.to_string()))?,
                state: SessionState::parse(&state),
                seen_s,
                consent: cu.zip(cs),
            }))
        })
    }

    /// Every session's token, in the order they started.
    pub fn tokens(&self) -> Result<Vec<String>, DbError> {
        self.with(|c| {
            let mut statement = c.prepare("SELECT token FROM sessions ORDER BY rowid")?;
            let tokens = statement
                .query_map([], |r| r.get(0))?
                .collect::<Result<_, _>>()?;
            Ok(tokens)
        })
    }

    /// Marks a session seen now, and active again if its slot had been returned; `false`:
    /// there is no such session.
    pub fn seen(&self, token: &str, now_s: f64) -> Result<bool, DbError> {
        self.with(|c| {
            let changed = c.execute(
                "UPDATE sessions SET seen_s = ?2, state = CASE state WHEN 'returned' THEN 'active' ELSE state END WHERE token = ?1",
                params![token, now_s],
            )?;
            Ok(changed > 0)
        })
    }

    pub fn set_state(&self, token: &str, state: SessionState) -> Result<(), DbError> {
        self.with(|c| {
            c.execute(
                "UPDATE sessions SET state = ?2 WHERE token = ?1",
                params![token, state.as_str()],
            )?;
            Ok(())
        })
    }

    /// Session counts by state.
    pub fn progress(&self) -> Result<std::collections::BTreeMap<String, u32>, DbError> {
        self.with(|c| {
            let mut statement = c.prepare("SELECT state, COUNT(*) FROM sessions GROUP BY state")?;
            let counts = statement
                .query_map([], |r| Ok((r.get::<_, String>(0)?, r.get::<_, u32>(1)?)))?
                .collect::<Result<_, _>>()?;
            Ok(counts)
        })
    }

    /// A trial's frame log and page events, once (a retried trial keeps the first).
    pub fn insert_trial_log(
        &self,
        token: &str,
        index: usize,
        frames: Option<&super::drive::FrameLog>,
        page_events: &[super::drive::PageHappening],
    ) -> Result<(), DbError> {
        let frames = frames
            .map(serde_json::to_string)
            .transpose()
            .map_err(|e| DbError::Sql(e.to_string()))?;
        let page_events =
            serde_json::to_string(page_events).map_err(|e| DbError::Sql(e.to_string()))?;
        self.with(|c| {
            c.execute(
                "INSERT OR IGNORE INTO trial_logs (token, trial_index, frames, page_events) VALUES (?1, ?2, ?3, ?4)",
                params![token, index, frames, page_events],
            )?;
            Ok(())
        })
    }

    /// A session's trial logs: (trial index, frame log, page events), in trial order.
    pub fn trial_logs(&self, token: &str) -> Result<Vec<TrialLog>, DbError> {
        self.with(|c| {
            let mut statement = c.prepare(
                "SELECT trial_index, frames, page_events FROM trial_logs WHERE token = ?1 ORDER BY trial_index",
            )?;
            let rows: Vec<(usize, Option<String>, String)> = statement
                .query_map(params![token], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))?
                .collect::<Result<_, _>>()?;
            rows.into_iter()
                .map(|(index, frames, events)| {
                    let json = |e: serde_json::Error| DbError::Sql(e.to_string());
                    Ok(TrialLog {
                        index,
                        frames: frames.map(|f| serde_json::from_str(&f)).transpose().map_err(json)?,
                        page_events: serde_json::from_str(&events).map_err(json)?,
                    })
                })
                .collect()
        })
    }

    /// Appends what a page load said of its browser (a reload adds another).
    pub fn insert_environment(
        &self,
        token: &str,
        at_utc: &str,
        environment: &str,
    ) -> Result<(), DbError> {
        self.with(|c| {
            c.execute(
                "INSERT INTO environments (token, at_utc, environment) VALUES (?1, ?2, ?3)",
                params![token, at_utc, environment],
            )?;
            Ok(())
        })
    }

    /// A session's environments: (UTC, JSON), in the order the page loads sent them.
    pub fn environments(&self, token: &str) -> Result<Vec<(String, String)>, DbError> {
        self.with(|c| {
            let mut statement = c.prepare(
                "SELECT at_utc, environment FROM environments WHERE token = ?1 ORDER BY rowid",
            )?;
            let rows = statement
                .query_map(params![token], |r| Ok((r.get(0)?, r.get(1)?)))?
                .collect::<Result<_, _>>()?;
            Ok(rows)
        })
    }

    /// A session's stored trials, in trial order.
    pub fn trials(&self, token: &str) -> Result<Vec<TrialRecord>, DbError> {
        self.with(|c| {
            let mut statement =
                c.prepare("SELECT record FROM trials WHERE token = ?1 ORDER BY trial_index")?;
            let rows: Vec<String> = statement
                .query_map(params![token], |r| r.get(0))?
                .collect::<Result<_, _>>()?;
            rows.iter()
                .map(|r| serde_json::from_str(r).map_err(|e| DbError::Sql(e.to_string())))
                .collect()
        })
    }

    /// A session's answered questionnaires, in the order they were answered.
    pub fn questionnaires(&self, token: &str) -> Result<Vec<StoredQuestionnaire>, DbError> {
        self.with(|c| {
            let mut statement = c.prepare(
                "SELECT questionnaire, cells, completed_utc FROM questionnaires WHERE token = ?1 ORDER BY rowid",
            )?;
            let rows: Vec<(String, String, String)> = statement
                .query_map(params![token], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))?
                .collect::<Result<_, _>>()?;
            rows.into_iter()
                .map(|(id, cells, completed_utc)| {
                    Ok(StoredQuestionnaire {
                        id,
                        cells: serde_json::from_str(&cells)
                            .map_err(|e| DbError::Sql(e.to_string()))?,
                        completed_utc,
                    })
                })
                .collect()
        })
    }
}

/// A trial's frame log and page events as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialLog {
    pub index: usize,
    pub frames: Option<super::drive::FrameLog>,
    pub page_events: Vec<super::drive::PageHappening>,
}

/// A questionnaire's answers as stored: per field its CSV cell (`Answer::to_cell`).
#[derive(Debug, Clone, PartialEq)]
pub struct StoredQuestionnaire {
    pub id: String,
    pub cells: Vec<Option<String>>,
    pub completed_utc: String,
}

/// One web session's storage, as the runner uses it.
#[derive(Debug)]
pub struct SqliteStore {
    db: Database,
    token: String,
    recorded: usize,
}

impl SqliteStore {
    /// The store of session `token`, knowing its stored trials.
    pub fn open(db: Database, token: &str) -> Result<Self, DbError> {
        let recorded = db.with(|c| {
            Ok(c.query_row(
                "SELECT COUNT(*) FROM trials WHERE token = ?1",
                params![token],
                |r| r.get::<_, usize>(0),
            )?)
        })?;
        Ok(Self {
            db,
            token: token.to_owned(),
            recorded,
        })
    }
}

impl SessionStore for SqliteStore {
    type Error = DbError;

    fn recorded_trials(&self) -> usize {
        self.recorded
    }

    /// Appends a row; the same row again is a no-op (a retried request), another row for a
    /// stored index is refused.
    fn append(&mut self, record: &TrialRecord) -> Result<(), DbError> {
        let json = serde_json::to_string(record).map_err(|e| DbError::Sql(e.to_string()))?;
        let index = record.trial_index;
        self.db.with(|c| {
            let inserted = c.execute(
                "INSERT OR IGNORE INTO trials (token, trial_index, record) VALUES (?1, ?2, ?3)",
                params![self.token, index, json],
            )?;
            if inserted == 0 {
                let stored: String = c.query_row(
                    "SELECT record FROM trials WHERE token = ?1 AND trial_index = ?2",
                    params![self.token, index],
                    |r| r.get(0),
                )?;
                if stored != json {
                    return Err(DbError::Conflict { index });
                }
            }
            Ok(())
        })?;
        self.recorded = self.recorded.max(index + 1);
        Ok(())
    }

    fn record_consent(&mut self, given_utc: &str, text_sha256: &str) -> Result<(), DbError> {
        self.db.with(|c| {
            // An earlier agreement stands.
            c.execute(
                "UPDATE sessions SET consent_utc = ?2, consent_sha256 = ?3 WHERE token = ?1 AND consent_utc IS NULL",
                params![self.token, given_utc, text_sha256],
            )?;
            Ok(())
        })
    }

    fn record_questionnaire(
        &mut self,
        _protocol: &Protocol,
        questionnaire: &Questionnaire,
        answers: &[Option<Answer>],
        completed_utc: &str,
    ) -> Result<(), DbError> {
        let cells: Vec<Option<String>> = answers
            .iter()
            .map(|a| a.as_ref().map(Answer::to_cell))
            .collect();
        let cells = serde_json::to_string(&cells).map_err(|e| DbError::Sql(e.to_string()))?;
        self.db.with(|c| {
            c.execute(
                "INSERT INTO questionnaires (token, questionnaire, cells, completed_utc) VALUES (?1, ?2, ?3, ?4)",
                params![self.token, questionnaire.id, cells, completed_utc],
            )?;
            Ok(())
        })
    }
}
