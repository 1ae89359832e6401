//! Where a runner's session is stored: the trial rows, the consent and the questionnaires'
//! answers. [`crate::storage::Store`] (the lab's files) is one; a test can keep them in memory,
//! and the study server will keep them in SQLite. Every implementation keeps the storage
//! contract (ARCHITECTURE.md, invariants): a call returns `Ok` only once what it was given is
//! durable, and nothing stored is ever overwritten.

use protocols::Protocol;
use protocols::questionnaire::{Answer, Questionnaire};
use protocols::record::TrialRecord;

use crate::storage::{StorageError, Store};

/// A session's storage, as the runner uses it.
pub trait SessionStore {
    /// Why a write failed (shown to the experimenter; the runner keeps what failed to retry).
    type Error: std::fmt::Display;

    /// Trials recorded so far (the index of the first trial without a row).
    fn recorded_trials(&self) -> usize;

    /// Appends one trial's row, durably.
    fn append(&mut self, record: &TrialRecord) -> Result<(), Self::Error>;

    /// Records that the participant agreed to `text_sha256` (the consent text and agreement
    /// shown) at `given_utc`. An earlier agreement stands.
    fn record_consent(&mut self, given_utc: &str, text_sha256: &str) -> Result<(), Self::Error>;

    /// Records one questionnaire's checked answers, once per session.
    fn record_questionnaire(
        &mut self,
        protocol: &Protocol,
        questionnaire: &Questionnaire,
        answers: &[Option<Answer>],
        completed_utc: &str,
    ) -> Result<(), Self::Error>;
}

impl SessionStore for Store {
    type Error = StorageError;

    fn recorded_trials(&self) -> usize {
        self.next_trial()
    }

    fn append(&mut self, record: &TrialRecord) -> Result<(), StorageError> {
        Store::append(self, record)
    }

    fn record_consent(&mut self, given_utc: &str, text_sha256: &str) -> Result<(), StorageError> {
        Store::record_consent(self, given_utc, text_sha256)
    }

    fn record_questionnaire(
        &mut self,
        protocol: &Protocol,
        questionnaire: &Questionnaire,
        answers: &[Option<Answer>],
        completed_utc: &str,
    ) -> Result<(), StorageError> {
        Store::record_questionnaire(self, protocol, questionnaire, answers, completed_utc)
    }
}
