//! What a participant's page did, given to the session runner: the page runs each trial's
//! timeline itself (its interval, fixation, stimulus and the answers, timed on the browser's
//! clock) and sends the trial whole; the server replays it into the same runner the lab
//! window drives, on a [`ManualClock`] — the interval and fixation at the protocol's times,
//! each key and answer at the page's time from its onset, then Continue (or the window
//! closing) — so the runner checks every answer and stores the row exactly as in the lab.
//! Pure: no sockets, no files (the store is the caller's).

use protocols::questionnaire::Entry;
use protocols::record::ResponseValue;
use serde::Deserialize;

use crate::runner::clock::ManualClock;
use crate::runner::store::SessionStore;
use crate::runner::{Event, Refusal, Runner};
use crate::session::{SCREEN_ENTER_DELAY_S, Screen};

/// One event of the page.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum PageEvent {
    /// The screen's button (agree, next, begin, continue after a break).
    Continue,
    /// The consent's decline button: the session ends with nothing stored.
    Decline,
    /// The stimuli did not load within the protocol's budget and it says `slow_preload =
    /// "end"`: the session ends, keeping what was stored.
    PreloadFailed,
    /// Questionnaire `index`'s page, submitted.
    Questionnaire {
        index: usize,
        entries: Vec<PageEntry>,
    },
    /// Trial `index`, done: its keys and clicks from the onset, how it ended, the clip's
    /// frame log and what happened to the page meanwhile.
    Trial {
        index: usize,
        inputs: Vec<TrialInput>,
        end: TrialEnd,
        #[serde(default)]
        frames: Option<FrameLog>,
        #[serde(default)]
        page_events: Vec<PageHappening>,
    },
}

/// A questionnaire field's entry as typed.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PageEntry {
    Text(String),
    Choice(Option<String>),
    Multiple(Vec<String>),
}

impl From<PageEntry> for Entry {
    fn from(entry: PageEntry) -> Self {
        match entry {
            PageEntry::Text(t) => Entry::Text(t),
            PageEntry::Choice(c) => Entry::Choice(c),
            PageEntry::Multiple(m) => Entry::Multiple(m),
        }
    }
}

/// A key or a click during a trial, at milliseconds from the stimulus onset.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum TrialInput {
    Key {
        key: String,
        at_ms: f64,
    },
    Answer {
        question: usize,
        value: ResponseValue,
        at_ms: f64,
    },
}

/// A clip's presentation as the browser reported it (`requestVideoFrameCallback`): the frames
/// the clip has, the distinct frames presented in its first pass, and per presented frame its
/// number, when the compositor presented it and when it was due (ms from the onset).
#[derive(Debug, Clone, PartialEq, serde::Serialize, Deserialize)]
pub struct FrameLog {
    pub expected: u32,
    pub presented: u32,
    #[serde(default)]
    pub log: Vec<(u32, f64, f64)>,
    /// Side by side: how much later (ms) place `b`'s first frame was presented than `a`'s.
    #[serde(default)]
    pub pair_onset_difference_ms: Option<f64>,
}

/// Something that happened to the page during a trial: `blur`, `focus`, `hidden`, `visible`,
/// `fullscreen_exit`, at ms from the trial's start.
#[derive(Debug, Clone, PartialEq, serde::Serialize, Deserialize)]
pub struct PageHappening {
    pub kind: String,
    pub at_ms: f64,
}

/// How a trial ended, at milliseconds from the onset.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum TrialEnd {
    /// Continue (the button or Enter).
    Continue { at_ms: f64 },
    /// The response window closed.
    Timeout,
}

/// Why a page's event was not applied.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DriveError {
    #[error(transparent)]
    Refused(#[from] Refusal),
    /// The event is for another screen than the session's (a stale page): it gets the state.
    #[error("the page is behind the session: it is on {0}")]
    OtherScreen(String),
    /// The runner could not store the row (it keeps it; the page retries).
    #[error("the trial could not be stored: {0}")]
    NotStored(String),
}

