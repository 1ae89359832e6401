//! The session runner: the one driver of a session, for every front end. It owns the
//! session's state machine ([`Session`], with its schedule), its storage ([`store::SessionStore`]),
//! its clock ([`clock::Clock`]) and its media (each clip's decoder queue, [`crate::frames`]); it
//! takes [`Event`]s — time passing, keys, answers, the screen's button, a questionnaire page,
//! pause, resume, withdraw — and says what to show: the screen ([`Runner::session`]) and the
//! stimulus area ([`Runner::stimulus_area`], a list of stimuli: one, or a pair's two side by
//! side, whose clips start on the same tick).
//!
//! The lab window (`gui`) draws its state and sends it events; `simulate` and the study server
//! (`online`) drive it on a [`clock::ManualClock`]. No front end stores anything itself: the
//! runner stores each answer before the session moves on (one call site), records the consent
//! before any trial, and keeps a record whose write failed to store it again.

pub mod clock;
mod playback;
mod sequential;
pub mod store;
use std::path::{Path, PathBuf};

use protocols::questionnaire::Entry;
use protocols::record::{ResponseValue, TrialRecord};
use protocols::texts::ClipPlayback;

use crate::frames::{ClipInfo, Frame};
use crate::launch::Stimulus;
use crate::session::{KeyOutcome, Screen, Session, SessionError, Tick, TrialPhase};
use crate::storage::Store;
use clock::{Clock, SystemClock};
use playback::Playback;
use store::SessionStore;

/// What a front end tells the runner. Each event is handled at the clock's time, after time
/// itself ([`Event::Tick`]) — so a key in the tick that closes a response window cannot
/// answer late.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// Time passing: a window's repaint, a server's request. Ends a timed-out trial, starts
    /// and advances clips, shows the stimulus when it is due.
    Tick,
    /// A key pressed, by name (`enter`, `escape`, a letter, a digit, `space`, `f1`…).
    Key(String),
    /// A click on an answer to question `question` (its index in the protocol).
    Answer {
        question: usize,
        value: ResponseValue,
    },
    /// The screen's button: agree, next page or begin, continue after a break, and on a
    /// trial Continue (stores the record, or retries the write that failed).
    Continue,
    /// A questionnaire page's entries, submitted: stored when every field is right.
    Questionnaire(Vec<Entry>),
    /// The participant asks for the experimenter (Escape does the same).
    Pause,
    /// The experimenter resumes the session.
    Resume,
    /// The participant withdraws (the experimenter ends the session on the pause screen):
    /// the runner closes; what was stored stays, and the session can be resumed later.
    /// Deleting the data is `study-app withdraw`'s.
    Withdraw,
}

/// Why the runner did not act on an event.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    #[error(transparent)]
    Session(#[from] SessionError),
    /// The page's entries, each problem by field (in the participant's words).
    #[error("the questionnaire's answers are not complete: {0:?}")]
    Questionnaire(Vec<(usize, String)>),
    #[error("the session is paused")]
    Paused,
    #[error("not an event of this screen")]
    NotNow,
    #[error("the session has ended")]
    Closed,
}

/// What the stimulus area holds now (the area keeps its place on every trial screen).
#[derive(Debug, Clone, PartialEq)]
pub enum StimulusArea {
    /// Nothing: the interval, an image's blank after `stimulus_ms`, a clip's first frame
    /// being readied, or not a trial.
    Empty,
    /// The fixation cross.
    Fixation,
    /// The stimuli shown, side by side at equal size: one, or a pair's members in place
    /// order (`a` left, `b` right).
    Stimuli(Vec<Picture>),
}

/// One stimulus shown; `member` is its place in a pair (0: `a`, 1: `b`; 0 for a single
/// stimulus).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Picture {
    /// Trial `trial`'s image, handed over at the start by [`Runner::take_images`].
    Image { trial: usize, member: usize },
    /// Trial `trial`'s clip at frame `frame`: the newest frame [`Runner::take_frames`] handed
    /// over for this member.
    ClipFrame {
        trial: usize,
        member: usize,
        frame: u64,
    },
}

