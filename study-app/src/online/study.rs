//! The study a server runs, without HTTP: starting a web session (its slot, schedule and
//! stimuli checked as the lab's are), finding a session's runner (in memory, or rebuilt from
//! the database after a restart), applying the page's events and saying what the page shows.
//! The routes (`routes`) are a thin shell over it.

use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;
use std::sync::Mutex;

use protocols::Protocol;

use super::db::{Database, DbError, SessionRow, SessionState, SqliteStore};
use super::drive::{DriveError, Driven, PageEvent};
use super::view::{ScreenView, SessionView, screen_view};
use crate::runner::Runner;
use crate::runner::clock::ManualClock;
use crate::session::{Session, SessionInfo};

/// What `study-app serve` was asked for.
#[derive(Debug, Clone)]
pub struct ServeOptions {
    pub seed: u64,
    pub stimuli: PathBuf,
    pub database: PathBuf,
    /// The completion address, with `{code}` and any `{PARAMETER}` of the study link.
    pub completion_url: Option<String>,
    pub completed_code: String,
    /// The code of a participant who did not agree to the consent.
    pub declined_code: String,
    /// The code of a participant whose stimuli did not load in time (`slow_preload = "end"`).
    pub preload_code: String,
    /// The code of a participant whose finished session fails the protocol's attention
    /// checks (`[exclusions] attention`, as `analysis report` will exclude them).
    pub failed_code: String,
    /// The link parameter naming the participant (`PROLIFIC_PID`): a second start with the
    /// same value resumes their session (single-use links); `None`: every start is new.
    pub participant_parameter: Option<String>,
    pub resume: ResumePolicy,
    /// Seconds without a heartbeat after which an unfinished session's slot goes back.
    pub slot_timeout_s: f64,
    /// The experimenter's token for the progress view.
    pub admin_token: String,
}

/// Whether a reloaded page continues its session.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ResumePolicy {
    Allow,
    /// Only within this many seconds of the session's start.
    MaxAge(f64),
    Forbid,
}

/// Why a request was refused, for the page.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StudyError {
    #[error("no such session")]
    UnknownSession,
    #[error("{0}")]
    Refused(String),
    #[error(transparent)]
    Db(#[from] DbError),
    #[error(transparent)]
    Drive(#[from] DriveError),
}

type Live = Driven<SqliteStore>;

/// A study being served.
pub struct Study {
    pub protocol: Protocol,
    pub options: ServeOptions,
    pub db: Database,
    manifest: protocols::manifest::Manifest,
    /// Condition → the verified SHA-256 of its stimulus files (checked once per condition).
    hashes: Mutex<BTreeMap<String, BTreeMap<String, String>>>,
    live: Mutex<HashMap<String, Live>>,
    /// Serialises session starts (slot and participant id).
    starting: Mutex<()>,
}

impl std::fmt::Debug for Study {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Study")
            .field("study", &self.protocol.study.id)
            .finish()
    }
}