/// A session's runner with the server's time for it: seconds on its manual clock, moved on
/// by each event (a screen's button at least [`SCREEN_ENTER_DELAY_S`] after the screen).
#[derive(Debug)]
pub struct Driven<S: SessionStore> {
    pub runner: Runner<S, ManualClock>,
    pub now_s: f64,
}

impl<S: SessionStore> Driven<S> {
    pub fn new(runner: Runner<S, ManualClock>) -> Self {
        Self { runner, now_s: 0.0 }
    }

    fn at(&mut self, s: f64) -> Result<(), Refusal> {
        self.now_s = self.now_s.max(s);
        self.runner.clock_mut().set(self.now_s);
        self.runner.handle(Event::Tick)
    }

    /// Applies one page event. An event for a trial or questionnaire already stored is
    /// acknowledged again without effect (a retried request).
    pub fn apply(&mut self, event: PageEvent) -> Result<(), DriveError> {
        let screen = self.runner.session().screen().clone();
        match event {
            PageEvent::Continue => {
                if matches!(
                    screen,
                    Screen::Trial { .. } | Screen::Questionnaire { .. } | Screen::End
                ) {
                    return Err(DriveError::OtherScreen(screen_name(&screen)));
                }
                self.at(self.now_s + SCREEN_ENTER_DELAY_S + 0.1)?;
                self.runner.handle(Event::Continue)?;
                Ok(())
            }
            PageEvent::Decline => {
                if screen != Screen::Consent {
                    return Err(DriveError::OtherScreen(screen_name(&screen)));
                }
                self.runner.handle(Event::Withdraw)?;
                Ok(())
            }
            PageEvent::PreloadFailed => {
                let protocol = self.runner.session().protocol();
                if protocol.timeline.slow_preload != protocols::texts::SlowPreload::End {
                    return Err(DriveError::Refused(Refusal::NotNow));
                }
                self.runner.handle(Event::Withdraw)?;
                Ok(())
            }
            PageEvent::Questionnaire { index, entries } => match screen {
                Screen::Questionnaire { index: current } if current == index => {
                    self.at(self.now_s + 1.0)?;
                    match self.runner.handle(Event::Questionnaire(
                        entries.into_iter().map(Entry::from).collect(),
                    )) {
                        // The page redraws the form with the problems the view carries.
                        Err(Refusal::Questionnaire(_)) => return Ok(()),
                        other => other?,
                    }
                    if let (_, Some(error)) = self.runner.questionnaire_feedback() {
                        return Err(DriveError::NotStored(error.to_owned()));
                    }
                    Ok(())
                }
                // Answered already (a retry after the answer was stored).
                _ if self.questionnaire_done(index) => Ok(()),
                other => Err(DriveError::OtherScreen(screen_name(&other))),
            },
            PageEvent::Trial {
                index,
                inputs,
                end,
                frames,
                ..
            } => match screen {
                Screen::Trial { index: current } if current == index => {
                    // A row whose write failed is stored again, not replayed: its answers
                    // stand (a resend of the same trial after a 503).
                    if self.runner.session().failed_record().is_some() {
                        self.runner.handle(Event::Continue)?;
                    } else {
                        check_times(&inputs, &end)?;
                        self.trial(inputs, end, frames.as_ref())?;
                    }
                    if let Some(error) = self.runner.session().write_error() {
                        return Err(DriveError::NotStored(error.to_owned()));
                    }
                    Ok(())
                }
                _ if index < self.runner.recorded_trials() => Ok(()),
                other => Err(DriveError::OtherScreen(screen_name(&other))),
            },
        }
    }

    /// Whether the session is past questionnaire `index` (it was stored: a questionnaire's
    /// screen is left only by storing its answers).
    fn questionnaire_done(&self, index: usize) -> bool {
        match self.runner.session().screen() {
            Screen::Consent => false,
            Screen::Questionnaire { index: current } => *current > index,
            _ => index < self.runner.session().protocol().questionnaires.len(),
        }
    }

