//! The egui shell over [`Session`] and [`storage`]: an experimenter screen, then the
//! participant's screens. All decisions live in the session; this file only draws it and
//! turns clicks and keys into its events.

use std::path::PathBuf;
use std::time::Instant;

use egui::{Align, Color32, Layout, RichText, TextureHandle, TextureOptions};
use protocols::Protocol;
use protocols::model::{Question, QuestionKind};
use protocols::record::ResponseValue;

use crate::clip::{ClipInfo, ClipStream, Frame};
use crate::launch::{LaunchRequest, Stimulus};
use protocols::texts::{ClipPlayback, Progress};

use crate::session::{KeyOutcome, Screen, Session, Tick, TrialPhase};
use crate::storage::{self, Store, valid_id};
use protocols::questionnaire::{Entry, Field, FieldKind};

/// What the experimenter fills in before the participant sits down.
#[derive(Debug, Clone)]
pub struct Setup {
    pub participant_id: String,
    pub session_id: String,
    /// 1-based participant number: the position in the balanced assignment sequence.
    pub participant_number: u32,
    /// `None` keeps the assigned condition.
    pub override_condition: Option<String>,
    pub override_reason: String,
    pub message: Option<String>,
    /// The experimenter confirmed taking over a lock left by a study-app that died.
    pub take_over_stale_lock: bool,
    /// (participant id, session id) → rows already recorded for that session, if it exists.
    existing: Option<((String, String), Option<usize>)>,
}

enum Stage {
    Setup(Setup),
    Running(Box<Running>),
    /// The experimenter ended the session early or it finished; data are on disk.
    Closed(String),
}

struct Running {
    session: Session,
    store: Store,
    /// Per trial: the image's texture (images are uploaded at the start).
    textures: Vec<Option<TextureHandle>>,
    /// Per trial: the clip file and what its probe found (hash-checked at the start).
    clips: Vec<Option<(PathBuf, ClipInfo)>>,
    /// The clip being shown: streaming from its trial's first paint.
    playing: Option<Playback>,
    /// Whether this run's consent is in the session file.
    consent_recorded: bool,
    /// Why recording the consent failed, shown on the consent screen.
    consent_error: Option<String>,
    /// The questionnaire page being filled in.
    form: Option<Form>,
    /// Where each clip's presented frames are logged (`run --frame-log`).
    frame_log: Option<PathBuf>,
    /// The last stimulus painted: its trial, its area and the picture's rectangle within it.
    stimulus_rects: Option<(usize, egui::Rect, egui::Rect)>,
}

/// A questionnaire page's entries as typed, and what was wrong with them at the last Continue.
struct Form {
    index: usize,
    entries: Vec<Entry>,
    problems: Vec<(usize, String)>,
    /// Why storing the answers failed (for the experimenter); the entries are kept.
    store_error: Option<String>,
}

/// Appends `record` and moves on, or keeps it in the session to be stored again.
fn store(running: &mut Running, record: protocols::TrialRecord) {
    match running.store.append(&record) {
        Ok(()) => running.session.stored(),
        Err(e) => running.session.store_failed(e.to_string(), record),
    }
}

/// A clip on screen: streamed from its file by a decoder thread, shown through one texture
/// that each frame replaces as it falls due.
struct Playback {
    trial: usize,
    stream: ClipStream,
    looping: bool,
    /// The frame on screen; uploaded (frame 0) before the stimulus onset.
    texture: Option<TextureHandle>,
    /// The index of the frame on screen.
    on_screen: u64,
    /// Frame index (first pass) → the app clock (s) of the first paint that drew it.
    shown: std::collections::BTreeMap<u64, f64>,
    /// The app clock when the stream started (the trial's first paint) and when its first
    /// frame was uploaded.
    started_s: f64,
    ready_s: f64,
    summary_printed: bool,
    /// Decoding stopped with an error (reported once).
    failed: bool,
    /// The stimulus id and onset, for the summary when the trial ends before the clip.
    shown_as: Option<(String, f64)>,
}

impl Playback {
    /// One line for the experimenter's terminal once the last frame is up: frames presented,
    /// and how late each presented frame came against its due time (onset + k / fps).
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