/// Unix seconds now.
pub fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// A session token: 128 random bits from the operating system, as hex.
pub fn new_token() -> Result<String, String> {
    let mut bytes = [0u8; 16];
    getrandom::fill(&mut bytes).map_err(|e| format!("no random numbers for a token: {e}"))?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

impl Study {
    /// Opens the study: its database and stimulus manifest.
    pub fn open(protocol: Protocol, options: ServeOptions) -> Result<Self, String> {
        let db = Database::open(&options.database, &protocol).map_err(|e| e.to_string())?;
        let manifest = crate::stimuli::read_manifest(&options.stimuli)?;
        Ok(Self {
            protocol,
            options,
            db,
            manifest,
            hashes: Mutex::new(BTreeMap::new()),
            live: Mutex::new(HashMap::new()),
            starting: Mutex::new(()),
        })
    }

    /// A lock, taken even after a request failed while holding it: what it guards is
    /// consistent between statements (the database is the record; a runner is rebuilt).
    fn lock<'a, T>(&self, m: &'a Mutex<T>) -> Result<std::sync::MutexGuard<'a, T>, StudyError> {
        Ok(m.lock().unwrap_or_else(std::sync::PoisonError::into_inner))
    }

    /// The verified hashes of a schedule's files (per condition, once).
    fn hashes_for(
        &self,
        schedule: &protocols::schedule::Schedule,
    ) -> Result<BTreeMap<String, String>, StudyError> {
        let mut hashes = self.lock(&self.hashes)?;
        if let Some(h) = hashes.get(&schedule.condition) {
            return Ok(h.clone());
        }
        let verified = crate::stimuli::verify(&self.protocol, &self.options.stimuli, schedule)
            .map_err(StudyError::Refused)?;
        hashes.insert(schedule.condition.clone(), verified.clone());
        Ok(verified)
    }

    /// Starts a session for a study link's parameters, or finds the one its participant has
    /// (by [`ServeOptions::participant_parameter`]). Returns the token, and whether the
    /// session existed (a resume, which the resume policy may refuse).
    pub fn start(&self, link: BTreeMap<String, String>) -> Result<(String, bool), StudyError> {
        let _one_at_a_time = self.lock(&self.starting)?;
        let key = self
            .options
            .participant_parameter
            .as_ref()
            .and_then(|p| link.get(p))
            .filter(|v| !v.is_empty())
            .cloned();
        if let Some(key) = &key
            && let Some(token) = self.db.session_of_link(key)?
        {
            return Ok((token, true));
        }
        let now = unix_now();
        let slot = self.db.free_slot(now, self.options.slot_timeout_s)?;
        let mut schedule = protocols::schedule(&self.protocol, self.options.seed, slot)
            .map_err(|e| StudyError::Refused(e.to_string()))?;
        crate::stimuli::bind(&self.protocol, &self.manifest, &mut schedule)
            .map_err(StudyError::Refused)?;
        self.hashes_for(&schedule)?;
        let token = new_token().map_err(StudyError::Refused)?;
        let row = SessionRow {
            token: token.clone(),
            participant_id: format!("W{:04}", self.db.session_count()? + 1),
            slot,
            created_utc: crate::storage::utc_now(),
            schedule,
            link,
            state: SessionState::Active,
            seen_s: now,
            consent: None,
        };
        self.db.insert_session(&row, key.as_deref())?;
        Ok((token, false))
    }

    /// A session's runner, rebuilt from the database when not in memory (a restarted
    /// server): its schedule from the first trial without a row.
    fn runner_of(&self, row: &SessionRow) -> Result<Live, StudyError> {
        let store = SqliteStore::open(self.db.clone(), &row.token)?;
        let answered = self
            .db
            .questionnaires(&row.token)?
            .into_iter()
            .map(|q| q.id)
            .collect();
        let info = SessionInfo {
            app_version: crate::APP_VERSION.into(),
            participant_id: row.participant_id.clone(),
            session_id: "1".into(),
        };
        let resume_at = crate::runner::store::SessionStore::recorded_trials(&store);
        let session = Session::new(&self.protocol, row.schedule.clone(), info, resume_at)
            .with_stimulus_hashes(self.hashes_for(&row.schedule)?)
            .with_answered_questionnaires(answered);
        let epoch = time::OffsetDateTime::now_utc();
        let mut runner = Runner::new(session, store, ManualClock::new(epoch));
        // A session that ended without its trials stays ended after a restart.
        if matches!(
            row.state,
            SessionState::Declined | SessionState::PreloadFailed
        ) {
            let _ = runner.handle(crate::runner::Event::Withdraw);
        }
        Ok(Driven::new(runner))
    }

    /// Runs `f` on session `token`'s runner (`resuming`: a page load, which the resume policy
    /// may refuse), then says what the page shows.
    pub fn with_session(
        &self,
        token: &str,
        resuming: bool,
        f: impl FnOnce(&mut Live) -> Result<(), DriveError>,
    ) -> Result<SessionView, StudyError> {
        let row = self.db.session(token)?.ok_or(StudyError::UnknownSession)?;
        if resuming && row.consent.is_some() && row.state == SessionState::Active {
            let age = unix_now() - created_unix(&row.created_utc);
            match self.options.resume {
                ResumePolicy::Forbid => {
                    return Err(StudyError::Refused(
                        "this study cannot be continued after the page was closed or reloaded"
                            .into(),
                    ));
                }
                ResumePolicy::MaxAge(limit) if age > limit => {
                    return Err(StudyError::Refused(format!(
                        "this study can be continued for {} minutes after it began; that time has passed",
                        (limit / 60.0).round()
                    )));
                }
                _ => {}
            }
        }
        self.db.seen(token, unix_now())?;
        let mut live = self.lock(&self.live)?;
        if !live.contains_key(token) {
            let runner = self.runner_of(&row)?;
            live.insert(token.to_owned(), runner);
        }
        let Some(driven) = live.get_mut(token) else {
            return Err(StudyError::UnknownSession);
        };
        let applied = f(driven);
        let view = self.view(&row, driven)?;
        // A finished or closed session leaves memory (it is rebuilt from the database if its
        // page asks again).
        if matches!(view.screen, ScreenView::End | ScreenView::Closed) {
            live.remove(token);
        }
        applied?;
        Ok(view)
    }

    /// What the page shows, and the session's state brought up to date.
    fn view(&self, row: &SessionRow, driven: &Live) -> Result<SessionView, StudyError> {
        let runner = &driven.runner;
        let session = runner.session();
        let screen = screen_view(session, runner.withdrawn(), &|file| {
            self.stimulus_frames(file)
        });
        let stored = runner.recorded_trials();
        let trials = session.schedule().trials.len();
        let code = match &screen {
            ScreenView::End if stored >= trials => {
                if row.state != SessionState::Completed {
                    self.db.set_state(&row.token, SessionState::Completed)?;
                }
                if failed_attention(&self.protocol, &self.db.trials(&row.token)?) {
                    Some(&self.options.failed_code)
                } else {
                    Some(&self.options.completed_code)
                }
            }
            ScreenView::Closed if row.state == SessionState::PreloadFailed => {
                Some(&self.options.preload_code)
            }
            ScreenView::Closed if !session.consent_given() => {
                if row.state != SessionState::Declined {
                    self.db.set_state(&row.token, SessionState::Declined)?;
                }
                Some(&self.options.declined_code)
            }
            _ => None,
        };
        let redirect = code.and_then(|code| {
            self.options
                .completion_url
                .as_ref()
                .map(|url| completion_address(url, code, &row.link))
        });
        let (problems, _) = runner.questionnaire_feedback();
        Ok(SessionView {
            screen,
            stored,
            trials,
            redirect,
            problems: problems.to_vec(),
        })
    }

    /// The addresses of the stimuli of session `token`'s trials not yet stored (for the
    /// page's preload), each once.
    pub fn stimuli_to_load(&self, token: &str) -> Result<Vec<String>, StudyError> {
        let row = self.db.session(token)?.ok_or(StudyError::UnknownSession)?;
        let stored = self.db.trials(token)?.len();
        let mut urls: Vec<String> = Vec::new();
        for trial in row.schedule.trials.iter().skip(stored) {
            for file in trial.files() {
                let url = super::view::media_url(file);
                if !urls.contains(&url) {
                    urls.push(url);
                }
            }
        }
        Ok(urls)
    }

    /// The manifest's SHA-256 of a stimulus file.
    pub fn stimulus_hash(&self, file: &str) -> Option<&str> {
        self.manifest
            .stimuli
            .iter()
            .find(|s| s.file == file)
            .map(|s| s.sha256.as_str())
    }

    /// A stimulus file's frames and frame rate, as its manifest lists them.
    pub fn stimulus_frames(&self, file: &str) -> Option<super::view::ClipTiming> {
        self.manifest
            .stimuli
            .iter()
            .find(|s| s.file == file)
            .map(|s| super::view::ClipTiming {
                frames: s.frames,
                fps: s.fps,
            })
    }

    /// Applies a page event to session `token`; a trial's frame log and page events are
    /// stored with its row, before the answer.
    pub fn apply(&self, token: &str, event: PageEvent) -> Result<SessionView, StudyError> {
        if event == PageEvent::PreloadFailed
            && self.protocol.timeline.slow_preload == protocols::texts::SlowPreload::End
        {
            self.db.set_state(token, SessionState::PreloadFailed)?;
        }
        let log = match &event {
            PageEvent::Trial {
                index,
                frames,
                page_events,
                ..
            } => Some((*index, frames.clone(), page_events.clone())),
            _ => None,
        };
        let view = self.with_session(token, false, |driven| driven.apply(event))?;
        if let Some((index, frames, page_events)) = log
            && index < view.stored
        {
            self.db
                .insert_trial_log(token, index, frames.as_ref(), &page_events)?;
        }
        Ok(view)
    }
}

