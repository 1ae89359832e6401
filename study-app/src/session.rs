//! The session as a pure state machine: consent, the `before` questionnaires, instructions,
//! the practice and main trials in the participant's seeded order, optional breaks, the
//! `after` questionnaires, the end. Windows, clocks and disks are outside: the runner
//! ([`crate::runner`]) feeds it events with monotonic timestamps and stores each finished
//! trial's record before telling the session it is stored.

use std::collections::BTreeMap;

use protocols::model::{Protocol, QuestionKind};
use protocols::questionnaire::{Answer, Entry, Questionnaire, When};
use protocols::record::{
    MemberRecord, PairRecord, Response, ResponseValue, TrialRecord, TrialStatus,
};
use protocols::{Schedule, ScheduledTrial};

/// Where the session is.
#[derive(Debug, Clone, PartialEq)]
pub enum Screen {
    Consent,
    /// The instruction pages ([`Session::instruction_page`] says which).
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
    /// The protocol's screen between the practice and the main trials.
    AfterPractice {
        next: usize,
    },
    /// Questionnaire `index` of the protocol's `[[questionnaires]]`.
    Questionnaire {
        index: usize,
    },
    End,
}

/// One answer and its time from stimulus onset (seconds, monotonic clock).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timed<T> {
    pub value: T,
    pub at_s: f64,
}

/// What a trial shows at a moment (the protocol's `[timeline]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrialPhase {
    /// The blank inter-trial interval.
    Interval,
    /// The fixation cross.
    Fixation,
    /// The stimulus (from its onset; the questions are answerable).
    Stimulus,
    /// After an image's `stimulus_ms`: a blank where it was; still answerable.
    Blank,
}

/// What time alone did to the session (see [`Session::tick`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tick {
    Nothing,
    /// The response window closed: store [`Session::finish_timed_out`]'s record.
    TimedOut,
}

/// Seconds a screen (consent, an instruction page, the after-practice screen, a break) shows
/// before Enter may leave it, so a double press cannot skip it unread.
pub const SCREEN_ENTER_DELAY_S: f64 = 0.5;