    /// Prints the summary and appends the frame log, once.
    fn log(&mut self, stimulus_id: &str, onset_s: f64, frame_log: Option<&std::path::Path>) {
        if self.summary_printed {
            return;
        }
        self.summary_printed = true;
        eprintln!("{}", self.timing_summary(stimulus_id, onset_s));
        if let Some(log) = frame_log {
            let rows = self.frame_rows(stimulus_id, onset_s);
            if let Err(e) = append_frame_log(log, &rows) {
                eprintln!("frame log {}: {e}", log.display());
            }
        }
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

/// Ends the clip on screen: its summary and frame log if the trial ended before the clip
/// did, then its decoder thread (dropping the stream closes its queue).
fn end_playback(running: &mut Running) {
    if let Some(mut playback) = running.playing.take()
        && let Some((stimulus_id, onset)) = playback.shown_as.clone()
    {
        playback.log(&stimulus_id, onset, running.frame_log.as_deref());
    }
}

/// A row of `run --frame-log`: when a clip's frame was due and first drawn, in milliseconds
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
fn append_frame_log(path: &std::path::Path, rows: &[FrameLogRow]) -> std::io::Result<()> {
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

/// The side of the stimulus area in points: the protocol's pixels, its degrees of visual angle
/// through the display profile (the screen's width in pixels is the monitor's, or the window's
/// when the monitor is unknown, as in a full-screen session), or 45 % of the screen height.
fn stimulus_side(
    ctx: &egui::Context,
    size: protocols::texts::StimulusSize,
    display: Option<&protocols::display::DisplayProfile>,
) -> f32 {
    use protocols::texts::StimulusSize;
    let per_point = ctx.pixels_per_point();
    let by_screen = (ctx.content_rect().height() * 0.45).clamp(240.0, 620.0);
    match (size, display) {
        (StimulusSize::Pixels(px), _) => px as f32 / per_point,
        (StimulusSize::Degrees(degrees), Some(profile)) => {
            let screen_points = ctx
                .input(|i| i.viewport().monitor_size)
                .map_or(ctx.content_rect().width(), |s| s.x);
            let pixels = profile.pixels(degrees, f64::from(screen_points * per_point));
            pixels as f32 / per_point
        }
        // A session in degrees starts only with a profile (`launch::display_for`).
        (StimulusSize::Degrees(_), None) | (StimulusSize::Screen, _) => by_screen,
    }
}

/// A stimulus in its box: the box is always `area` (so the questions below never move), the
/// picture scaled to fit it with its aspect ratio kept and centred — letterboxed or
/// pillarboxed, never stretched. Returns the area and the picture's rectangle.
fn letterboxed(
    ui: &mut egui::Ui,
    texture: &egui::TextureHandle,
    area: egui::Vec2,
) -> (egui::Rect, egui::Rect) {
    let (rect, _) = ui.allocate_exact_size(area, egui::Sense::hover());
    let size = texture.size_vec2();
    let scale = (area.x / size.x.max(1.0)).min(area.y / size.y.max(1.0));
    let fitted = egui::Rect::from_center_size(rect.center(), size * scale);
    egui::Image::new(texture).paint_at(ui, fitted);
    (rect, fitted)
}

/// A decoded frame as egui's image, without copying: video is opaque, so its RGBA bytes are
/// already premultiplied `Color32`s (a 1280 × 720 frame is 3.7 MB, 30 times a second).
fn color_image(frame: Frame) -> egui::ColorImage {
    let size = [frame.width as usize, frame.height as usize];
    match bytemuck::try_cast_vec::<u8, Color32>(frame.rgba) {
        Ok(pixels) => egui::ColorImage::new(size, pixels),
        Err((_, rgba)) => egui::ColorImage::from_rgba_premultiplied(size, &rgba),
    }
}

/// The whole app state; [`StudyApp::show`] draws it into any `Ui` (a window or a test).
pub struct StudyApp {
    protocol: Protocol,
    seed: u64,
    results: PathBuf,
    stimuli: PathBuf,
    clock: Instant,
    stage: Stage,
    /// Pilot mode: participant id `pilot`, sessions numbered on, data marked as pilot.
    pilot: bool,
    /// Whether the protocol's fonts are installed in the egui context.
    fonts_installed: bool,
    /// `run --frame-log`: a CSV of every clip frame's due and presentation time.
    frame_log: Option<PathBuf>,
    /// `<results>/display.toml`, as read when the app opened (or why it cannot be read).
    display: Result<Option<protocols::display::DisplayProfile>, String>,
    /// The setup screen's paint times (s), for the refresh rate the profile expects.
    paints: Vec<f64>,
    /// When the stimulus folder was last looked at, what the setup screen says of it, and
    /// whether it has a manifest.
    stimuli_line: Option<(f64, String, bool)>,
}

/// The setup screen's line about the stimulus folder: its manifest's size and maker (naming the
/// first start's reduced set as such), or what to do without one.
fn stimuli_line(stimuli: &std::path::Path) -> (String, bool) {
    match crate::stimuli::read_manifest(stimuli) {
        Ok(manifest) => {
            let made = manifest.generator.as_ref().map_or_else(String::new, |g| {
                let reduced = if g.size == crate::first_start::REDUCED_SIZE {
                    " — the first start's reduced set; `stimuli-gen render` makes the full one"
                } else {
                    ""
                };
                format!(
                    ", rendered by {} {} at {} px{reduced}",
                    g.name, g.version, g.size
                )
            });
            let line = format!(
                "Stimuli: {} files in {}{made}",
                manifest.stimuli.len(),
                stimuli.display()
            );
            (line, true)
        }
        Err(_) => (
            format!(
                "No stimuli manifest in {}: render the stimuli, or write the manifest of a folder made elsewhere with `study-app stimuli`.",
                stimuli.display()
            ),
            false,
        ),
    }
}

/// Paints timed on the setup screen before the refresh rate is reported.
const REFRESH_SAMPLES: usize = 61;

/// The refresh rate from paint times of a continuously repainted (vsynced) window: the median
/// interval's inverse, robust to the odd late frame.
pub fn refresh_rate(paint_times_s: &[f64]) -> Option<f64> {
    let mut intervals: Vec<f64> = paint_times_s
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0)
        .collect();
    if intervals.is_empty() {
        return None;
    }
    intervals.sort_by(f64::total_cmp);
    Some(1.0 / intervals[intervals.len() / 2])
}

impl std::fmt::Debug for StudyApp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StudyApp")
            .field("study", &self.protocol.study.id)
            .finish_non_exhaustive()
    }
}

impl StudyApp {
    pub fn new(protocol: Protocol, seed: u64, results: PathBuf, stimuli: PathBuf) -> Self {
        let next = next_participant_number(&results.join(&protocol.study.id));
        let setup = Setup {
            participant_id: String::new(),
            session_id: "1".into(),
            participant_number: next,
            override_condition: None,
            override_reason: String::new(),
            message: None,
            take_over_stale_lock: false,
            existing: None,
        };
        Self {
            protocol,
            seed,
            stimuli,
            clock: Instant::now(),
            stage: Stage::Setup(setup),
            pilot: false,
            fonts_installed: false,
            frame_log: None,
            display: protocols::display::read(&results),
            paints: Vec::new(),
            stimuli_line: None,
            results,
        }
    }

    /// Logs each clip's presented frames (trial, frame, due and presented milliseconds from
    /// the onset) to a CSV at `path`, appending.
    pub fn with_frame_log(mut self, path: PathBuf) -> Self {
        self.frame_log = Some(path);
        self
    }

    /// Pilot mode: the participant id is `pilot` (reserved for it), each run takes the next
    /// free session number, the session file says `"pilot": true`, and `analysis report`
    /// leaves the rows out. For trying a protocol on a colleague or oneself.
    pub fn pilot(mut self) -> Self {
        self.pilot = true;
        let free = (1..)
            .map(|n: u32| n.to_string())
            .find(|session| {
                storage::recorded_rows(
                    &self.results,
                    &self.protocol.study.id,
                    storage::PILOT_ID,
                    session,
                )
                .is_none()
            })
            .unwrap_or_else(|| "1".into());
        if let Stage::Setup(setup) = &mut self.stage {
            setup.participant_id = storage::PILOT_ID.into();
            setup.session_id = free;
        }
        self
    }