/// Whether a session's rows fail the protocol's attention checks: of its main trials of the
/// check sets, the share whose choice is the correct factor's level (an unanswered one
/// counts as failed) below the rule's minimum — as `analysis report`'s exclusions score it.
pub fn failed_attention(protocol: &Protocol, rows: &[protocols::record::TrialRecord]) -> bool {
    use protocols::model::QuestionKind;
    use protocols::record::ResponseValue;
    let Some(rule) = &protocol.report.exclusions.attention else {
        return false;
    };
    let Some((q, question)) = protocol
        .questions
        .iter()
        .enumerate()
        .find(|(_, q)| q.id == rule.question)
    else {
        return false;
    };
    let QuestionKind::Choice {
        correct_factor: Some(factor),
        ..
    } = &question.kind
    else {
        return false;
    };
    let checks: Vec<bool> = rows
        .iter()
        .filter(|r| !r.is_practice && rule.sets.contains(&r.stimulus_set))
        .map(|r| match r.responses.get(q) {
            Some(Some(response)) => match &response.value {
                ResponseValue::Option(chosen) => r.levels.get(factor) == Some(chosen),
                _ => false,
            },
            _ => false,
        })
        .collect();
    let right = checks.iter().filter(|c| **c).count();
    !checks.is_empty() && (right as f64 / checks.len() as f64) < rule.min_accuracy
}

