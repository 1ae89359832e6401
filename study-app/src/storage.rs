//! Write-through session storage: every trial's row is appended, flushed and fsynced before
//! the next stimulus is shown; no row is ever overwritten (the session file alone is
//! rewritten, whole and atomically, once, to add the participant's consent); an interrupted session resumes at
//! its first unanswered trial, with a torn last line (power cut mid-write) set aside, not lost.
//!
//! Layout (BIDS-like): `results/<study>/sub-<id>/sub-<id>_ses-<session>_trials.csv`, its
//! `_trials.json` sidecar, and `_session.json` (seed, order, assignment, app version,
//! protocol hash).

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use protocols::record::{RecordLayout, TrialRecord};
use protocols::{Protocol, Schedule};
use serde::{Deserialize, Serialize};

/// Everything needed to check that a resumed session is the same session.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SessionFile {
    pub study_id: String,
    pub protocol_sha256: String,
    pub app_version: String,
    pub participant_id: String,
    pub session_id: String,
    pub created_utc: String,
    /// Why the experimenter overrode the assigned condition, if they did.
    pub condition_override: Option<String>,
    /// A pilot run (`study-app run --pilot`, participant id `pilot`): not study data.
    #[serde(default)]
    pub pilot: bool,
    pub schedule: Schedule,
    /// The participant's consent, once given (absent before, and in simulated sessions).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub consent: Option<Consent>,
}

/// A participant's agreement, as recorded in the session file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Consent {
    /// RFC 3339 UTC time of the agreement.
    pub given_utc: String,
    /// SHA-256 of the consent text and the agreement shown (`texts.consent`, newline,
    /// `texts.agree`), so the version agreed to can be proven.
    pub text_sha256: String,
}