    /// The current trial's stimulus area and the picture's rectangle in it, as last painted
    /// (points), for checking sizes and letterboxing; `None` before its stimulus shows.
    pub fn stimulus_rects(&self) -> Option<(egui::Rect, egui::Rect)> {
        let Stage::Running(r) = &self.stage else {
            return None;
        };
        let Screen::Trial { index } = r.session.screen() else {
            return None;
        };
        r.stimulus_rects
            .filter(|(trial, _, _)| trial == index)
            .map(|(_, area, picture)| (area, picture))
    }

    /// The protocol this app runs.
    pub fn protocol(&self) -> &Protocol {
        &self.protocol
    }

    fn now(&self) -> f64 {
        self.clock.elapsed().as_secs_f64()
    }

    /// The current screen, for tests and the window title.
    pub fn screen(&self) -> Option<&Screen> {
        match &self.stage {
            Stage::Running(r) => Some(r.session.screen()),
            _ => None,
        }
    }

    pub fn show(&mut self, ui: &mut egui::Ui) {
        if !self.fonts_installed {
            install_fonts(ui.ctx(), &self.protocol.texts.fonts);
            self.fonts_installed = true;
        }
        if matches!(self.stage, Stage::Running(_)) {
            // Participant screens: larger, calmer type than the experimenter's form, scaled
            // with the screen (24 px body text at 1080 lines, never under 18).
            let body = (ui.available_height() / 45.0).clamp(18.0, 30.0);
            let style = ui.style_mut();
            for (text_style, size) in [
                (egui::TextStyle::Body, body),
                (egui::TextStyle::Button, body),
                (egui::TextStyle::Heading, body * 1.5),
            ] {
                if let Some(font) = style.text_styles.get_mut(&text_style) {
                    font.size = size;
                }
            }
            style.spacing.item_spacing = egui::vec2(10.0, 10.0);
            style.spacing.button_padding = egui::vec2(10.0, 6.0);
        }
        egui::CentralPanel::default().show(ui, |ui| match &mut self.stage {
            Stage::Setup(_) => self.setup_view(ui),
            Stage::Running(_) => {
                // One centred column, so the eye does not travel across a wide screen.
                let width = ui.available_width();
                let column = width.min(1000.0);
                ui.horizontal_top(|ui| {
                    ui.add_space(((width - column) / 2.0).max(0.0));
                    ui.vertical(|ui| {
                        ui.set_width(column);
                        self.running_view(ui);
                    });
                });
            }
            Stage::Closed(message) => {
                ui.vertical_centered(|ui| {
                    ui.add_space(80.0);
                    ui.heading(message.as_str());
                });
            }
        });
    }

