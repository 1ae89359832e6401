//! A participant's withdrawal: their folder moved out of the study's results into
//! `withdrawn/`, with a log line (participant, action, time, experimenter, reason), so the
//! report leaves them out and counts them. Deleting is a second, explicit step on a
//! participant already withdrawn; it is logged too. Nothing is overwritten: a folder already
//! in `withdrawn/` is never replaced.

use std::io::Write;
use std::path::{Path, PathBuf};

use protocols::record::{WITHDRAWALS_HEADER, WITHDRAWALS_LOG, WITHDRAWN_FOLDER, Withdrawal};

use crate::storage::{self, LockState, StorageError, io, valid_id};

/// What the experimenter asked for.
#[derive(Debug, Clone)]
pub struct WithdrawRequest {
    pub participant_id: String,
    pub reason: String,
    /// Who did it (the experimenter), for the log.
    pub by: String,
    /// RFC 3339 UTC time, for the log.
    pub now_utc: String,
    /// Delete the files of a participant already withdrawn.
    pub delete: bool,
}

/// What was done.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WithdrawOutcome {
    /// Where the participant's folder is now (or was, when deleted).
    pub folder: PathBuf,
    /// Files moved or deleted.
    pub files: usize,
    pub log: PathBuf,
}

fn fail(path: &Path, message: String) -> StorageError {
    StorageError::Io {
        path: path.to_path_buf(),
        message,
    }
}

/// Withdraws (or, with `delete`, deletes the withdrawn files of) a participant of the study
/// whose results are in `study_results` (`results/<study>`).
pub fn withdraw(
    study_results: &Path,
    protocol: &protocols::Protocol,
    request: &WithdrawRequest,
) -> Result<WithdrawOutcome, StorageError> {
    let id = &request.participant_id;
    if !valid_id(id) {
        return Err(StorageError::BadParticipantId(id.clone()));
    }
    if request.reason.trim().is_empty() {
        return Err(fail(
            study_results,
            "a withdrawal is logged with its reason\n  help: add --reason \"…\" (e.g. \"participant asked to withdraw\")".into(),
        ));
    }
    let folder = format!("sub-{id}");
    let active = study_results.join(&folder);
    let withdrawn_dir = study_results.join(WITHDRAWN_FOLDER);
    let withdrawn = withdrawn_dir.join(&folder);
    let log = withdrawn_dir.join(WITHDRAWALS_LOG);
    if request.delete {
        if !withdrawn.is_dir() {
            return Err(fail(
                &withdrawn,
                format!(
                    "participant {id} is not withdrawn, so nothing is deleted\n  help: withdraw first (without --delete: the files are moved to {WITHDRAWN_FOLDER}/, not deleted), then delete"
                ),
            ));
        }
        let files = count_files(&withdrawn)?;
        std::fs::remove_dir_all(&withdrawn).map_err(io(&withdrawn))?;
        append_log(&log, request, "deleted")?;
        refresh_summary(study_results, protocol)?;
        return Ok(WithdrawOutcome {
            folder: withdrawn,
            files,
            log,
        });
    }
    if !active.is_dir() {
        let message = if withdrawn.is_dir() {
            format!(
                "participant {id} is already withdrawn (their files are in {})\n  help: --delete removes them",
                withdrawn.display()
            )
        } else {
            format!("no sessions of participant {id} here")
        };
        return Err(fail(&active, message));
    }
    if withdrawn.exists() {
        return Err(fail(
            &withdrawn,
            format!(
                "a withdrawn folder of participant {id} exists already; it is never replaced\n  help: rename one of them by hand"
            ),
        ));
    }
    // A session that is open cannot be moved from under its instance.
    for entry in std::fs::read_dir(&active).map_err(io(&active))? {
        let path = entry.map_err(io(&active))?.path();
        if path.extension().is_some_and(|e| e == "lock") {
            match storage::lock_state(&path)? {
                LockState::Held(holder) => return Err(StorageError::Locked { path, holder }),
                LockState::Elsewhere(holder) => {
                    return Err(StorageError::LockedElsewhere { path, holder });
                }
                LockState::Free | LockState::Stale(_) => {}
            }
        }
    }
    let files = count_files(&active)?;
    std::fs::create_dir_all(&withdrawn_dir).map_err(io(&withdrawn_dir))?;
    std::fs::rename(&active, &withdrawn).map_err(io(&active))?;
    append_log(&log, request, "withdrawn")?;
    refresh_summary(study_results, protocol)?;
    Ok(WithdrawOutcome {
        folder: withdrawn,
        files,
        log,
    })
}

/// `participants.tsv` without the withdrawn participant's answers, where the study keeps one.
fn refresh_summary(
    study_results: &Path,
    protocol: &protocols::Protocol,
) -> Result<(), StorageError> {
    if !protocol.questionnaires.is_empty() || study_results.join("participants.tsv").exists() {
        crate::storage::questionnaires::write_participants_tsv(study_results, protocol)?;
    }
    Ok(())
}

fn count_files(dir: &Path) -> Result<usize, StorageError> {
    let mut count = 0;
    for entry in std::fs::read_dir(dir).map_err(io(dir))? {
        let path = entry.map_err(io(dir))?.path();
        count += if path.is_dir() {
            count_files(&path)?
        } else {
            1
        };
    }
    Ok(count)
}

/// Appends one line to the log (creating it with its header), fsynced.
fn append_log(log: &Path, request: &WithdrawRequest, action: &str) -> Result<(), StorageError> {
    let new = !log.exists();
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(log)
        .map_err(io(log))?;
    let line = Withdrawal {
        participant_id: request.participant_id.clone(),
        action: action.to_owned(),
        time_utc: request.now_utc.clone(),
        by: request.by.clone(),
        reason: request.reason.clone(),
    }
    .to_line();
    let text = if new {
        format!("{WITHDRAWALS_HEADER}\n{line}\n")
    } else {
        format!("{line}\n")
    };
    file.write_all(text.as_bytes())
        .and_then(|()| file.sync_all())
        .map_err(io(log))
}
