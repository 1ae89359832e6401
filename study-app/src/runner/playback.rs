//! A clip on screen, as the runner plays it: streamed from its file by a decoder worker
//! ([`crate::stream`]); its first frame handed to the front end before the onset, then each
//! frame as it falls due; every presented frame's time kept for the experimenter's summary and
//! the frame log (`run --frame-log`).

use std::collections::BTreeMap;
use std::path::Path;

use crate::frames::{ClipStream, Frame, frame_due};

/// The clip of trial `trial` while its trial lasts.
#[derive(Debug)]
pub(super) struct Playback {
    pub(super) trial: usize,
    stream: ClipStream,
    looping: bool,
    /// Whether frame 0 has been handed over (before the onset, so it shows on time).
    first_frame_out: bool,
    /// The index of the frame on screen.
    on_screen: u64,
    /// Frame index (first pass) → the clock (s) of the first tick that showed it.
    shown: BTreeMap<u64, f64>,
    /// The clock when the stream started (the trial's first tick) and when its first frame
    /// was handed over.
    started_s: f64,
    ready_s: f64,
    summary_done: bool,
    /// Decoding stopped with an error (reported once).
    failed: bool,
    /// The stimulus id and onset, for the summary when the trial ends before the clip.
    shown_as: Option<(String, f64)>,
}

impl Playback {
    pub(super) fn new(trial: usize, stream: ClipStream, looping: bool, now_s: f64) -> Self {
        Self {
            trial,
            stream,
            looping,
            first_frame_out: false,
            on_screen: 0,
            shown: BTreeMap::new(),
            started_s: now_s,
            ready_s: now_s,
            summary_done: false,
            failed: false,
            shown_as: None,
        }
    }

    /// Whether the first frame is out (the onset may come).
    pub(super) fn ready(&self) -> bool {
        self.first_frame_out
    }

    /// Frame 0, once decoded (`Ok(None)` until then), or why decoding failed.
    pub(super) fn first_frame(&mut self, now_s: f64) -> Result<Option<Frame>, String> {
        if let Some(frame) = self.stream.take_due(0) {
            self.on_screen = frame.index;
            self.first_frame_out = true;
            self.ready_s = now_s;
            return Ok(Some(frame));
        }
        match self.stream.queue().finished() {
            // Probed at the start; a failure now means the file changed under us.
            Some(Err(e)) => Err(e),
            _ => Ok(None),
        }
    }

    /// The frame index on screen.
    pub(super) fn on_screen(&self) -> u64 {
        self.on_screen
    }

    /// The clip's frame count.
    pub(super) fn frames(&self) -> u32 {
        self.stream.info.frames
    }

    /// The clip's length: its frames at its frame rate.
    pub(super) fn duration_s(&self) -> f64 {
        f64::from(self.stream.info.frames) / self.stream.info.fps
    }

    /// When the first frame was presented (monotonic seconds), once it was.
    pub(super) fn first_presented_s(&self) -> Option<f64> {
        self.shown.get(&0).copied()
    }

    /// Frames presented so far (first pass).
    pub(super) fn presented(&self) -> u32 {
        u32::try_from(self.shown.len()).unwrap_or(u32::MAX)
    }

    /// At `now_s`, after the onset: the newly due frame (to hand over), the presented frame
    /// recorded, and — once the last frame is up — the summary. Returns the new frame, if
    /// any, and whether the clip still changes (more frames to come, or looping).
    pub(super) fn advance(
        &mut self,
        stimulus_id: &str,
        onset_s: f64,
        now_s: f64,
        frame_log: Option<&Path>,
        notes: &mut Vec<String>,
    ) -> (Option<Frame>, bool) {
        if self.shown_as.is_none() {
            self.shown_as = Some((stimulus_id.to_owned(), onset_s));
        }
        let info = &self.stream.info;
        let frames = u64::from(info.frames);
        let due = frame_due(info.frames, info.fps, self.looping, onset_s, now_s);
        let fresh = self.stream.take_due(due);
        if let Some(frame) = &fresh {
            self.on_screen = frame.index;
        }
        // Presentation is logged for the first pass of a looping clip.
        if self.on_screen < frames {
            self.shown.entry(self.on_screen).or_insert(now_s);
        }
        // The clip has ended when its last frame is up — or, should the decoder give fewer
        // pictures than the container's samples, when nothing more will come.
        let finished = self.stream.queue().finished();
        if let Some(Err(e)) = &finished
            && !self.failed
        {
            // Probed at the start: the file changed or its later frames are damaged. The last
            // good frame stays up; the row's frames_presented says how far it got.
            self.failed = true;
            notes.push(format!("clip {stimulus_id}: decoding stopped: {e}"));
        }
        let decoded_all = finished.is_some() && self.stream.queue().is_empty();
        let ended = self.on_screen + 1 >= frames || decoded_all;
        if ended {
            self.summarize(stimulus_id, onset_s, frame_log, notes);
        }
        (fresh, !ended || self.looping)
    }

