//! What participants read and when they see it: every participant-facing text (`[texts]`, any
//! UTF-8, with the font files that draw it) and the trial timeline (`[timeline]`).
//!
//! Defaults are plain English texts and today's timeline (no fixation, the stimulus until
//! answered, a clip played once, no timeout, no inter-trial interval). A format 2 protocol must
//! write its own consent text: an information sheet is the lab's, and the study's description
//! (its hypothesis) must not be shown to participants by default.

use std::path::PathBuf;

use serde::Serialize;

/// Every participant-facing text of a session.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Texts {
    pub consent_title: String,
    /// The information sheet shown before consent.
    pub consent: String,
    /// The consent button: what the participant agrees to.
    pub agree: String,
    /// The button that does not agree (the participant page shows it where given; the study
    /// server then sends the participant back with the declined code); `None`: no such button.
    pub decline: Option<String>,
    pub instructions_title: String,
    /// One or more pages.
    pub instructions: Vec<String>,
    /// The button to the next instruction page.
    pub next: String,
    /// The button on the last instruction page.
    pub begin: String,
    /// Shown once after the practice trials, before the main ones; `None`: no such screen.
    pub after_practice: Option<String>,
    /// The button that stores a trial's answers.
    pub continue_label: String,
    pub practice_label: String,
    /// Added to the prompt of a question with `required = false`.
    pub optional_label: String,
    /// Break heading; `{done}` and `{total}` are the main trials done and in all.
    pub break_title: String,
    pub pause_title: String,
    pub pause: String,
    pub resume: String,
    /// The last screen (thanks, debriefing).
    pub end: String,
    /// Beside a button that Enter also presses.
    pub enter_hint: String,
    /// The progress text; `{k}` and `{n}` are the trial number and count of the phase.
    pub progress: String,
    /// Shown on a trial whose answer could not be saved; `{error}` is the reason, `{continue}`
    /// the Continue button's label.
    pub write_error: String,
    /// Questionnaire messages under a field: not answered though required.
    pub answer_required: String,
    /// `{value}` is not a number.
    pub not_a_number: String,
    /// A fraction where a whole number is asked for.
    pub whole_number: String,
    /// Outside `{min}`–`{max}`.
    pub number_range: String,
    /// Longer than `{max}` characters (it has `{length}`).
    pub too_long: String,
    /// Online, while the stimuli load before the trials; `{percent}` is how far.
    pub preloading: String,
    /// Online, when loading takes longer than the protocol's budget and it waits.
    pub slow_preload: String,
    /// Font files (absolute paths, resolved next to the protocol) drawing these texts, in
    /// fallback order after the built-in fonts.
    pub fonts: Vec<FontFile>,
}

/// A font file a protocol names, read and checked at load.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FontFile {
    /// As written in the protocol.
    pub name: String,
    pub path: PathBuf,
    #[serde(skip)]
    pub bytes: Vec<u8>,
}

impl Texts {
    /// The texts of a format 1 protocol: as that format showed them (the study description
    /// on the consent screen).
    pub fn format_1(description: &str) -> Self {
        let description: Vec<&str> = description.split_whitespace().collect();
        Self {
            consent: format!(
                "{}\n\nYour answers are stored under a code, never your name. You may stop at any time.",
                description.join(" ")
            ),
            ..Self::default()
        }
    }
}

impl Default for Texts {
    fn default() -> Self {
        Self {
            consent_title: "Consent".into(),
            consent: String::new(),
            agree: "I agree to take part".into(),
            instructions_title: "Instructions".into(),
            instructions: vec![
                "You will see faces. Answer the questions below each one. Use the mouse, or the keys shown beside the answers; Enter continues.".into(),
            ],
            next: "Next".into(),
            begin: "Begin".into(),
            after_practice: None,
            decline: None,
            continue_label: "Continue".into(),
            practice_label: "Practice trial".into(),
            optional_label: "(optional)".into(),
            break_title: "Break — {done} of {total} trials done".into(),
            pause_title: "Paused".into(),
            pause: "Everything answered so far is saved.".into(),
            resume: "Resume".into(),
            end: "Thank you — the session is complete.".into(),
            enter_hint: "or press Enter".into(),
            progress: "{k} / {n}".into(),
            write_error: "Could not save this answer: {error}. Nothing is lost; fix the problem and press {continue} again.".into(),
            answer_required: "Please answer this question.".into(),
            not_a_number: "“{value}” is not a number.".into(),
            whole_number: "Please enter a whole number.".into(),
            number_range: "Please enter a number from {min} to {max}.".into(),
            too_long: "Please shorten this to {max} characters (it has {length}).".into(),
            preloading: "Loading the study: {percent} %".into(),
            slow_preload: "Loading takes longer than it should; please keep this page open.".into(),
            fonts: Vec::new(),
        }
    }
}

/// How a clip plays.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ClipPlayback {
    /// Once from the onset, then the last frame held.
    Once,
    /// From the start again at the end, until the trial ends.
    Loop,
}

/// How progress is shown on trial screens.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Progress {
    None,
    /// `texts.progress`, e.g. "12 / 91".
    Text,
    /// A thin bar.
    Bar,
}

/// The time course of every trial. Response times are measured from the stimulus onset.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Timeline {
    /// Blank screen before each trial but the session's first, in seconds.
    pub iti_s: f64,
    /// A fixation cross before each stimulus, in seconds (0: none).
    pub fixation_s: f64,
    /// An image shows this long, then a blank until the trial ends; `None`: until answered.
    pub stimulus_s: Option<f64>,
    pub clip: ClipPlayback,
    /// The trial ends this long after the onset, with status `timed_out` and whatever was
    /// answered; `None`: it waits for the answers.
    pub timeout_s: Option<f64>,
    pub progress: Progress,
    /// How large the (square) stimulus area is on screen.
    pub stimulus_size: StimulusSize,
    /// Online: seconds the page may take to load the session's stimuli before the trials,
    /// and what happens past them.
    pub preload_budget_s: f64,
    pub slow_preload: SlowPreload,
}

/// What an online session does when its stimuli take longer than the budget to load.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SlowPreload {
    /// Keep loading, saying so.
    Wait,
    /// End the session, sending the participant back with the server's code for it.
    End,
}

/// The side of the square area a stimulus is fitted into (letterboxed, never stretched).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StimulusSize {
    /// 45 % of the screen height, leaving room for the questions.
    Screen,
    /// This many screen pixels.
    Pixels(u32),
    /// This many degrees of visual angle, through the lab machine's display profile
    /// ([`crate::display`]).
    Degrees(f64),
}

impl Default for Timeline {
    fn default() -> Self {
        Self {
            iti_s: 0.0,
            fixation_s: 0.0,
            stimulus_s: None,
            clip: ClipPlayback::Once,
            timeout_s: None,
            progress: Progress::None,
            stimulus_size: StimulusSize::Screen,
            preload_budget_s: 120.0,
            slow_preload: SlowPreload::Wait,
        }
    }
}