/// A session being run: see the module documentation.
#[derive(Debug)]
pub struct Runner<S: SessionStore = Store, C: Clock = SystemClock> {
    session: Session,
    store: S,
    clock: C,
    /// Per trial and member: the image, until the front end takes it at the start.
    images: Vec<Vec<Option<image::RgbaImage>>>,
    /// Per trial and member: the clip file and what its probe found (hash-checked at the
    /// start).
    clips: Vec<Vec<Option<(PathBuf, ClipInfo)>>>,
    /// The clips being shown, one per member: streaming from their trial's first tick.
    playing: Vec<Playback>,
    /// Per member, the newest clip frame the front end has not taken yet.
    fresh_frames: Vec<(usize, Frame)>,
    area: StimulusArea,
    /// Whether the state changes with time alone (the front end should tick again soon).
    time_driven: bool,
    /// Why the current trial's stimulus cannot be shown (a clip that stopped decoding).
    media_error: Option<String>,
    /// Whether this run's consent is stored, and why storing it failed.
    consent_recorded: bool,
    consent_error: Option<String>,
    /// The questionnaire page's problems at its last submission, and why storing failed.
    questionnaire_problems: Vec<(usize, String)>,
    questionnaire_error: Option<String>,
    /// Where each clip's presented frames are logged (`run --frame-log`).
    frame_log: Option<PathBuf>,
    /// Lines for the experimenter's terminal (clip timing), until taken.
    notes: Vec<String>,
    withdrawn: bool,
    /// The current trial's sequential pair's first member, once it has shown.
    first: Option<sequential::FirstMember>,
}

impl<S: SessionStore, C: Clock> Runner<S, C> {
    /// Runs `session`, storing into `store` on `clock`. Without stimuli (the simulator), every
    /// stimulus shows at once when due.
    pub fn new(session: Session, store: S, clock: C) -> Self {
        Self {
            session,
            store,
            clock,
            images: Vec::new(),
            clips: Vec::new(),
            playing: Vec::new(),
            fresh_frames: Vec::new(),
            area: StimulusArea::Empty,
            time_driven: false,
            media_error: None,
            consent_recorded: false,
            consent_error: None,
            questionnaire_problems: Vec::new(),
            questionnaire_error: None,
            frame_log: None,
            notes: Vec::new(),
            withdrawn: false,
            first: None,
        }
    }

    /// Per trial its stimuli (one, or a pair's two in place order), as [`crate::launch`]
    /// read them.
    pub fn with_stimuli(mut self, stimuli: Vec<Vec<Stimulus>>) -> Self {
        for members in stimuli {
            let (mut images, mut clips) = (Vec::new(), Vec::new());
            for stimulus in members {
                match stimulus {
                    Stimulus::Image(image) => {
                        images.push(Some(image));
                        clips.push(None);
                    }
                    Stimulus::Clip { path, info } => {
                        images.push(None);
                        clips.push(Some((path, info)));
                    }
                }
            }
            self.images.push(images);
            self.clips.push(clips);
        }
        self
    }

    /// Logs each clip's presented frames (trial, frame, due and presented milliseconds from
    /// the onset) to a CSV at `path`, appending.
    pub fn with_frame_log(mut self, path: Option<PathBuf>) -> Self {
        self.frame_log = path;
        self
    }

    /// The state machine, to draw its screen (read only: events change it).
    pub fn session(&self) -> &Session {
        &self.session
    }

    pub fn store(&self) -> &S {
        &self.store
    }

    pub fn clock_mut(&mut self) -> &mut C {
        &mut self.clock
    }

    /// The trials' images by (trial, member), taken once by the front end (as textures).
    pub fn take_images(&mut self) -> Vec<((usize, usize), image::RgbaImage)> {
        let mut out = Vec::new();
        for (trial, members) in self.images.iter_mut().enumerate() {
            for (member, image) in members.iter_mut().enumerate() {
                if let Some(image) = image.take() {
                    out.push(((trial, member), image));
                }
            }
        }
        out
    }

    /// Per member, the newest clip frame to show (replacing the one on screen), once.
    pub fn take_frames(&mut self) -> Vec<(usize, Frame)> {
        std::mem::take(&mut self.fresh_frames)
    }