    fn setup_view(&mut self, ui: &mut egui::Ui) {
        let Stage::Setup(setup) = &mut self.stage else {
            return;
        };
        ui.heading(format!(
            "{} v{} — experimenter",
            self.protocol.study.title, self.protocol.study.version
        ));
        if self.pilot {
            ui.colored_label(
                Color32::YELLOW,
                "PILOT — these data are marked as pilot and left out of the report.",
            );
        }
        ui.add_space(8.0);
        egui::Grid::new("setup")
            .num_columns(2)
            .spacing([12.0, 8.0])
            .show(ui, |ui| {
                let label = ui.label("Participant id");
                ui.add_enabled(
                    !self.pilot,
                    egui::TextEdit::singleline(&mut setup.participant_id).hint_text("e.g. P07"),
                )
                .labelled_by(label.id);
                ui.end_row();
                let label = ui.label("Session");
                ui.text_edit_singleline(&mut setup.session_id)
                    .labelled_by(label.id);
                ui.end_row();
                let label = ui.label("Participant number");
                ui.add(egui::DragValue::new(&mut setup.participant_number).range(1..=100_000))
                    .labelled_by(label.id);
                ui.end_row();
            });
        let (assigned, _) = protocols::assign_condition(
            &self.protocol,
            self.seed,
            setup.participant_number.saturating_sub(1),
        );
        ui.label(format!(
            "Condition assigned by the protocol's balanced scheme: {assigned}"
        ));
        // What the stimulus folder holds, read again at most once a second.
        let now = self.clock.elapsed().as_secs_f64();
        if self
            .stimuli_line
            .as_ref()
            .is_none_or(|(at, _, _)| now - at > 1.0)
        {
            let (line, found) = stimuli_line(&self.stimuli);
            self.stimuli_line = Some((now, line, found));
        }
        if let Some((_, line, found)) = &self.stimuli_line {
            if *found {
                ui.label(line.as_str());
            } else {
                ui.colored_label(Color32::YELLOW, line.as_str());
            }
        }
        let side = stimulus_side(
            ui.ctx(),
            self.protocol.timeline.stimulus_size,
            self.display.as_ref().ok().and_then(Option::as_ref),
        );
        let height = ui.ctx().content_rect().height();
        if side > 0.8 * height {
            ui.colored_label(
                Color32::YELLOW,
                format!(
                    "The stimulus area is {side:.0} points on a screen {height:.0} points tall: the questions will not fit below it. Check the protocol's stimulus size and the display profile."
                ),
            );
        }
        match &self.display {
            Err(message) => {
                ui.colored_label(Color32::RED, message.as_str());
            }
            Ok(None) => {}
            Ok(Some(profile)) => {
                let size = match self.protocol.timeline.stimulus_size {
                    protocols::texts::StimulusSize::Degrees(d) => {
                        format!("; stimuli {d}° = {:.1} cm", profile.centimetres(d))
                    }
                    _ => String::new(),
                };
                ui.label(format!(
                    "Display profile: {} × {} cm at {} cm{size}",
                    profile.width_cm, profile.height_cm, profile.distance_cm
                ));
                if let Some(expected) = profile.refresh_hz {
                    if self.paints.len() < REFRESH_SAMPLES {
                        self.paints.push(ui.input(|i| i.time));
                        ui.ctx().request_repaint();
                    } else if let Some(measured) = refresh_rate(&self.paints) {
                        if (measured - expected).abs() <= 0.05 * expected {
                            ui.label(format!(
                                "Refresh rate {measured:.1} Hz, as the profile expects."
                            ));
                        } else {
                            ui.colored_label(
                            Color32::YELLOW,
                            format!(
                                "The display profile expects {expected} Hz, but this screen refreshes at {measured:.1} Hz: set the display's mode (or correct refresh_hz in {}) before a session.",
                                self.results.join(protocols::display::DISPLAY_PROFILE).display()
                            ),
                        );
                        }
                    }
                }
            }
        }
        if let Some(between) = &self.protocol.between {
            ui.horizontal(|ui| {
                ui.label("Override:");
                ui.radio_value(&mut setup.override_condition, None, "keep assigned");
                for level in &between.levels {
                    ui.radio_value(
                        &mut setup.override_condition,
                        Some(level.name.clone()),
                        level.label.as_str(),
                    );
                }
            });
            if setup.override_condition.is_some() {
                ui.horizontal(|ui| {
                    let label = ui.label("Reason (logged)");
                    ui.text_edit_singleline(&mut setup.override_reason)
                        .labelled_by(label.id);
                });
            }
        }
        let reserved = !self.pilot && setup.participant_id.eq_ignore_ascii_case(storage::PILOT_ID);
        let id_ok = valid_id(&setup.participant_id) && valid_id(&setup.session_id) && !reserved;
        if !setup.participant_id.is_empty() && !valid_id(&setup.participant_id) {
            ui.colored_label(
                Color32::RED,
                "Participant ids use letters, digits, - and _ only.",
            );
        }
        if reserved {
            ui.colored_label(
                Color32::RED,
                "The id `pilot` is reserved for pilot runs (study-app run --pilot).",
            );
        }
        let reason_ok =
            setup.override_condition.is_none() || !setup.override_reason.trim().is_empty();
        // Looked up when the ids change, not on every frame.
        let key = (setup.participant_id.clone(), setup.session_id.clone());
        if setup.existing.as_ref().map(|e| &e.0) != Some(&key) {
            let rows = if id_ok {
                storage::recorded_rows(&self.results, &self.protocol.study.id, &key.0, &key.1)
            } else {
                None
            };
            setup.existing = Some((key, rows));
        }
        if let Some((_, Some(rows))) = setup.existing.clone() {
            let total = protocols::design::phase_trials(&self.protocol, &self.protocol.practice)
                .len()
                + protocols::design::phase_trials(&self.protocol, &self.protocol.main).len();
            let text = if rows >= total {
                format!(
                    "This session is complete ({rows} trials recorded); it will not be overwritten. Use another session id."
                )
            } else {
                format!(
                    "An incomplete session exists ({rows} trials recorded). Start will resume it at trial {}, in the same order.",
                    rows + 1
                )
            };
            ui.colored_label(Color32::from_rgb(230, 160, 40), text);
        }
        if let Some(message) = &setup.message {
            ui.colored_label(Color32::RED, message.as_str());
            // A lock left by a study-app that crashed or was killed on this computer: offered
            // for takeover, never taken silently.
            if let Ok(paths) = storage::SessionPaths::new(
                &self.results,
                &self.protocol.study.id,
                &setup.participant_id,
                &setup.session_id,
            ) && let Ok(storage::LockState::Stale(holder)) = storage::lock_state(&paths.lock)
            {
                ui.checkbox(
                    &mut setup.take_over_stale_lock,
                    format!(
                        "Take the session over from study-app pid {} (since {}), which is no longer running",
                        holder.pid, holder.started_utc
                    ),
                );
            }
        }
        if ui
            .add_enabled(id_ok && reason_ok, egui::Button::new("Start session"))
            .clicked()
        {
            let setup = setup.clone();
            let started = std::time::Instant::now();
            match self.start(&setup, ui.ctx()) {
                Ok(running) => {
                    // For the experimenter's terminal (and BENCHMARKS.md): what the start cost.
                    eprintln!(
                        "session {} of {}: {} stimuli verified (SHA-256) and preloaded in {:.2} s",
                        setup.session_id,
                        setup.participant_id,
                        running.store.session.schedule.trials.len(),
                        started.elapsed().as_secs_f64()
                    );
                    self.stage = Stage::Running(Box::new(running));
                }
                Err(message) => {
                    if let Stage::Setup(s) = &mut self.stage {
                        s.message = Some(message);
                    }
                }
            }
        }
    }

    /// Opens (or resumes) the session ([`crate::launch`]) and uploads its images.
    fn start(&self, setup: &Setup, ctx: &egui::Context) -> Result<Running, String> {
        let request = LaunchRequest {
            participant_id: setup.participant_id.clone(),
            session_id: setup.session_id.clone(),
            participant_number: setup.participant_number,
            condition_override: setup
                .override_condition
                .clone()
                .map(|level| (level, setup.override_reason.clone())),
            pilot: self.pilot,
            now_utc: storage::utc_now(),
            take_over_stale_lock: setup.take_over_stale_lock,
        };
        let launched = crate::launch::launch(
            &self.protocol,
            self.seed,
            &self.results,
            &self.stimuli,
            &request,
        )?;
        let mut textures = Vec::new();
        let mut clips = Vec::new();
        for (trial, stimulus) in launched
            .store
            .session
            .schedule
            .trials
            .iter()
            .zip(launched.stimuli)
        {
            match stimulus {
                Stimulus::Clip { path, info } => {
                    clips.push(Some((path, info)));
                    textures.push(None);
                }
                Stimulus::Image(image) => {
                    let size = [image.width() as usize, image.height() as usize];
                    textures.push(Some(ctx.load_texture(
                        trial.stimulus_id.clone(),
                        egui::ColorImage::from_rgba_unmultiplied(size, image.as_raw()),
                        TextureOptions::LINEAR,
                    )));
                    clips.push(None);
                }
            }
        }
        Ok(Running {
            session: launched.session,
            store: launched.store,
            textures,
            clips,
            playing: None,
            consent_recorded: false,
            consent_error: None,
            form: None,
            frame_log: self.frame_log.clone(),
            stimulus_rects: None,
        })
    }

