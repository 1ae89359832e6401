//! The session as a pure state machine: consent, instructions, the practice and main trials
//! in the participant's seeded order, optional breaks, the end. Windows, clocks and disks are
//! outside: the GUI (or the simulator) feeds events with monotonic timestamps and stores each
//! finished trial's record before telling the session it is stored.

use std::collections::BTreeMap;

use protocols::model::{Protocol, Question, QuestionKind};
use protocols::record::{Response, ResponseValue, TrialRecord, TrialStatus};
use protocols::{Schedule, ScheduledTrial};

/// Where the session is.
#[derive(Debug, Clone, PartialEq)]
pub enum Screen {
    Consent,
    Instructions,
    /// Trial `index` of the schedule (0-based, practice included).
    Trial {
        index: usize,
    },
    /// A break after this many main trials.
    Break {
        after_main: usize,
        next: usize,
    },
    End,
}

/// One answer and its time from stimulus onset (seconds, monotonic clock).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timed<T> {
    pub value: T,
    pub at_s: f64,
}

/// What a key press did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KeyOutcome {
    /// It answered (or changed the answer to) question `question`.
    Answered { question: usize },
    /// Enter with every required question answered: the shell stores the record next.
    Continue,
    /// Escape: the session waits for the experimenter.
    Pause,
    /// Nothing: not a key of this screen, or not now.
    Ignored,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SessionError {
    #[error("not on a trial screen")]
    NotInTrial,
    #[error("the stimulus has not been shown yet")]
    NoOnset,
    #[error("the protocol has no question number {0}")]
    NoSuchQuestion(usize),
    #[error("`{answer}` is not an answer to question `{question}`")]
    InvalidAnswer { question: String, answer: String },
    #[error("question `{0}` must be answered before continuing")]
    Unanswered(String),
    #[error("the session is paused")]
    Paused,
}

/// Fixed facts of the session that every record repeats.
#[derive(Debug, Clone)]
pub struct SessionInfo {
    pub app_version: String,
    pub participant_id: String,
    pub session_id: String,
}

#[derive(Debug, Clone)]
pub struct Session {
    protocol: Protocol,
    schedule: Schedule,
    info: SessionInfo,
    break_every: Option<usize>,
    screen: Screen,
    /// Per question of the protocol, the current trial's answer so far.
    answers: Vec<Option<Timed<ResponseValue>>>,
    onset_s: Option<f64>,
    trial_start_utc: String,
    frames_presented: Option<u32>,
    /// Frames the stimulus has (1 for an image).
    frames_expected: u32,
    /// Set by Esc: the session waits for the experimenter to confirm or resume.
    pause_requested: bool,
    /// Set when storing a record failed: the session waits, the answer is kept.
    write_error: Option<String>,
    /// stim_file → SHA-256 as verified against the manifest at start.
    stimulus_hashes: BTreeMap<String, String>,
}

impl Session {
    /// A session starting at trial `resume_at` (0 for a new session; for a resumed one, the
    /// first trial without a recorded row — it then skips consent and instructions).
    pub fn new(
        protocol: &Protocol,
        schedule: Schedule,
        info: SessionInfo,
        resume_at: usize,
    ) -> Self {
        let screen = if resume_at == 0 {
            Screen::Consent
        } else if resume_at >= schedule.trials.len() {
            Screen::End
        } else {
            Screen::Trial { index: resume_at }
        };
        Self {
            protocol: protocol.clone(),
            schedule,
            info,
            break_every: protocol.breaks.as_ref().map(|b| b.every),
            screen,
            answers: vec![None; protocol.questions.len()],
            onset_s: None,
            trial_start_utc: String::new(),
            frames_presented: None,
            frames_expected: 1,
            pause_requested: false,
            write_error: None,
            stimulus_hashes: BTreeMap::new(),
        }
    }

    /// The verified hashes of the stimulus files, recorded in every row.
    pub fn with_stimulus_hashes(mut self, hashes: BTreeMap<String, String>) -> Self {
        self.stimulus_hashes = hashes;
        self
    }

    pub fn screen(&self) -> &Screen {
        &self.screen
    }

    pub fn schedule(&self) -> &Schedule {
        &self.schedule
    }

    /// Per question of the protocol, the current trial's answer so far.
    pub fn answers(&self) -> &[Option<Timed<ResponseValue>>] {
        &self.answers
    }

    pub fn pause_requested(&self) -> bool {
        self.pause_requested
    }

    pub fn write_error(&self) -> Option<&str> {
        self.write_error.as_deref()
    }

    pub fn current_trial(&self) -> Option<&ScheduledTrial> {
        match self.screen {
            Screen::Trial { index } => self.schedule.trials.get(index),
            _ => None,
        }
    }

    pub fn accept_consent(&mut self) {
        if self.screen == Screen::Consent {
            self.screen = Screen::Instructions;
        }
    }

    pub fn begin(&mut self) {
        if self.screen == Screen::Instructions {
            self.screen = if self.schedule.trials.is_empty() {
                Screen::End
            } else {
                Screen::Trial { index: 0 }
            };
        }
    }

