//! Write-through session storage: every trial's row is appended, flushed and fsynced before
//! the next stimulus is shown; no row is ever overwritten (the session file alone is
//! rewritten, whole and atomically, once, to add the participant's consent); an interrupted session resumes at
//! its first unanswered trial, with a torn last line (power cut mid-write) set aside, not lost.
//!
//! Layout (BIDS-like): `results/<study>/sub-<id>/sub-<id>_ses-<session>_trials.csv`, its
//! `_trials.json` sidecar, and `_session.json` (seed, order, assignment, app version,
//! protocol hash).
//!
//! One instance at a time: while a session is open, `sub-<id>_ses-<session>.lock` beside its
//! files names the computer, process and start time that hold it. A second instance is
//! refused before it touches any file; a lock whose process has died on this computer is
//! recognised and may be taken over; a lock from another computer (a shared results folder)
//! is reported with its host name and left to the experimenter.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use protocols::record::{RecordLayout, TrialRecord};
use protocols::{Protocol, Schedule};
use serde::{Deserialize, Serialize};

pub mod questionnaires;

/// Everything needed to check that a resumed session is the same session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    /// The lab machine's display profile at the session's start (`<results>/display.toml`),
    /// when there is one: what a stimulus size in degrees was computed from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub display: Option<protocols::display::DisplayProfile>,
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
    #[error(
        "{path}: this session is open in another study-app on this computer (`{}`, pid {}, since {})\n  help: finish or close that window first; one session is run by one instance",
        holder.host, holder.pid, holder.started_utc
    )]
    Locked { path: PathBuf, holder: LockInfo },
    #[error(
        "{path}: this session is open on computer `{}` (pid {}, since {}): the results folder is shared\n  help: run each session on one computer; if that computer's session really ended without removing its lock (a crash, a power cut), delete {path} by hand",
        holder.host, holder.pid, holder.started_utc
    )]
    LockedElsewhere { path: PathBuf, holder: LockInfo },
    #[error(
        "{path}: the session was left open by study-app pid {} on this computer (since {}), which is no longer running (it crashed or was killed)\n  help: take the session over (the setup screen offers it); it resumes at its first unanswered trial",
        holder.pid, holder.started_utc
    )]
    StaleLock { path: PathBuf, holder: LockInfo },
    #[error("{path}: {message}")]
    Io { path: PathBuf, message: String },
}

/// Who holds an open session: the contents of its lock file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct LockInfo {
    pub host: String,
    pub pid: u32,
    /// RFC 3339 UTC time the lock was taken.
    pub started_utc: String,
    pub app_version: String,
}

impl LockInfo {
    /// This process, now.
    pub fn current() -> Self {
        Self {
            host: host_name(),
            pid: std::process::id(),
            started_utc: utc_now(),
            app_version: crate::APP_VERSION.to_owned(),
        }
    }
}

/// This computer's name, as the lock files record it.
pub fn host_name() -> String {
    gethostname::gethostname().to_string_lossy().into_owned()
}

/// The current UTC time in RFC 3339.
pub fn utc_now() -> String {
    time::OffsetDateTime::now_utc()
        .format(&time::format_description::well_known::Rfc3339)
        .unwrap_or_default()
}

/// Whether process `pid` on this computer is running. Only Linux can tell (`/proc`); elsewhere
/// every process counts as running, so a lock is never taken over on a guess.
fn process_running(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    if cfg!(target_os = "linux") {
        Path::new("/proc").join(pid.to_string()).exists()
    } else {
        true
    }
}

/// What an existing lock means for a new start.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LockState {
    /// No lock: the session is free.
    Free,
    /// Held by a running instance on this computer.
    Held(LockInfo),
    /// Held from another computer.
    Elsewhere(LockInfo),
    /// Left by a process of this computer that is no longer running.
    Stale(LockInfo),
}

/// The state of a session's lock file.
pub fn lock_state(path: &Path) -> Result<LockState, StorageError> {
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(LockState::Free),
        Err(e) => return Err(io(path)(e)),
    };
    let holder: LockInfo = serde_json::from_str(&text).map_err(|e| StorageError::Corrupt {
        path: path.to_path_buf(),
        line: e.line(),
        message: format!("{e}; if no study-app holds this session, delete the lock file"),
    })?;
    Ok(if holder.host != host_name() {
        LockState::Elsewhere(holder)
    } else if process_running(holder.pid) {
        LockState::Held(holder)
    } else {
        LockState::Stale(holder)
    })
}

/// A session's lock, removed when the store is dropped (only if it is still this one's).
#[derive(Debug)]
pub struct SessionLock {
    path: PathBuf,
    holder: LockInfo,
}