    fn running_view(&mut self, ui: &mut egui::Ui) {
        let now = self.now();
        let protocol = self.protocol.clone();
        let Stage::Running(running) = &mut self.stage else {
            return;
        };
        let running = running.as_mut();
        // Time first, so a key in the frame the response window closes cannot answer late.
        if running.session.tick(now) == Tick::TimedOut {
            // The row says `timed_out`, with what was answered; the session moves on.
            if let Ok(record) = running.session.finish_timed_out() {
                store(running, record);
            }
            ui.ctx().request_repaint();
            return;
        }
        // Keys are session events; the session decides what each one does on this screen.
        let keys: Vec<String> = ui.input(|i| {
            i.events
                .iter()
                .filter_map(|e| match e {
                    egui::Event::Key {
                        key,
                        pressed: true,
                        repeat: false,
                        ..
                    } => Some(key.name().to_owned()),
                    _ => None,
                })
                .collect()
        });
        let mut continue_requested = false;
        for key in &keys {
            if running.session.key(key, now) == KeyOutcome::Continue {
                continue_requested = true;
            }
        }
        if running.session.consent_given() && !running.consent_recorded {
            let texts = &protocol.texts;
            let agreed = format!("{}\n{}", texts.consent, texts.agree);
            match running.store.record_consent(
                &storage::utc_now(),
                &protocols::hex_sha256(agreed.as_bytes()),
            ) {
                Ok(()) => {
                    running.consent_recorded = true;
                    running.consent_error = None;
                }
                // No trial without a recorded agreement: back to the consent screen.
                Err(e) => {
                    running.session.consent_unrecorded();
                    running.consent_error = Some(e.to_string());
                }
            }
        }
        let texts = &protocol.texts;
        if running.session.pause_requested() {
            let mut end = false;
            ui.vertical_centered(|ui| {
                ui.add_space(60.0);
                ui.heading(texts.pause_title.as_str());
                ui.label(texts.pause.as_str());
                if ui.button(texts.resume.as_str()).clicked() {
                    running.session.resume();
                }
                end = ui.button("End session (experimenter)").clicked();
            });
            if end {
                let done = running.store.next_trial();
                self.stage = Stage::Closed(format!(
                    "Session ended by the experimenter after {done} trials; it can be resumed later."
                ));
            }
            return;
        }
        // A clip's playback ends with its trial (answered before the clip ended, or any other
        // screen now): its summary and frame log are written and its decoder stops.
        let on_trial = match running.session.screen() {
            Screen::Trial { index } => Some(*index),
            _ => None,
        };
        if running
            .playing
            .as_ref()
            .is_some_and(|p| Some(p.trial) != on_trial)
        {
            end_playback(running);
        }
        match running.session.screen().clone() {
            Screen::Consent => {
                ui.heading(texts.consent_title.as_str());
                paragraphs(ui, &texts.consent);
                if let Some(error) = &running.consent_error {
                    // For the experimenter: the agreement could not be saved.
                    ui.colored_label(
                        Color32::RED,
                        format!("Could not record the consent: {error}"),
                    );
                }
                if enter_button(ui, &texts.agree, &texts.enter_hint) {
                    running.session.accept_consent();
                }
            }
            Screen::Instructions => {
                ui.heading(texts.instructions_title.as_str());
                let page = running.session.instruction_page();
                paragraphs(ui, texts.instructions.get(page).map_or("", String::as_str));
                let last = page + 1 >= texts.instructions.len();
                let label = if last { &texts.begin } else { &texts.next };
                if enter_button(ui, label, &texts.enter_hint) {
                    running.session.next_page();
                }
            }
            Screen::Questionnaire { index } => questionnaire_view(ui, running, &protocol, index),
            Screen::AfterPractice { .. } => {
                paragraphs(ui, texts.after_practice.as_deref().unwrap_or_default());
                if enter_button(ui, &texts.continue_label, &texts.enter_hint) {
                    running.session.end_break();
                }
            }
            Screen::Break { after_main, .. } => {
                let total = running
                    .session
                    .schedule()
                    .trials
                    .iter()
                    .filter(|t| !t.is_practice)
                    .count();
                ui.heading(
                    texts
                        .break_title
                        .replace("{done}", &after_main.to_string())
                        .replace("{total}", &total.to_string()),
                );
                paragraphs(
                    ui,
                    protocol.breaks.as_ref().map_or("", |b| b.message.as_str()),
                );
                if enter_button(ui, &texts.continue_label, &texts.enter_hint) {
                    running.session.end_break();
                }
            }
            Screen::End => {
                ui.vertical_centered(|ui| {
                    ui.add_space(80.0);
                    for paragraph in reflow(&texts.end) {
                        ui.heading(paragraph);
                    }
                });
            }
            Screen::Trial { index } => {
                trial_view(ui, &protocol, running, index, now, continue_requested)
            }
        }
    }
}

/// The protocol's font files after egui's own (which draw Latin, Greek and Cyrillic), so
/// any script its texts use has glyphs on every participant screen.
fn install_fonts(ctx: &egui::Context, fonts: &[protocols::texts::FontFile]) {
    if fonts.is_empty() {
        return;
    }
    let mut definitions = egui::FontDefinitions::default();
    for font in fonts {
        definitions.font_data.insert(
            font.name.clone(),
            std::sync::Arc::new(egui::FontData::from_owned(font.bytes.clone())),
        );
        for family in [egui::FontFamily::Proportional, egui::FontFamily::Monospace] {
            definitions
                .families
                .entry(family)
                .or_default()
                .push(font.name.clone());
        }
    }
    ctx.set_fonts(definitions);
}

/// Trial k of n in the phase, as the protocol asks (text or a thin bar).
fn progress(
    ui: &mut egui::Ui,
    protocol: &Protocol,
    schedule: &protocols::Schedule,
    trial: &protocols::ScheduledTrial,
) {
    let n = schedule
        .trials
        .iter()
        .filter(|t| t.is_practice == trial.is_practice)
        .count();
    let k = trial.trial_number;
    match protocol.timeline.progress {
        Progress::None => {}
        Progress::Text => {
            let text = protocol
                .texts
                .progress
                .replace("{k}", &k.to_string())
                .replace("{n}", &n.to_string());
            ui.weak(text);
        }
        Progress::Bar => {
            let fraction = k.saturating_sub(1) as f32 / n.max(1) as f32;
            ui.add(egui::ProgressBar::new(fraction).desired_height(6.0));
        }
    }
}