    /// The stimulus appeared at `at_s` (monotonic) / `utc` (wall clock).
    pub fn stimulus_onset(&mut self, at_s: f64, utc: &str) -> Result<(), SessionError> {
        self.current_trial().ok_or(SessionError::NotInTrial)?;
        if self.onset_s.is_none() {
            self.onset_s = Some(at_s);
            self.trial_start_utc = utc.to_owned();
        }
        Ok(())
    }

    /// How many frames of the stimulus were actually presented (video), when known.
    pub fn frames_presented(&mut self, frames: u32) {
        self.frames_presented = Some(frames);
    }

    /// When the current trial's stimulus appeared (monotonic seconds), once it has.
    pub fn onset_s(&self) -> Option<f64> {
        self.onset_s
    }

    /// How many frames the current stimulus has (a clip's frame count; 1 for an image).
    pub fn frames_expected(&mut self, frames: u32) {
        self.frames_expected = frames;
    }

    /// Records (or changes) the answer to question `question` (its index in the protocol) at
    /// monotonic time `at_s`.
    pub fn answer(
        &mut self,
        question: usize,
        value: ResponseValue,
        at_s: f64,
    ) -> Result<(), SessionError> {
        if self.pause_requested || self.write_error.is_some() {
            return Err(SessionError::Paused);
        }
        self.current_trial().ok_or(SessionError::NotInTrial)?;
        let onset = self.onset_s.ok_or(SessionError::NoOnset)?;
        let q = self
            .protocol
            .questions
            .get(question)
            .ok_or(SessionError::NoSuchQuestion(question))?;
        let valid = match (&q.kind, &value) {
            (QuestionKind::Choice { options, .. }, ResponseValue::Option(name)) => {
                options.iter().any(|o| &o.name == name)
            }
            (QuestionKind::Scale { min, max, .. }, ResponseValue::Point(point)) => {
                (min..=max).contains(&point)
            }
            (QuestionKind::Slider { min, max, .. }, ResponseValue::Position(position)) => {
                position.is_finite() && (min..=max).contains(&position)
            }
            _ => false,
        };
        if !valid {
            return Err(SessionError::InvalidAnswer {
                question: q.id.clone(),
                answer: value.to_string(),
            });
        }
        self.answers[question] = Some(Timed {
            value,
            at_s: (at_s - onset).max(0.0),
        });
        Ok(())
    }

    /// The first required question without an answer, if any.
    fn first_unanswered_required(&self) -> Option<&str> {
        self.protocol
            .questions
            .iter()
            .zip(&self.answers)
            .find(|(q, a)| q.required && a.is_none())
            .map(|(q, _)| q.id.as_str())
    }

    pub fn can_continue(&self) -> bool {
        self.current_trial().is_some()
            && self.first_unanswered_required().is_none()
            && !self.pause_requested
    }

    /// A key pressed at monotonic time `at_s`; `key` is a name of [`protocols::model::KEY_NAMES`], `enter` or
    /// `escape` (case-insensitive).
    ///
    /// Escape asks for the experimenter. On a trial, Enter continues once every required
    /// question is answered; a key the protocol binds answers its option or point (of the
    /// first unanswered question binding it, else the first binding it); otherwise digits
    /// 1–9 answer the first unanswered question that takes them: a choice without `keys`
    /// (the n-th option shown) or a scale without `keys` starting at 1 with at most 9 points.
    pub fn key(&mut self, key: &str, at_s: f64) -> KeyOutcome {
        let key = key.to_ascii_lowercase();
        if key == "escape" {
            self.request_pause();
            return KeyOutcome::Pause;
        }
        if self.pause_requested || self.write_error.is_some() || self.current_trial().is_none() {
            return KeyOutcome::Ignored;
        }
        if key == "enter" {
            return if self.can_continue() {
                KeyOutcome::Continue
            } else {
                KeyOutcome::Ignored
            };
        }
        let Some((question, value)) = self.key_answer(&key) else {
            return KeyOutcome::Ignored;
        };
        match self.answer(question, value, at_s) {
            Ok(()) => KeyOutcome::Answered { question },
            Err(_) => KeyOutcome::Ignored,
        }
    }

