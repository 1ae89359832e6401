//! The session as a pure state machine: consent, instructions, the practice and main trials
//! in the participant's seeded order, optional breaks, the end. Windows, clocks and disks are
//! outside: the GUI (or the simulator) feeds events with monotonic timestamps and stores each
//! finished trial's record before telling the session it is stored.

use protocols::model::{Protocol, QuestionKind};
use protocols::record::{TrialRecord, TrialStatus};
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

/// The three answers of the current trial; each may be changed until Continue.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Answers {
    pub expression: Option<Timed<String>>,
    pub intensity: Option<Timed<i64>>,
    pub appeal: Option<Timed<i64>>,
}

/// What a question is answered with.
#[derive(Debug, Clone, PartialEq)]
pub enum Answer {
    Expression(String),
    Intensity(i64),
    Appeal(i64),
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SessionError {
    #[error("not on a trial screen")]
    NotInTrial,
    #[error("the stimulus has not been shown yet")]
    NoOnset,
    #[error("`{0}` is not an answer to this question")]
    InvalidAnswer(String),
    #[error("all three questions must be answered before continuing")]
    Unanswered,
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
    schedule: Schedule,
    info: SessionInfo,
    options: Vec<String>,
    scale: (i64, i64),
    break_every: Option<usize>,
    character_roles: Vec<(String, String)>,
    screen: Screen,
    answers: Answers,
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
    stimulus_hashes: std::collections::BTreeMap<String, String>,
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
        let options = protocol.choice_names();
        let scale = protocol
            .questions
            .iter()
            .find_map(|q| match &q.kind {
                QuestionKind::Scale { min, max, .. } => Some((*min, *max)),
                _ => None,
            })
            .unwrap_or((1, 7));
        let character_roles = protocol
            .character_factor()
            .map(|f| {
                f.levels
                    .iter()
                    .filter_map(|l| {
                        f.role_of(&l.name)
                            .map(|r| (l.name.clone(), r.as_str().to_owned()))
                    })
                    .collect()
            })
            .unwrap_or_default();
        let screen = if resume_at == 0 {
            Screen::Consent
        } else if resume_at >= schedule.trials.len() {
            Screen::End
        } else {
            Screen::Trial { index: resume_at }
        };
        Self {
            schedule,
            info,
            options,
            scale,
            break_every: protocol.breaks.as_ref().map(|b| b.every),
            character_roles,
            screen,
            answers: Answers::default(),
            onset_s: None,
            trial_start_utc: String::new(),
            frames_presented: None,
            frames_expected: 1,
            pause_requested: false,
            write_error: None,
            stimulus_hashes: std::collections::BTreeMap::new(),
        }
    }

    /// The verified hashes of the stimulus files, recorded in every row.
    pub fn with_stimulus_hashes(
        mut self,
        hashes: std::collections::BTreeMap<String, String>,
    ) -> Self {
        self.stimulus_hashes = hashes;
        self
    }

    pub fn screen(&self) -> &Screen {
        &self.screen
    }

    pub fn schedule(&self) -> &Schedule {
        &self.schedule
    }

    pub fn answers(&self) -> &Answers {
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

    /// Records (or changes) an answer at monotonic time `at_s`.
    pub fn answer(&mut self, answer: Answer, at_s: f64) -> Result<(), SessionError> {
        if self.pause_requested || self.write_error.is_some() {
            return Err(SessionError::Paused);
        }
        self.current_trial().ok_or(SessionError::NotInTrial)?;
        let onset = self.onset_s.ok_or(SessionError::NoOnset)?;
        let since = (at_s - onset).max(0.0);
        let (lo, hi) = self.scale;
        match answer {
            Answer::Expression(choice) => {
                if !self.options.contains(&choice) {
                    return Err(SessionError::InvalidAnswer(choice));
                }
                self.answers.expression = Some(Timed {
                    value: choice,
                    at_s: since,
                });
            }
            Answer::Intensity(v) | Answer::Appeal(v) if !(lo..=hi).contains(&v) => {
                return Err(SessionError::InvalidAnswer(v.to_string()));
            }
            Answer::Intensity(v) => {
                self.answers.intensity = Some(Timed {
                    value: v,
                    at_s: since,
                })
            }
            Answer::Appeal(v) => {
                self.answers.appeal = Some(Timed {
                    value: v,
                    at_s: since,
                })
            }
        }
        Ok(())
    }

    pub fn can_continue(&self) -> bool {
        self.answers.expression.is_some()
            && self.answers.intensity.is_some()
            && self.answers.appeal.is_some()
            && !self.pause_requested
    }

    /// The finished trial's record, to be stored; the session does not advance until
    /// [`Session::stored`] says it is on disk.
    pub fn finish_trial(&self) -> Result<TrialRecord, SessionError> {
        if self.pause_requested {
            return Err(SessionError::Paused);
        }
        let trial = self.current_trial().ok_or(SessionError::NotInTrial)?;
        let (Some(expression), Some(intensity), Some(appeal)) = (
            &self.answers.expression,
            &self.answers.intensity,
            &self.answers.appeal,
        ) else {
            return Err(SessionError::Unanswered);
        };
        let character = trial.levels.get("character").cloned();
        let target = trial.levels.get("emotion").cloned();
        Ok(TrialRecord {
            study_id: self.schedule.study_id.clone(),
            app_version: self.info.app_version.clone(),
            protocol_sha256: self.schedule.protocol_sha256.clone(),
            participant_id: self.info.participant_id.clone(),
            session_id: self.info.session_id.clone(),
            condition: self.schedule.condition.clone(),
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
            character_role: character.as_ref().and_then(|c| {
                self.character_roles
                    .iter()
                    .find(|(n, _)| n == c)
                    .map(|(_, r)| r.clone())
            }),
            character,
            method: trial.levels.get("method").cloned(),
            correct: target.as_ref().map(|t| u8::from(*t == expression.value)),
            target_emotion: target,
            response_emotion: Some(expression.value.clone()),
            rating_intensity: Some(intensity.value),
            rating_appeal: Some(appeal.value),
            rt_choice_s: Some(expression.at_s),
            rt_intensity_s: Some(intensity.at_s),
            rt_appeal_s: Some(appeal.at_s),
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
        self.answers = Answers::default();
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