/// A fixation cross in the middle of the stimulus area.
fn fixation_cross(ui: &egui::Ui, rect: egui::Rect) {
    let arm = rect.width().min(rect.height()) * 0.06;
    let stroke = egui::Stroke::new(arm * 0.25, ui.visuals().strong_text_color());
    let c = rect.center();
    let painter = ui.painter();
    painter.line_segment([c - egui::vec2(arm, 0.0), c + egui::vec2(arm, 0.0)], stroke);
    painter.line_segment([c - egui::vec2(0.0, arm), c + egui::vec2(0.0, arm)], stroke);
}

/// A protocol text as the window should wrap it: paragraphs split at blank lines, the line
/// breaks inside a paragraph (from the file's layout) joined.
fn reflow(text: &str) -> Vec<String> {
    text.split("\n\n")
        .map(|p| p.split_whitespace().collect::<Vec<_>>().join(" "))
        .filter(|p| !p.is_empty())
        .collect()
}

fn paragraphs(ui: &mut egui::Ui, text: &str) {
    for paragraph in reflow(text) {
        ui.label(paragraph);
    }
}

/// A button that Enter also presses (the session handles the key), with the protocol's hint.
fn enter_button(ui: &mut egui::Ui, label: &str, hint: &str) -> bool {
    ui.horizontal(|ui| {
        let clicked = ui.button(label).clicked();
        if !hint.is_empty() {
            ui.weak(hint);
        }
        clicked
    })
    .inner
}