    /// Lines for the experimenter's terminal since the last call.
    pub fn take_notes(&mut self) -> Vec<String> {
        std::mem::take(&mut self.notes)
    }

    /// What the stimulus area holds, as of the last event.
    pub fn stimulus_area(&self) -> &StimulusArea {
        &self.area
    }

    /// Whether the state changes with time alone, so the front end should tick again soon
    /// (a clip playing, an interval, a response window).
    pub fn time_driven(&self) -> bool {
        self.time_driven
    }

    /// Why the current trial's stimulus cannot be shown, if it cannot.
    pub fn media_error(&self) -> Option<&str> {
        self.media_error.as_deref()
    }

    /// Why the consent could not be stored (the participant is back on the consent screen).
    pub fn consent_error(&self) -> Option<&str> {
        self.consent_error.as_deref()
    }

    /// The questionnaire page's problems by field at its last submission, and why storing
    /// its answers failed.
    pub fn questionnaire_feedback(&self) -> (&[(usize, String)], Option<&str>) {
        (
            &self.questionnaire_problems,
            self.questionnaire_error.as_deref(),
        )
    }

    /// Clip frames (and a side-by-side pair's onset difference) as a web page measured them.
    pub fn report_frames(&mut self, expected: u32, presented: u32, pair_ms: Option<f64>) {
        self.session.frames_expected(expected);
        self.session.frames_presented(presented);
        pair_ms.inspect(|ms| self.session.pair_onset_difference(*ms));
    }

    /// Trials stored so far.
    pub fn recorded_trials(&self) -> usize {
        self.store.recorded_trials()
    }

    /// Whether the participant withdrew (the runner takes no more events).
    pub fn withdrawn(&self) -> bool {
        self.withdrawn
    }

    /// Handles `event` at the clock's time.
    pub fn handle(&mut self, event: Event) -> Result<(), Refusal> {
        if self.withdrawn {
            return Err(Refusal::Closed);
        }
        let now = self.clock.now_s();
        self.advance(now);
        let before = self.session.screen().clone();
        let handled = match event {
            Event::Tick => Ok(()),
            Event::Key(key) => match self.session.key(&key, now) {
                KeyOutcome::Continue => self.continue_trial(),
                _ => Ok(()),
            },
            Event::Answer { question, value } => self
                .session
                .answer(question, value, now)
                .map_err(Refusal::from),
            Event::Continue => self.press_continue(),
            Event::Questionnaire(entries) => self.submit_questionnaire(&entries),
            Event::Pause => {
                self.session.request_pause();
                Ok(())
            }
            Event::Resume => {
                self.session.resume();
                Ok(())
            }
            Event::Withdraw => {
                self.end_playback();
                self.withdrawn = true;
                self.area = StimulusArea::Empty;
                self.time_driven = false;
                Ok(())
            }
        };
        self.record_consent_if_given();
        if self.session.screen() != &before {
            // The next screen is laid out at the next tick, its clock starting then.
            self.area = StimulusArea::Empty;
            self.time_driven = true;
        }
        handled
    }

    /// The screen's button.
    fn press_continue(&mut self) -> Result<(), Refusal> {
        if self.session.pause_requested() {
            return Err(Refusal::Paused);
        }
        match self.session.screen() {
            Screen::Consent => self.session.accept_consent(),
            Screen::Instructions => self.session.next_page(),
            Screen::AfterPractice { .. } | Screen::Break { .. } => self.session.end_break(),
            Screen::Trial { .. } => return self.continue_trial(),
            Screen::Questionnaire { .. } | Screen::End => return Err(Refusal::NotNow),
        }
        Ok(())
    }

    /// Continue on a trial: the record whose write failed, stored again as it is, or the
    /// finished trial's record.
    fn continue_trial(&mut self) -> Result<(), Refusal> {
        let record = match self.session.failed_record() {
            Some(record) => record.clone(),
            None => self.session.finish_trial()?,
        };
        self.store_record(record);
        Ok(())
    }

    /// Stores `record` and moves on, or keeps it in the session to be stored again. The one
    /// place a trial's answers are written.
    fn store_record(&mut self, record: TrialRecord) {
        match self.store.append(&record) {
            Ok(()) => self.session.stored(),
            Err(e) => self.session.store_failed(e.to_string(), record),
        }
    }