#[derive(Debug, thiserror::Error)]
pub enum StorageError {
    #[error(
        "participant id `{0}` is not allowed: use letters, digits, `-` and `_` only (it names a folder)"
    )]
    BadParticipantId(String),
    #[error("session id `{0}` is not allowed: use letters, digits, `-` and `_` only")]
    BadSessionId(String),
    #[error(
        "{path}: session already complete ({rows} trials recorded); data are never overwritten\n  help: use another session id, or another participant id"
    )]
    AlreadyComplete { path: PathBuf, rows: usize },
    #[error(
        "{path}: an existing session was started with a different {what}; it cannot be resumed with this one\n  help: use another session id, or run the protocol and seed the session was started with"
    )]
    Mismatch { path: PathBuf, what: &'static str },
    #[error(
        "{path}:{line}: a recorded trial row does not parse ({message}); the file was not changed\n  help: inspect the file; Mien only repairs a torn last line"
    )]
    Corrupt {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{path}: {message}")]
    Io { path: PathBuf, message: String },
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> StorageError + '_ {
    move |e| StorageError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// The participant id of pilot runs, reserved for them (`analysis report` leaves its rows out).
pub const PILOT_ID: &str = protocols::record::PILOT_PARTICIPANT_ID;

/// Ids name folders and files, so they may not contain separators, dots or anything else.
pub fn valid_id(id: &str) -> bool {
    !id.is_empty()
        && id.len() <= 64
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

/// The files of one session.
#[derive(Debug, Clone)]
pub struct SessionPaths {
    pub dir: PathBuf,
    pub trials: PathBuf,
    pub sidecar: PathBuf,
    pub session: PathBuf,
}

impl SessionPaths {
    pub fn new(
        results: &Path,
        study: &str,
        participant: &str,
        session: &str,
    ) -> Result<Self, StorageError> {
        if !valid_id(participant) {
            return Err(StorageError::BadParticipantId(participant.to_owned()));
        }
        if !valid_id(session) {
            return Err(StorageError::BadSessionId(session.to_owned()));
        }
        let dir = results.join(study).join(format!("sub-{participant}"));
        let stem = format!("sub-{participant}_ses-{session}");
        Ok(Self {
            trials: dir.join(format!("{stem}_trials.csv")),
            sidecar: dir.join(format!("{stem}_trials.json")),
            session: dir.join(format!("{stem}_session.json")),
            dir,
        })
    }
}

/// How many trial rows an existing session has on disk (complete lines after the header),
/// or `None` when there is no such session.
pub fn recorded_rows(
    results: &Path,
    study: &str,
    participant: &str,
    session: &str,
) -> Option<usize> {
    let paths = SessionPaths::new(results, study, participant, session).ok()?;
    let text = std::fs::read(&paths.trials).ok()?;
    Some(
        text.iter()
            .filter(|&&b| b == b'\n')
            .count()
            .saturating_sub(1),
    )
}

/// The session file of an existing session, if there is one and it parses.
pub fn existing_session(
    results: &Path,
    study: &str,
    participant: &str,
    session: &str,
) -> Option<SessionFile> {
    let paths = SessionPaths::new(results, study, participant, session).ok()?;
    serde_json::from_str(&std::fs::read_to_string(paths.session).ok()?).ok()
}

/// An open session: rows already on disk, and an append handle for the rest.
#[derive(Debug)]
pub struct Store {
    pub paths: SessionPaths,
    pub session: SessionFile,
    /// Rows recorded before this run (empty for a new session).
    pub recorded: Vec<TrialRecord>,
    /// Bytes of a torn last line that were set aside into `<trials>.torn`, if any.
    pub torn_bytes: usize,
    /// The protocol's results columns.
    pub layout: RecordLayout,
    file: File,
}

/// Creates a new session or reopens an incomplete one with the same schedule; a complete
/// session or one with another schedule is refused.
pub fn open(
    results: &Path,
    protocol: &Protocol,
    session: SessionFile,
) -> Result<Store, StorageError> {
    let paths = SessionPaths::new(
        results,
        &protocol.study.id,
        &session.participant_id,
        &session.session_id,
    )?;
    std::fs::create_dir_all(&paths.dir).map_err(io(&paths.dir))?;
    let layout = RecordLayout::new(protocol);
    if paths.trials.exists() {
        return reopen(paths, session, layout);
    }
    // A new session: session file and sidecar first, then the trials file, all fsynced. The
    // trials file appears last and atomically (written under a temporary name, then renamed),
    // so its presence means the start completed. Files left by a start that was killed
    // before that hold no responses; they are set aside (never deleted) and the start redone.
    let staging = paths.trials.with_extension("csv.creating");
    for leftover in [&paths.session, &paths.sidecar, &staging] {
        if leftover.exists() {
            set_aside(leftover)?;
        }
    }
    write_new(
        &paths.session,
        serde_json::to_string_pretty(&session)
            .unwrap_or_default()
            .as_bytes(),
    )?;
    write_new(
        &paths.sidecar,
        serde_json::to_string_pretty(&protocols::record::sidecar(protocol))
            .unwrap_or_default()
            .as_bytes(),
    )?;
    write_new(&staging, format!("{}\n", layout.csv_header()).as_bytes())?;
    if paths.trials.exists() {
        // Another start won the race; leave its files alone.
        return Err(StorageError::Io {
            path: paths.trials.clone(),
            message: "the session was created by another start at the same moment".into(),
        });
    }
    std::fs::rename(&staging, &paths.trials).map_err(io(&paths.trials))?;
    sync_dir(&paths.dir)?;
    let file = OpenOptions::new()
        .append(true)
        .open(&paths.trials)
        .map_err(io(&paths.trials))?;
    Ok(Store {
        paths,
        session,
        recorded: Vec::new(),
        torn_bytes: 0,
        layout,
        file,
    })
}

fn write_new(path: &Path, bytes: &[u8]) -> Result<(), StorageError> {
    let mut file = OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
        .map_err(io(path))?;
    file.write_all(bytes).map_err(io(path))?;
    file.sync_all().map_err(io(path))
}

/// Renames `path` to `<path>.interrupted`, `<path>.interrupted-2`, … (the first free name).
fn set_aside(path: &Path) -> Result<(), StorageError> {
    let mut n = 1;
    loop {
        let suffix = if n == 1 {
            ".interrupted".to_string()
        } else {
            format!(".interrupted-{n}")
        };
        let target = PathBuf::from(format!("{}{suffix}", path.display()));
        if !target.exists() {
            return std::fs::rename(path, &target).map_err(io(path));
        }
        n += 1;
    }
}

fn sync_dir(dir: &Path) -> Result<(), StorageError> {
    File::open(dir).and_then(|d| d.sync_all()).map_err(io(dir))
}

fn reopen(
    paths: SessionPaths,
    session: SessionFile,
    layout: RecordLayout,
) -> Result<Store, StorageError> {
    let existing: SessionFile = std::fs::read_to_string(&paths.session)
        .map_err(io(&paths.session))
        .and_then(|t| {
            serde_json::from_str(&t).map_err(|e| StorageError::Corrupt {
                path: paths.session.clone(),
                line: e.line(),
                message: e.to_string(),
            })
        })?;
    if existing.protocol_sha256 != session.protocol_sha256 {
        return Err(StorageError::Mismatch {
            path: paths.session.clone(),
            what: "protocol",
        });
    }
    if existing.schedule != session.schedule {
        return Err(StorageError::Mismatch {
            path: paths.session.clone(),
            what: "seed or trial order",
        });
    }
    let bytes = std::fs::read(&paths.trials).map_err(io(&paths.trials))?;
    // A torn last line: everything after the final newline. Set aside, never discarded.
    let complete_len = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    let torn = &bytes[complete_len..];
    if !torn.is_empty() {
        let torn_path = paths.trials.with_extension("csv.torn");
        let mut keep = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&torn_path)
            .map_err(io(&torn_path))?;
        keep.write_all(torn)
            .and_then(|()| keep.write_all(b"\n"))
            .and_then(|()| keep.sync_all())
            .map_err(io(&torn_path))?;
        let file = OpenOptions::new()
            .write(true)
            .open(&paths.trials)
            .map_err(io(&paths.trials))?;
        file.set_len(complete_len as u64)
            .and_then(|()| file.sync_all())
            .map_err(io(&paths.trials))?;
    }
    let text = String::from_utf8_lossy(&bytes[..complete_len]);
    let mut reader = csv::ReaderBuilder::new().from_reader(text.as_bytes());
    let corrupt = |line: usize, message: String| StorageError::Corrupt {
        path: paths.trials.clone(),
        line,
        message,
    };
    let header = reader.headers().map_err(|e| corrupt(1, e.to_string()))?;
    if header
        .iter()
        .ne(layout.columns().iter().map(String::as_str))
    {
        return Err(StorageError::Mismatch {
            path: paths.trials.clone(),
            what: "set of results columns",
        });
    }
    let mut recorded = Vec::new();
    for (i, row) in reader.records().enumerate() {
        let row = row.map_err(|e| corrupt(i + 2, e.to_string()))?;
        recorded.push(layout.parse(&row).map_err(|e| corrupt(i + 2, e))?);
    }
    if recorded.len() >= existing.schedule.trials.len() {
        return Err(StorageError::AlreadyComplete {
            path: paths.trials.clone(),
            rows: recorded.len(),
        });
    }
    let file = OpenOptions::new()
        .append(true)
        .open(&paths.trials)
        .map_err(io(&paths.trials))?;
    Ok(Store {
        paths,
        session: existing,
        recorded,
        torn_bytes: torn.len(),
        layout,
        file,
    })
}

impl Store {
    /// Records the participant's consent in the session file. The file is rewritten whole
    /// under a temporary name, fsynced and renamed into place, so it is never half-written;
    /// nothing else in it changes.
    pub fn record_consent(
        &mut self,
        given_utc: &str,
        text_sha256: &str,
    ) -> Result<(), StorageError> {
        if self.session.consent.is_some() {
            // A session resumed before its first trial: the first agreement stands.
            return Ok(());
        }
        let mut updated = self.session.clone();
        updated.consent = Some(Consent {
            given_utc: given_utc.to_owned(),
            text_sha256: text_sha256.to_owned(),
        });
        let staging = self.paths.session.with_extension("json.updating");
        if staging.exists() {
            std::fs::remove_file(&staging).map_err(io(&staging))?;
        }
        write_new(
            &staging,
            serde_json::to_string_pretty(&updated)
                .unwrap_or_default()
                .as_bytes(),
        )?;
        std::fs::rename(&staging, &self.paths.session).map_err(io(&self.paths.session))?;
        sync_dir(&self.paths.dir)?;
        self.session = updated;
        Ok(())
    }

    /// The first trial index without a recorded row.
    pub fn next_trial(&self) -> usize {
        self.recorded.len()
    }

    /// Appends one row and waits until it is on disk (fsync). On failure (disk full,
    /// permissions) the file is cut back to its last complete row, so a retry cannot leave a
    /// half row in the middle of the file.
    pub fn append(&mut self, record: &TrialRecord) -> Result<(), StorageError> {
        let path = self.paths.trials.clone();
        let line = self
            .layout
            .to_csv_line(record)
            .map_err(|e| StorageError::Io {
                path: path.clone(),
                message: e.to_string(),
            })?;
        let before = self.file.metadata().map_err(io(&path))?.len();
        let written = self
            .file
            .write_all(format!("{line}\n").as_bytes())
            .and_then(|()| self.file.sync_data());
        if let Err(e) = written {
            let _ = self.file.set_len(before);
            return Err(io(&path)(e));
        }
        self.recorded.push(record.clone());
        Ok(())
    }
}