fn trial_view(
    ui: &mut egui::Ui,
    protocol: &Protocol,
    running: &mut Running,
    index: usize,
    now: f64,
    continue_requested: bool,
) {
    let Some(trial) = running.session.current_trial().cloned() else {
        return;
    };
    let texts = &protocol.texts;
    let timeline = &protocol.timeline;
    progress(ui, protocol, running.session.schedule(), &trial);
    if trial.is_practice {
        ui.label(RichText::new(texts.practice_label.as_str()).italics());
    }
    // A clip streams from the trial's first paint, so the decoder fills its queue during the
    // interval and the fixation.
    let looping = timeline.clip == ClipPlayback::Loop;
    if running.playing.as_ref().is_none_or(|p| p.trial != index)
        && let Some((path, info)) = running.clips.get(index).and_then(Option::as_ref)
    {
        match ClipStream::start(path, info.clone(), looping) {
            Ok(stream) => {
                running.playing = Some(Playback {
                    trial: index,
                    stream,
                    looping,
                    texture: None,
                    on_screen: 0,
                    shown: Default::default(),
                    started_s: now,
                    ready_s: now,
                    summary_printed: false,
                    failed: false,
                    shown_as: None,
                });
            }
            Err(e) => {
                ui.colored_label(Color32::RED, format!("{}: {e}", trial.stim_file));
                return;
            }
        }
    }
    // The stimulus area keeps its place through the interval, the fixation and the blank.
    let side = stimulus_side(
        ui.ctx(),
        timeline.stimulus_size,
        running.store.session.display.as_ref(),
    );
    let stimulus_size = egui::vec2(side, side);
    match running.session.trial_phase(now) {
        TrialPhase::Interval | TrialPhase::Fixation => {
            let fixation = running.session.trial_phase(now) == TrialPhase::Fixation;
            ui.with_layout(Layout::top_down(Align::Center), |ui| {
                let (rect, _) = ui.allocate_exact_size(stimulus_size, egui::Sense::hover());
                if fixation {
                    fixation_cross(ui, rect);
                }
            });
            ui.ctx().request_repaint();
            return;
        }
        TrialPhase::Stimulus | TrialPhase::Blank => {}
    }
    // The clip's first frame is uploaded before the onset, so it shows on time: the onset
    // waits (normally not at all) for the decoder's first frame, then for the paint after the
    // upload.
    if let Some(playback) = running.playing.as_mut().filter(|p| p.trial == index)
        && playback.texture.is_none()
    {
        if let Some(frame) = playback.stream.take_due(0) {
            playback.on_screen = frame.index;
            playback.texture = Some(ui.ctx().load_texture(
                format!("{}#clip", trial.stimulus_id),
                color_image(frame),
                TextureOptions::LINEAR,
            ));
            playback.ready_s = now;
        } else if let Some(Err(e)) = playback.stream.queue().finished() {
            // Probed at the start; a failure now means the file changed under us.
            ui.colored_label(Color32::RED, format!("{}: {e}", trial.stim_file));
            return;
        }
        ui.with_layout(Layout::top_down(Align::Center), |ui| {
            ui.allocate_exact_size(stimulus_size, egui::Sense::hover());
        });
        ui.ctx().request_repaint();
        return;
    }
    let _ = running.session.stimulus_onset(now, &storage::utc_now());
    let blank = running.session.trial_phase(now) == TrialPhase::Blank;
    ui.with_layout(Layout::top_down(Align::Center), |ui| {
        // The stimulus takes about 45 % of the screen height, leaving room for the questions.
        if let Some(playback) = running.playing.as_mut().filter(|p| p.trial == index)
            && let Some(texture) = playback.texture.as_mut()
        {
            let onset = running.session.onset_s().unwrap_or(now);
            if playback.shown_as.is_none() {
                playback.shown_as = Some((trial.stimulus_id.clone(), onset));
            }
            let info = &playback.stream.info;
            let frames = u64::from(info.frames);
            let due = crate::clip::frame_due(info.frames, info.fps, playback.looping, onset, now);
            if let Some(frame) = playback.stream.take_due(due) {
                playback.on_screen = frame.index;
                let image = color_image(frame);
                // Same size: written into the existing texture (no new GPU allocation).
                if image.size == texture.size() {
                    texture.set_partial([0, 0], image, TextureOptions::LINEAR);
                } else {
                    texture.set(image, TextureOptions::LINEAR);
                }
            }
            let (area, picture) = letterboxed(ui, &*texture, stimulus_size);
            running.stimulus_rects = Some((index, area, picture));
            // Presentation is logged for the first pass of a looping clip.
            if playback.on_screen < frames {
                playback.shown.entry(playback.on_screen).or_insert(now);
            }
            // The clip has ended when its last frame is up — or, should the decoder give
            // fewer pictures than the container's samples, when nothing more will come.
            let finished = playback.stream.queue().finished();
            if let Some(Err(e)) = &finished
                && !playback.failed
            {
                // Probed at the start: the file changed or its later frames are damaged. The
                // last good frame stays up; the row's frames_presented says how far it got.
                playback.failed = true;
                eprintln!("clip {}: decoding stopped: {e}", trial.stimulus_id);
            }
            let decoded_all = finished.is_some() && playback.stream.queue().is_empty();
            let ended = playback.on_screen + 1 >= frames || decoded_all;
            if !ended || playback.looping {
                ui.ctx().request_repaint();
            }
            if ended {
                playback.log(&trial.stimulus_id, onset, running.frame_log.as_deref());
            }
        } else if blank {
            ui.allocate_exact_size(stimulus_size, egui::Sense::hover());
        } else if let Some(texture) = running.textures.get(index).and_then(Option::as_ref) {
            let (area, picture) = letterboxed(ui, texture, stimulus_size);
            running.stimulus_rects = Some((index, area, picture));
            if timeline.stimulus_s.is_some() {
                ui.ctx().request_repaint(); // to blank it on time
            }
        }
    });
    if timeline.timeout_s.is_some() {
        ui.ctx().request_repaint(); // to end the trial on time
    }
    if let Some(playback) = running.playing.as_ref().filter(|p| p.trial == index) {
        running.session.frames_expected(playback.stream.info.frames);
        running
            .session
            .frames_presented(playback.shown.len() as u32);
    }
    // Each choice's options in this participant's order (borrowed from the protocol, so the
    // schedule is not copied every frame).
    let shown: Vec<Vec<&protocols::model::Level>> = protocol
        .questions
        .iter()
        .map(|q| running.session.schedule().options_shown(q))
        .collect();
    for (q, question) in protocol.questions.iter().enumerate() {
        ui.add_space(6.0);
        let prompt = if question.required {
            question.prompt.clone()
        } else {
            format!("{} {}", question.prompt, texts.optional_label)
        };
        ui.label(RichText::new(prompt).strong());
        let current = running.session.answers()[q]
            .as_ref()
            .map(|a| a.value.clone());
        let mut chosen: Option<ResponseValue> = None;
        match &question.kind {
            QuestionKind::Choice { keys, .. } => {
                ui.horizontal_wrapped(|ui| {
                    for (i, option) in shown[q].iter().enumerate() {
                        let key = keys
                            .get(&option.name)
                            .map(|k| k.to_uppercase())
                            .or_else(|| {
                                (question.takes_default_digits() && i < 9)
                                    .then(|| (i + 1).to_string())
                            });
                        let text = match key {
                            Some(key) => format!("{key} {}", option.label),
                            None => option.label.clone(),
                        };
                        let selected = current == Some(ResponseValue::Option(option.name.clone()));
                        if ui.selectable_label(selected, text).clicked() {
                            chosen = Some(ResponseValue::Option(option.name.clone()));
                        }
                    }
                });
            }
            QuestionKind::Scale {
                min,
                max,
                min_label,
                max_label,
                keys,
            } => {
                // Anchors centred on the buttons' row, not on its top edge.
                let row = Layout::left_to_right(Align::Center).with_main_wrap(true);
                ui.allocate_ui_with_layout(answer_row(ui), row, |ui| {
                    ui.label(min_label.as_str());
                    for v in *min..=*max {
                        let text = match keys.get(&v) {
                            Some(key) => format!("{v} ({})", key.to_uppercase()),
                            None => v.to_string(),
                        };
                        let selected = current == Some(ResponseValue::Point(v));
                        if ui.selectable_label(selected, text).clicked() {
                            chosen = Some(ResponseValue::Point(v));
                        }
                    }
                    ui.label(max_label.as_str());
                });
            }
            QuestionKind::Slider {
                min,
                max,
                min_label,
                max_label,
            } => {
                let position = match current {
                    Some(ResponseValue::Position(p)) => Some(p),
                    _ => None,
                };
                if let Some(p) = slider(ui, question, *min, *max, min_label, max_label, position) {
                    chosen = Some(ResponseValue::Position(p));
                }
            }
        }
        if let Some(value) = chosen {
            let _ = running.session.answer(q, value, now);
        }
    }
    ui.add_space(10.0);
    if let Some(error) = running.session.write_error() {
        write_error_label(ui, texts, error);
    }
    // After a failed write, Continue stores the kept record again (a timed-out one too).
    let retry = running.session.failed_record().cloned();
    let clicked = ui
        .add_enabled(
            retry.is_some() || running.session.can_continue(),
            egui::Button::new(texts.continue_label.as_str()),
        )
        .clicked();
    if clicked || continue_requested {
        let record = match retry {
            Some(record) => Some(record),
            None if running.session.can_continue() => running.session.finish_trial().ok(),
            None => None,
        };
        if let Some(record) = record {
            store(running, record);
        }
    }
}

/// The size of one row of answers: the column's width, a button's height.
fn answer_row(ui: &egui::Ui) -> egui::Vec2 {
    let button =
        ui.text_style_height(&egui::TextStyle::Button) + 2.0 * ui.spacing().button_padding.y;
    egui::vec2(ui.available_width(), button)
}