    /// The consent, stored as soon as it is given; no trial runs before it is.
    fn record_consent_if_given(&mut self) {
        if !self.session.consent_given() || self.consent_recorded {
            return;
        }
        let texts = &self.session.protocol().texts;
        let agreed = format!("{}\n{}", texts.consent, texts.agree);
        let sha256 = protocols::hex_sha256(agreed.as_bytes());
        match self.store.record_consent(&self.clock.utc(), &sha256) {
            Ok(()) => {
                self.consent_recorded = true;
                self.consent_error = None;
            }
            Err(e) => {
                self.session.consent_unrecorded();
                self.consent_error = Some(e.to_string());
            }
        }
    }

    /// A questionnaire page submitted: checked, stored, then the next screen.
    fn submit_questionnaire(&mut self, entries: &[Entry]) -> Result<(), Refusal> {
        if self.session.pause_requested() {
            return Err(Refusal::Paused);
        }
        let Some(questionnaire) = self.session.current_questionnaire().cloned() else {
            return Err(Refusal::NotNow);
        };
        let answers = match self.session.check_questionnaire(entries) {
            Ok(answers) => answers,
            Err(problems) => {
                self.questionnaire_problems = problems.clone();
                return Err(Refusal::Questionnaire(problems));
            }
        };
        self.questionnaire_problems.clear();
        let utc = self.clock.utc();
        match self.store.record_questionnaire(
            self.session.protocol(),
            &questionnaire,
            &answers,
            &utc,
        ) {
            Ok(()) => {
                self.questionnaire_error = None;
                self.session.questionnaire_stored();
            }
            Err(e) => self.questionnaire_error = Some(e.to_string()),
        }
        Ok(())
    }

    /// Ends the clips on screen: their summaries and frame logs, then their decoders.
    fn end_playback(&mut self) {
        self.first = None;
        for playback in std::mem::take(&mut self.playing) {
            playback.end(self.frame_log.as_deref(), &mut self.notes);
        }
        self.fresh_frames.clear();
    }

    /// Time to `now`: a closed response window ends its trial; on a trial, its clip streams
    /// from the first tick (the queue fills during the interval and fixation), its first frame
    /// is handed over before the onset, and the stimulus shows when due.
    fn advance(&mut self, now: f64) {
        let timed_out = self.session.tick(now) == Tick::TimedOut;
        if timed_out {
            // The row says `timed_out`, with what was answered; the session moves on.
            if let Ok(record) = self.session.finish_timed_out() {
                self.store_record(record);
            }
        }
        let on_trial = match self.session.screen() {
            Screen::Trial { index } => Some(*index),
            _ => None,
        };
        if self
            .playing
            .first()
            .is_some_and(|p| Some(p.trial) != on_trial)
        {
            self.end_playback();
        }
        self.area = StimulusArea::Empty;
        // After a timeout the next screen starts at the next tick.
        self.time_driven = timed_out;
        if timed_out || on_trial.is_none() || self.session.pause_requested() {
            self.media_error = None;
            return;
        }
        self.advance_trial(now);
    }