/// What a key press did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KeyOutcome {
    /// It answered (or changed the answer to) question `question`.
    Answered { question: usize },
    /// Enter with every required question answered: the shell stores the record next.
    Continue,
    /// Escape: the session waits for the experimenter.
    Pause,
    /// Enter moved to another screen (consent given, next instruction page, a break or the
    /// after-practice screen left).
    Advanced,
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
    #[error("the trial's response window has closed")]
    WindowClosed,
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
    /// A paired trial's clips: how much later `b`'s first frame was presented than `a`'s.
    pair_onset_difference_ms: Option<f64>,
    /// Frames the stimulus has (1 for an image).
    frames_expected: u32,
    /// Set by Esc: the session waits for the experimenter to confirm or resume.
    pause_requested: bool,
    /// Set when storing a record failed: the session waits, the answer is kept.
    write_error: Option<String>,
    /// stim_file → SHA-256 as verified against the manifest at start.
    stimulus_hashes: BTreeMap<String, String>,
    instruction_page: usize,
    /// Whether the participant agreed in this run.
    consent_given: bool,
    /// When the current screen (and instruction page) was first ticked (monotonic seconds).
    entered_s: Option<f64>,
    /// The screen and page `entered_s` belongs to.
    entered_for: Option<(Screen, usize)>,
    /// When the current pause began, while paused on a trial.
    paused_since: Option<f64>,
    /// Seconds the current trial has been paused: its response window is extended by them.
    paused_s: f64,
    /// The record whose storing failed, stored again as it is on the next Continue.
    failed_record: Option<TrialRecord>,
    /// Whether the current trial follows another in this run (and so gets the interval).
    after_trial: bool,
    /// The questionnaires whose answers are on disk (this run's and an earlier run's).
    answered_questionnaires: Vec<String>,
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
            pair_onset_difference_ms: None,
            frames_expected: 1,
            pause_requested: false,
            write_error: None,
            stimulus_hashes: BTreeMap::new(),
            instruction_page: 0,
            consent_given: false,
            entered_s: None,
            entered_for: None,
            paused_since: None,
            paused_s: 0.0,
            failed_record: None,
            after_trial: false,
            answered_questionnaires: Vec::new(),
        }
    }

    /// The questionnaires already answered (recorded in an earlier run): they are not shown
    /// again; a resumed session whose trials are all done shows the `after` ones it lacks.
    pub fn with_answered_questionnaires(mut self, ids: Vec<String>) -> Self {
        self.answered_questionnaires = ids;
        if self.screen == Screen::End {
            self.screen = self.after_trials();
        }
        self
    }

    /// The first questionnaire shown at `when` that is not answered yet.
    fn pending_questionnaire(&self, when: When) -> Option<usize> {
        self.protocol
            .questionnaires
            .iter()
            .position(|q| q.when == when && !self.answered_questionnaires.contains(&q.id))
    }

    /// What follows the last trial: an `after` questionnaire, or the end.
    fn after_trials(&self) -> Screen {
        self.pending_questionnaire(When::After)
            .map_or(Screen::End, |index| Screen::Questionnaire { index })
    }

    /// The questionnaire on screen, if one is.
    pub fn current_questionnaire(&self) -> Option<&Questionnaire> {
        match self.screen {
            Screen::Questionnaire { index } => self.protocol.questionnaires.get(index),
            _ => None,
        }
    }

    /// Checks the participant's entries on the questionnaire on screen: the answers to store,
    /// or per field what is wrong (in the participant's words).
    pub fn check_questionnaire(
        &self,
        entries: &[Entry],
    ) -> Result<Vec<Option<Answer>>, Vec<(usize, String)>> {
        match self.current_questionnaire() {
            Some(q) => q.check(entries, &self.protocol.texts),
            None => Err(Vec::new()),
        }
    }

    /// The questionnaire on screen is stored: on to the next one, the instructions (after a
    /// `before` one) or the end (after an `after` one).
    pub fn questionnaire_stored(&mut self) {
        let Some(q) = self.current_questionnaire().cloned() else {
            return;
        };
        self.answered_questionnaires.push(q.id);
        self.entered_s = None;
        self.screen = match q.when {
            When::Before => self
                .pending_questionnaire(When::Before)
                .map_or(Screen::Instructions, |index| Screen::Questionnaire {
                    index,
                }),
            When::After => self.after_trials(),
        };
    }

    /// The verified hashes of the stimulus files, recorded in every row.
    pub fn with_stimulus_hashes(mut self, hashes: BTreeMap<String, String>) -> Self {
        self.stimulus_hashes = hashes;
        self
    }

    pub fn screen(&self) -> &Screen {
        &self.screen
    }

    /// The protocol the session runs.
    pub fn protocol(&self) -> &Protocol {
        &self.protocol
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

    /// The participant agreed; the shell records it in the session file.
    pub fn accept_consent(&mut self) {
        if self.screen == Screen::Consent {
            self.consent_given = true;
            self.screen = self
                .pending_questionnaire(When::Before)
                .map_or(Screen::Instructions, |index| Screen::Questionnaire {
                    index,
                });
        }
    }

    /// Whether consent was given in this run.
    pub fn consent_given(&self) -> bool {
        self.consent_given
    }

    /// The instruction page on screen (0-based).
    pub fn instruction_page(&self) -> usize {
        self.instruction_page
    }

    /// The next instruction page, or the trials after the last one.
    pub fn next_page(&mut self) {
        if self.screen != Screen::Instructions {
            return;
        }
        if self.instruction_page + 1 < self.protocol.texts.instructions.len() {
            self.instruction_page += 1;
        } else {
            self.begin();
        }
    }

    /// From the instructions (any page) to the first trial.
    pub fn begin(&mut self) {
        if self.screen == Screen::Instructions {
            self.screen = if self.schedule.trials.is_empty() {
                self.after_trials()
            } else {
                Screen::Trial { index: 0 }
            };
        }
    }

    /// Time passing: starts each screen's clock at its first tick, counts paused time, and
    /// ends a trial whose response window (`timeout_ms`, extended by any pause) has closed.
    /// The shell ticks every frame before it hands the session any key.
    pub fn tick(&mut self, now_s: f64) -> Tick {
        let here = (self.screen.clone(), self.instruction_page);
        if self.entered_for.as_ref() != Some(&here) {
            self.entered_for = Some(here);
            self.entered_s = Some(now_s);
        }
        if self.pause_requested {
            self.paused_since.get_or_insert(now_s);
            return Tick::Nothing;
        }
        if let Some(since) = self.paused_since.take() {
            self.paused_s += now_s - since;
        }
        if self.write_error.is_none() && self.window_closed(now_s) {
            Tick::TimedOut
        } else {
            Tick::Nothing
        }
    }

    /// Whether the current trial's response window is closed at `at_s`.
    fn window_closed(&self, at_s: f64) -> bool {
        // Compared as instants, not as differences, so a front end that ticks at exactly
        // `onset + timeout` (the simulator) closes the window in that tick.
        match (self.onset_s, self.protocol.timeline.timeout_s) {
            (Some(onset), Some(timeout)) => at_s >= onset + self.paused_s + timeout,
            _ => false,
        }
    }

    /// Whether a screen left by Enter has shown long enough (see [`SCREEN_ENTER_DELAY_S`]);
    /// without ticks (simulation, tests of the pure machine) there is no clock to wait on.
    fn shown_long_enough(&self, at_s: f64) -> bool {
        self.entered_s
            .is_none_or(|entered| at_s - entered >= SCREEN_ENTER_DELAY_S)
    }

    /// What the current trial shows at `now_s` (after [`Session::tick`] started its clock).
    pub fn trial_phase(&self, now_s: f64) -> TrialPhase {
        let timeline = &self.protocol.timeline;
        if let Some(onset) = self.onset_s {
            return match timeline.stimulus_s {
                Some(duration) if now_s - onset >= duration => TrialPhase::Blank,
                _ => TrialPhase::Stimulus,
            };
        }
        let entered = self.entered_s.unwrap_or(now_s);
        let interval = self.interval_s();
        if now_s < entered + interval {
            TrialPhase::Interval
        } else if now_s < entered + interval + timeline.fixation_s {
            TrialPhase::Fixation
        } else {
            TrialPhase::Stimulus
        }
    }

    /// The blank before the current trial: the protocol's interval after another trial of
    /// this run, none before the first.
    fn interval_s(&self) -> f64 {
        if self.after_trial {
            self.protocol.timeline.iti_s
        } else {
            0.0
        }
    }

    /// When the current trial's stimulus is due (monotonic seconds): after its interval and
    /// fixation from the trial's first tick. `None` before that tick and once it has shown.
    pub fn stimulus_due_s(&self) -> Option<f64> {
        self.current_trial()?;
        if self.onset_s.is_some() {
            return None;
        }
        let entered = self.entered_s?;
        Some(entered + self.interval_s() + self.protocol.timeline.fixation_s)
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

    /// A paired trial's clips: how much later (ms) place `b`'s first frame was presented
    /// than place `a`'s.
    pub fn pair_onset_difference(&mut self, ms: f64) {
        self.pair_onset_difference_ms = Some(ms);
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
        if self.window_closed(at_s) {
            return Err(SessionError::WindowClosed);
        }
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
        if self.write_error.is_some() {
            // Enter retries the write that failed, as Continue does; nothing else changes.
            return if key == "enter" && (self.failed_record.is_some() || self.can_continue()) {
                KeyOutcome::Continue
            } else {
                KeyOutcome::Ignored
            };
        }
        if self.pause_requested {
            return KeyOutcome::Ignored;
        }
        if key == "enter" && self.current_trial().is_none() {
            let before = (self.screen.clone(), self.instruction_page);
            if !self.shown_long_enough(at_s) {
                return KeyOutcome::Ignored;
            }
            match &before.0 {
                Screen::Consent => self.accept_consent(),
                Screen::Instructions => self.next_page(),
                Screen::AfterPractice { .. } | Screen::Break { .. } => self.end_break(),
                _ => {}
            }
            if (self.screen.clone(), self.instruction_page) != before {
                return KeyOutcome::Advanced;
            }
        }
        if self.current_trial().is_none() {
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
            .find(|&q| self.protocol.questions[q].takes_default_digits())?;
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
        if let Some(id) = self.first_unanswered_required() {
            return Err(SessionError::Unanswered(id.to_owned()));
        }
        self.record(TrialStatus::Completed)
    }

    /// The record of a trial whose response window closed: whatever was answered, status
    /// `timed_out`.
    pub fn finish_timed_out(&self) -> Result<TrialRecord, SessionError> {
        self.record(TrialStatus::TimedOut)
    }

    fn record(&self, status: TrialStatus) -> Result<TrialRecord, SessionError> {
        let trial = self.current_trial().ok_or(SessionError::NotInTrial)?;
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
            status,
            pair: trial.pair.as_ref().map(|pair| {
                let member = |m: &protocols::schedule::ScheduledMember| MemberRecord {
                    stimulus_id: m.stimulus_id.clone(),
                    stim_file: m.stim_file.clone(),
                    stim_sha256: self
                        .stimulus_hashes
                        .get(&m.stim_file)
                        .cloned()
                        .unwrap_or_else(|| protocols::record::MISSING.to_owned()),
                    level: m.level.clone(),
                };
                PairRecord {
                    layout: self
                        .protocol
                        .stimulus_set(&trial.stimulus_set)
                        .and_then(|s| s.pairs.as_ref())
                        .map_or("side_by_side", |p| p.layout.as_str())
                        .to_owned(),
                    a: member(&pair.a),
                    b: member(&pair.b),
                    onset_difference_ms: self.pair_onset_difference_ms,
                }
            }),
        })
    }

    /// The record of the current trial is on disk: move on (to a break, the next trial or
    /// the end).
    pub fn stored(&mut self) {
        let Screen::Trial { index } = self.screen else {
            return;
        };
        self.write_error = None;
        self.failed_record = None;
        self.paused_s = 0.0;
        self.paused_since = None;
        self.answers = vec![None; self.protocol.questions.len()];
        self.onset_s = None;
        self.frames_presented = None;
        self.pair_onset_difference_ms = None;
        self.frames_expected = 1;
        self.entered_s = None;
        self.after_trial = true;
        let next = index + 1;
        let main_done = self.schedule.trials[..next]
            .iter()
            .filter(|t| !t.is_practice)
            .count();
        let was_main = !self.schedule.trials[index].is_practice;
        let practice_done = !was_main
            && self
                .schedule
                .trials
                .get(next)
                .is_some_and(|t| !t.is_practice);
        self.screen = if next >= self.schedule.trials.len() {
            self.after_trials()
        } else if practice_done && self.protocol.texts.after_practice.is_some() {
            Screen::AfterPractice { next }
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

    /// Storing `record` failed: stay on the trial, keep it (the next Continue stores this
    /// same record, a timed-out one included), show the message.
    pub fn store_failed(&mut self, message: String, record: TrialRecord) {
        self.write_error = Some(message);
        self.failed_record = Some(record);
    }

    /// The record waiting to be stored again after a failed write.
    pub fn failed_record(&self) -> Option<&TrialRecord> {
        self.failed_record.as_ref()
    }

    /// The consent could not be written to the session file: back to the consent screen,
    /// so no trial runs without a recorded agreement.
    pub fn consent_unrecorded(&mut self) {
        if self.consent_given
            && matches!(
                self.screen,
                Screen::Instructions | Screen::Questionnaire { .. }
            )
        {
            self.consent_given = false;
            self.instruction_page = 0;
            self.screen = Screen::Consent;
        }
    }

    /// Leaves a break or the after-practice screen for the next trial.
    pub fn end_break(&mut self) {
        if let Screen::Break { next, .. } | Screen::AfterPractice { next } = self.screen {
            self.screen = Screen::Trial { index: next };
            self.entered_s = None;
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