impl SessionLock {
    /// Takes the lock at `path`, or says who holds it. With `take_over_stale`, a lock left by
    /// a dead process of this computer is replaced.
    pub fn acquire(path: &Path, take_over_stale: bool) -> Result<Self, StorageError> {
        let me = LockInfo::current();
        // Twice at most: once, and once more after removing a stale lock.
        for _ in 0..2 {
            if create_with_contents(path, &me)? {
                return Ok(Self {
                    path: path.to_path_buf(),
                    holder: me,
                });
            }
            let path_buf = path.to_path_buf();
            match lock_state(path)? {
                // Removed between our attempt and the read: try again.
                LockState::Free => {}
                LockState::Held(holder) => {
                    return Err(StorageError::Locked {
                        path: path_buf,
                        holder,
                    });
                }
                LockState::Elsewhere(holder) => {
                    return Err(StorageError::LockedElsewhere {
                        path: path_buf,
                        holder,
                    });
                }
                LockState::Stale(holder) if !take_over_stale => {
                    return Err(StorageError::StaleLock {
                        path: path_buf,
                        holder,
                    });
                }
                LockState::Stale(_) => std::fs::remove_file(path).map_err(io(path))?,
            }
        }
        match lock_state(path)? {
            LockState::Held(holder) | LockState::Stale(holder) => Err(StorageError::Locked {
                path: path.to_path_buf(),
                holder,
            }),
            LockState::Elsewhere(holder) => Err(StorageError::LockedElsewhere {
                path: path.to_path_buf(),
                holder,
            }),
            LockState::Free => Err(StorageError::Io {
                path: path.to_path_buf(),
                message: "the lock file keeps changing: another start is racing this one".into(),
            }),
        }
    }

    /// Who holds it.
    pub fn holder(&self) -> &LockInfo {
        &self.holder
    }
}

/// Creates the lock file holding `holder`, atomically where the file system allows: written
/// under a temporary name, then hard-linked into place (which fails if the lock exists), so
/// a start killed midway never leaves a half-written lock. Where hard links are not supported
/// (some USB and network file systems) the file is created exclusively and then written.
/// `false` when a lock is already there.
fn create_with_contents(path: &Path, holder: &LockInfo) -> Result<bool, StorageError> {
    let text = serde_json::to_string_pretty(holder).unwrap_or_default();
    let staging = PathBuf::from(format!("{}.{}.creating", path.display(), holder.pid));
    if staging.exists() {
        std::fs::remove_file(&staging).map_err(io(&staging))?;
    }
    write_new(&staging, text.as_bytes())?;
    let linked = std::fs::hard_link(&staging, path);
    let _ = std::fs::remove_file(&staging);
    match linked {
        Ok(()) => return Ok(true),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => return Ok(false),
        Err(_) => {}
    }
    match OpenOptions::new().write(true).create_new(true).open(path) {
        Ok(mut file) => {
            file.write_all(text.as_bytes())
                .and_then(|()| file.sync_all())
                .map_err(io(path))?;
            Ok(true)
        }
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(false),
        Err(e) => Err(io(path)(e)),
    }
}

impl Drop for SessionLock {
    fn drop(&mut self) {
        // Another instance may have taken a lock this one thought stale: remove only ours.
        let ours = std::fs::read_to_string(&self.path)
            .ok()
            .and_then(|t| serde_json::from_str::<LockInfo>(&t).ok())
            .is_some_and(|h| h == self.holder);
        if ours {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

pub(crate) fn io(path: &Path) -> impl Fn(std::io::Error) -> StorageError + '_ {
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
    /// Present while an instance has the session open.
    pub lock: PathBuf,
    /// The questionnaires' answers (one row per questionnaire answered) and their sidecar.
    pub questionnaire: PathBuf,
    pub questionnaire_sidecar: PathBuf,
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
            lock: dir.join(format!("{stem}.lock")),
            questionnaire: dir.join(format!("{stem}_questionnaire.csv")),
            questionnaire_sidecar: dir.join(format!("{stem}_questionnaire.json")),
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
    /// Held while the store lives.
    lock: SessionLock,
}

/// Creates a new session or reopens an incomplete one with the same schedule; a complete
/// session or one with another schedule is refused, and so is a session another instance
/// holds (its lock, see the module docs).
pub fn open(
    results: &Path,
    protocol: &Protocol,
    session: SessionFile,
) -> Result<Store, StorageError> {
    open_with(results, protocol, session, false)
}

/// [`open`], taking over a lock left by a dead process of this computer when
/// `take_over_stale` (the experimenter confirmed it).
pub fn open_with(
    results: &Path,
    protocol: &Protocol,
    session: SessionFile,
    take_over_stale: bool,
) -> Result<Store, StorageError> {
    let paths = SessionPaths::new(
        results,
        &protocol.study.id,
        &session.participant_id,
        &session.session_id,
    )?;
    std::fs::create_dir_all(&paths.dir).map_err(io(&paths.dir))?;
    // Before any file is read or moved: a second instance must not set aside the first's.
    let lock = SessionLock::acquire(&paths.lock, take_over_stale)?;
    let layout = RecordLayout::new(protocol);
    if paths.trials.exists() {
        return reopen(paths, session, layout, lock);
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
        lock,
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

pub(crate) fn sync_dir(dir: &Path) -> Result<(), StorageError> {
    File::open(dir).and_then(|d| d.sync_all()).map_err(io(dir))
}

fn reopen(
    paths: SessionPaths,
    session: SessionFile,
    layout: RecordLayout,
    lock: SessionLock,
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
        lock,
    })
}

/// Writes `bytes` to `path` under a temporary name, fsynced, then renames it into place.
pub(crate) fn replace_file(path: &Path, bytes: &[u8]) -> Result<(), StorageError> {
    let staging = PathBuf::from(format!("{}.writing", path.display()));
    if staging.exists() {
        std::fs::remove_file(&staging).map_err(io(&staging))?;
    }
    write_new(&staging, bytes)?;
    std::fs::rename(&staging, path).map_err(io(path))
}

impl Store {
    /// Who holds this session: this process.
    pub fn lock_holder(&self) -> &LockInfo {
        self.lock.holder()
    }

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