    fn advance_trial(&mut self, now: f64) {
        let Some(trial) = self.session.current_trial().cloned() else {
            return;
        };
        let index = match self.session.screen() {
            Screen::Trial { index } => *index,
            _ => return,
        };
        let timeline = &self.session.protocol().timeline;
        let (looping, images_timed, timeout) = (
            timeline.clip == ClipPlayback::Loop,
            timeline.stimulus_s.is_some(),
            timeline.timeout_s.is_some(),
        );
        self.time_driven = timeout;
        let files = trial.files();
        let ids = trial.stimulus_ids();
        // Every member's clip starts streaming on the same tick.
        if self.playing.first().is_none_or(|p| p.trial != index)
            && let Some(clips) = self.clips.get(index).cloned()
            && clips.iter().any(Option::is_some)
        {
            self.end_playback();
            for (member, clip) in clips.iter().enumerate() {
                let Some((path, info)) = clip else { continue };
                match crate::stream::start(path, info.clone(), looping) {
                    Ok(stream) => self
                        .playing
                        .push(Playback::new(index, stream, looping, now)),
                    Err(e) => {
                        self.playing.clear();
                        self.media_error =
                            Some(format!("{}: {e}", files.get(member).unwrap_or(&"")));
                        return;
                    }
                }
            }
            self.media_error = None;
        }
        match self.session.trial_phase(now) {
            TrialPhase::Interval => {
                self.time_driven = true;
                return;
            }
            TrialPhase::Fixation => {
                self.area = StimulusArea::Fixation;
                self.time_driven = true;
                return;
            }
            TrialPhase::Stimulus | TrialPhase::Blank => {}
        }
        // A sequential pair shows its first member, then the gap, before the onset: the
        // second member's.
        let sequential_gap = self
            .session
            .protocol()
            .stimulus_set(&trial.stimulus_set)
            .and_then(protocols::model::StimulusSet::sequential_gap_s);
        if let Some(gap_s) = sequential_gap
            && self.session.onset_s().is_none()
            && !self.first_member(now, index, &ids, gap_s)
        {
            return;
        }
        // The clips' first frames go to the front end before the onset, so they show on
        // time, together: the onset waits (normally not at all) for every decoder's first
        // frame, then a tick.
        if sequential_gap.is_none() && self.playing.iter().any(|p| !p.ready()) {
            for (member, playback) in self.playing.iter_mut().enumerate() {
                if playback.ready() {
                    continue;
                }
                match playback.first_frame(now) {
                    Ok(Some(frame)) => self.fresh_frames.push((member, frame)),
                    Ok(None) => {}
                    Err(e) => {
                        self.media_error =
                            Some(format!("{}: {e}", files.get(member).unwrap_or(&"")));
                        return;
                    }
                }
            }
            self.time_driven = true;
            return;
        }
        let _ = self.session.stimulus_onset(now, &self.clock.utc());
        let onset = self.session.onset_s().unwrap_or(now);
        // A sequential pair's second member shows alone.
        let shown_from = usize::from(sequential_gap.is_some());
        if !self.playing.is_empty() {
            let mut pictures = Vec::with_capacity(self.playing.len());
            for (member, playback) in self.playing.iter_mut().enumerate().skip(shown_from) {
                let (fresh, changing) = playback.advance(
                    ids.get(member).unwrap_or(&""),
                    onset,
                    now,
                    self.frame_log.as_deref(),
                    &mut self.notes,
                );
                if let Some(frame) = fresh {
                    self.fresh_frames.retain(|(m, _)| *m != member);
                    self.fresh_frames.push((member, frame));
                }
                pictures.push(Picture::ClipFrame {
                    trial: index,
                    member,
                    frame: playback.on_screen(),
                });
                self.time_driven |= changing;
            }
            self.area = StimulusArea::Stimuli(pictures);
            // The row counts the first clip's frames; a pair's second is in its onset
            // difference and the frame log.
            let (frames, presented) = (self.playing[0].frames(), self.playing[0].presented());
            self.session.frames_expected(frames);
            self.session.frames_presented(presented);
            if let [a, b] = self.playing.as_slice()
                && sequential_gap.is_none()
                && let (Some(a), Some(b)) = (a.first_presented_s(), b.first_presented_s())
            {
                self.session.pair_onset_difference(1000.0 * (b - a));
            }
        } else if self.session.trial_phase(now) == TrialPhase::Blank {
            self.area = StimulusArea::Empty;
        } else {
            self.area = StimulusArea::Stimuli(
                (shown_from..files.len())
                    .map(|member| Picture::Image {
                        trial: index,
                        member,
                    })
                    .collect(),
            );
            // To blank it on time.
            self.time_driven |= images_timed;
        }
    }
}

/// The lab's runner: a session started by [`crate::launch`], on the computer's clock.
pub fn lab_runner(launched: crate::launch::Launched, frame_log: Option<&Path>) -> Runner {
    Runner::new(launched.session, launched.store, SystemClock::new())
        .with_stimuli(launched.stimuli)
        .with_frame_log(frame_log.map(Path::to_path_buf))
}

#[cfg(test)]
mod tests;