/// A visual analogue scale: a line between two anchors; a click or drag anywhere on it sets
/// the answer, and only an answer shows a marker (no default position to anchor on).
fn slider(
    ui: &mut egui::Ui,
    question: &Question,
    min: f64,
    max: f64,
    min_label: &str,
    max_label: &str,
    position: Option<f64>,
) -> Option<f64> {
    let mut chosen = None;
    ui.allocate_ui_with_layout(answer_row(ui), Layout::left_to_right(Align::Center), |ui| {
        ui.label(min_label);
        let width = (ui.available_width() - 200.0).clamp(200.0, 700.0);
        let height = ui.text_style_height(&egui::TextStyle::Body) * 1.6;
        let (rect, response) =
            ui.allocate_exact_size(egui::vec2(width, height), egui::Sense::click_and_drag());
        response.widget_info(|| {
            egui::WidgetInfo::labeled(egui::Role::Slider, true, question.prompt.as_str())
        });
        let line_y = rect.center().y;
        let stroke = ui.visuals().widgets.inactive.fg_stroke;
        let painter = ui.painter();
        painter.line_segment(
            [
                egui::pos2(rect.left(), line_y),
                egui::pos2(rect.right(), line_y),
            ],
            egui::Stroke::new(2.0, stroke.color),
        );
        for x in [rect.left(), rect.right()] {
            painter.line_segment(
                [egui::pos2(x, rect.top()), egui::pos2(x, rect.bottom())],
                egui::Stroke::new(2.0, stroke.color),
            );
        }
        if let Some(p) = position {
            let x = rect.left() + ((p - min) / (max - min)) as f32 * rect.width();
            painter.line_segment(
                [egui::pos2(x, rect.top()), egui::pos2(x, rect.bottom())],
                egui::Stroke::new(4.0, ui.visuals().selection.bg_fill),
            );
        }
        if (response.clicked() || response.dragged())
            && let Some(pointer) = response.interact_pointer_pos()
        {
            let fraction = f64::from(((pointer.x - rect.left()) / rect.width()).clamp(0.0, 1.0));
            chosen = Some(min + fraction * (max - min));
        }
        ui.label(max_label);
    });
    chosen
}

/// The protocol's `write_error` text: answers kept, the reason, how to retry.
fn write_error_label(ui: &mut egui::Ui, texts: &protocols::texts::Texts, error: &str) {
    ui.colored_label(
        Color32::RED,
        texts
            .write_error
            .replace("{error}", error)
            .replace("{continue}", &texts.continue_label),
    );
}

/// A questionnaire page: each field with its widget, what was wrong under it after Continue,
/// and Continue, which checks every field and stores the answers before moving on.
fn questionnaire_view(ui: &mut egui::Ui, running: &mut Running, protocol: &Protocol, index: usize) {
    let Some(questionnaire) = protocol.questionnaires.get(index) else {
        return;
    };
    if running.form.as_ref().is_none_or(|f| f.index != index) {
        running.form = Some(Form {
            index,
            entries: questionnaire
                .fields
                .iter()
                .map(Field::empty_entry)
                .collect(),
            problems: Vec::new(),
            store_error: None,
        });
    }
    let Some(form) = running.form.as_mut() else {
        return;
    };
    let texts = &protocol.texts;
    ui.heading(questionnaire.title.as_str());
    egui::ScrollArea::vertical()
        .max_height(ui.available_height() - 80.0)
        .show(ui, |ui| {
            for (i, (field, entry)) in questionnaire
                .fields
                .iter()
                .zip(&mut form.entries)
                .enumerate()
            {
                ui.add_space(12.0);
                let prompt = if field.required {
                    field.prompt.clone()
                } else {
                    format!("{} {}", field.prompt, texts.optional_label)
                };
                let label = ui.label(RichText::new(prompt).strong());
                match (&field.kind, entry) {
                    (FieldKind::Number { .. } | FieldKind::Text { .. }, Entry::Text(text)) => {
                        ui.add(egui::TextEdit::singleline(text).desired_width(320.0))
                            .labelled_by(label.id);
                    }
                    (FieldKind::Choice { options }, Entry::Choice(choice)) => {
                        ui.horizontal_wrapped(|ui| {
                            for option in options {
                                ui.radio_value(
                                    choice,
                                    Some(option.name.clone()),
                                    option.label.as_str(),
                                );
                            }
                        });
                    }
                    (FieldKind::Multiple { options }, Entry::Multiple(chosen)) => {
                        ui.horizontal_wrapped(|ui| {
                            for option in options {
                                let mut ticked = chosen.contains(&option.name);
                                if ui.checkbox(&mut ticked, option.label.as_str()).changed() {
                                    if ticked {
                                        chosen.push(option.name.clone());
                                    } else {
                                        chosen.retain(|c| c != &option.name);
                                    }
                                }
                            }
                        });
                    }
                    _ => {}
                }
                if let Some((_, problem)) = form.problems.iter().find(|(k, _)| *k == i) {
                    ui.colored_label(Color32::RED, problem.as_str());
                }
            }
        });
    if let Some(error) = &form.store_error {
        write_error_label(ui, texts, error);
    }
    ui.add_space(12.0);
    if ui.button(texts.continue_label.as_str()).clicked() {
        match running.session.check_questionnaire(&form.entries) {
            Err(problems) => form.problems = problems,
            Ok(answers) => {
                match running.store.record_questionnaire(
                    protocol,
                    questionnaire,
                    &answers,
                    &storage::utc_now(),
                ) {
                    Ok(()) => {
                        running.form = None;
                        running.session.questionnaire_stored();
                    }
                    Err(e) => {
                        form.problems.clear();
                        form.store_error = Some(e.to_string());
                    }
                }
            }
        }
    }
}

/// One more than the number of participant folders already in the study's results.
fn next_participant_number(study_results: &std::path::Path) -> u32 {
    let count = std::fs::read_dir(study_results)
        .map(|d| {
            d.filter_map(Result::ok)
                .filter(|e| {
                    let name = e.file_name().to_string_lossy().into_owned();
                    name.starts_with("sub-") && name != format!("sub-{}", storage::PILOT_ID)
                })
                .count()
        })
        .unwrap_or(0);
    u32::try_from(count).unwrap_or(0) + 1
}

impl eframe::App for StudyApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.show(ui);
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_refresh_rate_is_the_median_paint_interval() {
        // 60 Hz with one late frame and one repeated timestamp.
        let mut times: Vec<f64> = (0..30).map(|k| f64::from(k) / 60.0).collect();
        times.push(times[29] + 0.05);
        times.push(times[30]);
        let hz = super::refresh_rate(&times).unwrap();
        assert!((hz - 60.0).abs() < 1e-6, "{hz}");
        assert_eq!(super::refresh_rate(&[1.0]), None);
    }
}