    /// One trial, as the simulator gives it (`simulate::simulated_trial`): its first tick,
    /// the protocol's interval and fixation to the onset (a sequential pair's first member
    /// and gap too), the page's frame counts, the inputs at the page's times from the onset,
    /// then the end.
    fn trial(
        &mut self,
        inputs: Vec<TrialInput>,
        end: TrialEnd,
        frames: Option<&FrameLog>,
    ) -> Result<(), Refusal> {
        self.at(self.now_s + 0.001)?;
        if let Some(due) = self.runner.session().stimulus_due_s() {
            self.at(due)?;
        }
        while self.runner.session().onset_s().is_none() {
            let Some(due) = self.runner.sequential_due_s() else {
                break;
            };
            self.at(due)?;
        }
        let Some(onset) = self.runner.session().onset_s() else {
            return Err(Refusal::NotNow);
        };
        // The page played the clip itself: its frame counts go into the row.
        if let Some(frames) = frames {
            self.runner.report_frames(
                frames.expected,
                frames.presented,
                frames.pair_onset_difference_ms,
            );
        }
        let closes = self
            .runner
            .session()
            .protocol()
            .timeline
            .timeout_s
            .map(|t| onset + t);
        for input in inputs {
            let (at_ms, event) = match input {
                // Escape asks for the experimenter in the lab; online there is none, and
                // Enter is the trial's end, which the page sends as such.
                TrialInput::Key { key, .. } if matches!(key.as_str(), "escape" | "enter") => {
                    continue;
                }
                TrialInput::Key { key, at_ms } => (at_ms, Event::Key(key)),
                TrialInput::Answer {
                    question,
                    value,
                    at_ms,
                } => (at_ms, Event::Answer { question, value }),
            };
            let at = onset + at_ms.max(0.0) / 1000.0;
            // Nothing after the window closed counts, as in the lab.
            if closes.is_some_and(|c| at >= c) {
                continue;
            }
            self.runner.clock_mut().set(self.now_s.max(at));
            self.now_s = self.now_s.max(at);
            self.runner.handle(event)?;
            if !matches!(self.runner.session().screen(), Screen::Trial { .. }) {
                // Enter with every answer given ended the trial.
                return Ok(());
            }
        }
        match (end, closes) {
            (TrialEnd::Timeout, Some(closes)) => self.at(closes),
            (TrialEnd::Continue { at_ms }, closes) => {
                let at = onset + at_ms.max(0.0) / 1000.0;
                match closes {
                    Some(c) if at >= c => self.at(c),
                    _ => {
                        self.at(at)?;
                        self.runner.handle(Event::Continue)
                    }
                }
            }
            (TrialEnd::Timeout, None) => Err(Refusal::NotNow),
        }
    }
}

/// The longest a trial's time may be from its onset (a day): a page's times outside 0 to this
/// are refused, so no clock is set past what a date can hold.
const LONGEST_TRIAL_MS: f64 = 86_400_000.0;

/// Refuses a trial whose times are not milliseconds from 0 to [`LONGEST_TRIAL_MS`].
fn check_times(inputs: &[TrialInput], end: &TrialEnd) -> Result<(), DriveError> {
    let times = inputs
        .iter()
        .map(|i| match i {
            TrialInput::Key { at_ms, .. } | TrialInput::Answer { at_ms, .. } => *at_ms,
        })
        .chain(match end {
            TrialEnd::Continue { at_ms } => Some(*at_ms),
            TrialEnd::Timeout => None,
        });
    for at_ms in times {
        if !(0.0..=LONGEST_TRIAL_MS).contains(&at_ms) {
            return Err(DriveError::Refused(Refusal::NotNow));
        }
    }
    Ok(())
}

/// A screen's name for messages.
pub fn screen_name(screen: &Screen) -> String {
    match screen {
        Screen::Consent => "the consent".into(),
        Screen::Instructions => "the instructions".into(),
        Screen::Trial { index } => format!("trial {index}"),
        Screen::Break { .. } => "a break".into(),
        Screen::AfterPractice { .. } => "the end of the practice".into(),
        Screen::Questionnaire { index } => format!("questionnaire {index}"),
        Screen::End => "the end".into(),
    }
}