    /// The clip's end with its trial: its summary and frame log if the trial ended before the
    /// clip did. Dropping the playback then stops its decoder.
    pub(super) fn end(mut self, frame_log: Option<&Path>, notes: &mut Vec<String>) {
        if let Some((stimulus_id, onset)) = self.shown_as.clone() {
            self.summarize(&stimulus_id, onset, frame_log, notes);
        }
    }

    /// One note for the experimenter's terminal and the frame log's rows, once.
    fn summarize(
        &mut self,
        stimulus_id: &str,
        onset_s: f64,
        frame_log: Option<&Path>,
        notes: &mut Vec<String>,
    ) {
        if self.summary_done {
            return;
        }
        self.summary_done = true;
        notes.push(self.timing_summary(stimulus_id, onset_s));
        if let Some(log) = frame_log {
            let rows = self.frame_rows(stimulus_id, onset_s);
            if let Err(e) = append_frame_log(log, &rows) {
                notes.push(format!("frame log {}: {e}", log.display()));
            }
        }
    }

    /// Frames presented, and how late each presented frame came against its due time
    /// (onset + k / fps).
    fn timing_summary(&self, stimulus_id: &str, onset_s: f64) -> String {
        let fps = self.stream.info.fps;
        let lateness_ms: Vec<f64> = self
            .shown
            .iter()
            .map(|(&k, &at)| 1000.0 * (at - (onset_s + k as f64 / fps)))
            .collect();
        let mean = lateness_ms.iter().sum::<f64>() / lateness_ms.len().max(1) as f64;
        let max = lateness_ms.iter().copied().fold(0.0, f64::max);
        let queue = self.stream.queue();
        format!(
            "clip {stimulus_id}: {}/{} frames presented, in order; first frame ready {:.0} ms after the trial began, onset {:.1} ms later; frames late by {mean:.1} ms on average, {max:.1} ms at most; decoder ahead by at most {} of {} frames",
            self.shown.len(),
            self.stream.info.frames,
            1000.0 * (self.ready_s - self.started_s),
            1000.0 * (onset_s - self.ready_s),
            queue.high_water(),
            queue.capacity(),
        )
    }

    /// The frame log's rows for this clip: one per presented frame (first pass).
    fn frame_rows(&self, stimulus_id: &str, onset_s: f64) -> Vec<FrameLogRow> {
        let fps = self.stream.info.fps;
        self.shown
            .iter()
            .map(|(&frame, &at)| FrameLogRow {
                trial: self.trial + 1,
                stimulus_id: stimulus_id.to_owned(),
                frame,
                due_ms: 1000.0 * frame as f64 / fps,
                presented_ms: 1000.0 * (at - onset_s),
            })
            .collect()
    }
}

/// A row of `run --frame-log`: when a clip's frame was due and first shown, in milliseconds
/// from the stimulus onset.
#[derive(Debug, serde::Serialize)]
struct FrameLogRow {
    trial: usize,
    stimulus_id: String,
    frame: u64,
    due_ms: f64,
    presented_ms: f64,
}

/// Appends `rows` to the frame log (a CSV with a header when new). A timing diagnostic for the
/// lab, beside the session's own rows (which keep the counts).
fn append_frame_log(path: &Path, rows: &[FrameLogRow]) -> std::io::Result<()> {
    let new = !path.exists();
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)?;
    let mut writer = csv::WriterBuilder::new().has_headers(new).from_writer(file);
    for row in rows {
        writer.serialize(row).map_err(std::io::Error::other)?;
    }
    writer.flush()
}