    /// Which question and answer `key` gives now, if any.
    fn key_answer(&self, key: &str) -> Option<(usize, ResponseValue)> {
        let unanswered = |q: &usize| self.answers[*q].is_none();
        let mut bound: Vec<(usize, ResponseValue)> = Vec::new();
        for (i, q) in self.protocol.questions.iter().enumerate() {
            match &q.kind {
                QuestionKind::Choice { keys, .. } => bound.extend(
                    keys.iter()
                        .filter(|(_, k)| k.as_str() == key)
                        .map(|(option, _)| (i, ResponseValue::Option(option.clone()))),
                ),
                QuestionKind::Scale { keys, .. } => bound.extend(
                    keys.iter()
                        .filter(|(_, k)| k.as_str() == key)
                        .map(|(point, _)| (i, ResponseValue::Point(*point))),
                ),
                QuestionKind::Slider { .. } => {}
            }
        }
        if !bound.is_empty() {
            let index = bound.iter().position(|(q, _)| unanswered(q)).unwrap_or(0);
            return Some(bound.swap_remove(index));
        }
        let digit = key.parse::<usize>().ok().filter(|d| (1..=9).contains(d))?;
        let question = (0..self.protocol.questions.len())
            .filter(|q| unanswered(q))
            .find(|&q| digit_keys(&self.protocol.questions[q]))?;
        match &self.protocol.questions[question].kind {
            QuestionKind::Choice { .. } => {
                let shown = self
                    .schedule
                    .options_shown(&self.protocol.questions[question]);
                let option = shown.get(digit - 1)?;
                Some((question, ResponseValue::Option(option.name.clone())))
            }
            QuestionKind::Scale { max, .. } => {
                let point = i64::try_from(digit).ok().filter(|p| p <= max)?;
                Some((question, ResponseValue::Point(point)))
            }
            QuestionKind::Slider { .. } => None,
        }
    }

    /// The finished trial's record, to be stored; the session does not advance until
    /// [`Session::stored`] says it is on disk.
    pub fn finish_trial(&self) -> Result<TrialRecord, SessionError> {
        if self.pause_requested {
            return Err(SessionError::Paused);
        }
        let trial = self.current_trial().ok_or(SessionError::NotInTrial)?;
        if let Some(id) = self.first_unanswered_required() {
            return Err(SessionError::Unanswered(id.to_owned()));
        }
        Ok(TrialRecord {
            study_id: self.schedule.study_id.clone(),
            app_version: self.info.app_version.clone(),
            protocol_sha256: self.schedule.protocol_sha256.clone(),
            participant_id: self.info.participant_id.clone(),
            session_id: self.info.session_id.clone(),
            condition: self
                .protocol
                .between
                .as_ref()
                .map(|_| self.schedule.condition.clone()),
            seed: self.schedule.study_seed,
            is_practice: trial.is_practice,
            trial_index: trial.trial_index,
            trial_number: trial.trial_number,
            stimulus_set: trial.stimulus_set.clone(),
            stimulus_kind: trial.kind.clone(),
            stimulus_id: trial.stimulus_id.clone(),
            stim_file: trial.stim_file.clone(),
            stim_sha256: self
                .stimulus_hashes
                .get(&trial.stim_file)
                .cloned()
                .unwrap_or_else(|| protocols::record::MISSING.to_owned()),
            levels: trial.levels.clone(),
            responses: self
                .answers
                .iter()
                .map(|a| {
                    a.as_ref().map(|a| Response {
                        value: a.value.clone(),
                        rt_s: a.at_s,
                    })
                })
                .collect(),
            stim_onset_s: self.onset_s,
            frames_expected: self.frames_expected,
            frames_presented: self.frames_presented,
            trial_start_utc: self.trial_start_utc.clone(),
            status: TrialStatus::Completed,
        })
    }

    /// The record of the current trial is on disk: move on (to a break, the next trial or
    /// the end).
    pub fn stored(&mut self) {
        let Screen::Trial { index } = self.screen else {
            return;
        };
        self.write_error = None;
        self.answers = vec![None; self.protocol.questions.len()];
        self.onset_s = None;
        self.frames_presented = None;
        self.frames_expected = 1;
        let next = index + 1;
        let main_done = self.schedule.trials[..next]
            .iter()
            .filter(|t| !t.is_practice)
            .count();
        let was_main = !self.schedule.trials[index].is_practice;
        self.screen = if next >= self.schedule.trials.len() {
            Screen::End
        } else if self
            .break_every
            .is_some_and(|every| was_main && main_done % every == 0)
        {
            Screen::Break {
                after_main: main_done,
                next,
            }
        } else {
            Screen::Trial { index: next }
        };
    }

    /// Storing failed: stay on the trial, keep the answers, show the message.
    pub fn store_failed(&mut self, message: String) {
        self.write_error = Some(message);
    }

    pub fn end_break(&mut self) {
        if let Screen::Break { next, .. } = self.screen {
            self.screen = Screen::Trial { index: next };
        }
    }

    /// Esc: ask the experimenter; the session never quits silently.
    pub fn request_pause(&mut self) {
        self.pause_requested = true;
    }

    pub fn resume(&mut self) {
        self.pause_requested = false;
    }
}

/// Whether digits 1–9 answer `question` by default: a choice or a scale starting at 1 with at
/// most 9 points, without keys of its own.
pub fn digit_keys(question: &Question) -> bool {
    match &question.kind {
        QuestionKind::Choice { keys, .. } => keys.is_empty(),
        QuestionKind::Scale { min, max, keys, .. } => keys.is_empty() && *min == 1 && *max <= 9,
        QuestionKind::Slider { .. } => false,
    }
}