/// Unix seconds of an RFC 3339 time (0 when unreadable).
fn created_unix(utc: &str) -> f64 {
    time::OffsetDateTime::parse(utc, &time::format_description::well_known::Rfc3339)
        .map_or(0.0, |t| t.unix_timestamp_nanos() as f64 / 1e9)
}

/// The completion address: `{code}` and each `{PARAMETER}` of the link, percent-encoded.
pub fn completion_address(url: &str, code: &str, link: &BTreeMap<String, String>) -> String {
    let encode = super::view::percent_encoded;
    let mut out = url.replace("{code}", &encode(code));
    for (name, value) in link {
        out = out.replace(&format!("{{{name}}}"), &encode(value));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_completion_address_carries_the_code_and_the_link() {
        let link: BTreeMap<String, String> =
            [("PROLIFIC_PID".to_owned(), "5f a&b".to_owned())].into();
        assert_eq!(
            completion_address(
                "https://x.test/done?cc={code}&p={PROLIFIC_PID}",
                "C0DE",
                &link
            ),
            "https://x.test/done?cc=C0DE&p=5f%20a%26b"
        );
    }

    #[test]
    fn tokens_are_128_random_bits() {
        let (a, b) = (new_token().unwrap(), new_token().unwrap());
        assert_eq!(a.len(), 32);
        assert!(a.bytes().all(|c| c.is_ascii_hexdigit()));
        assert_ne!(a, b);
    }
}
