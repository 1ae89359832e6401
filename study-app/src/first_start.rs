//! The first start: `study-app` with no command, on a machine with a display, opens the
//! session window on the study — rendering its stimuli first, with a progress bar, when the
//! stimulus folder has no manifest yet.
//!
//! This is the one place study-app uses the stimuli-gen library (ARCHITECTURE.md, layering):
//! the render runs on a worker thread with [`stimuli_gen::generate::render_protocol`], and
//! its progress is shown in the window; when it is done the window becomes the experimenter's
//! setup screen ([`StudyApp`]). Everything else study-app does reads stimuli through their
//! manifest, whoever made them.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use stimuli_gen::generate::{Progress, RenderOptions};

use crate::gui::StudyApp;

/// Why no window can open here, if none can: on Linux an X11 display (the session window is
/// built for X11; Wayland desktops provide one through XWayland). Elsewhere there is always a
/// desktop.
pub fn no_display_reason() -> Option<String> {
    if cfg!(target_os = "linux") {
        let display = std::env::var("DISPLAY").unwrap_or_default();
        if display.trim().is_empty() {
            return Some("no display (DISPLAY is not set)".to_owned());
        }
    }
    None
}

/// Whether `stimuli` holds a manifest (finished stimuli, from stimuli-gen or `study-app
/// stimuli`). A session's start checks every file against it.
pub fn has_stimuli(stimuli: &Path) -> bool {
    stimuli.join(crate::stimuli::MANIFEST).is_file()
}

/// The render of the first start: the reference study at a reduced size (256 px, the learned
/// methods trained on smaller databases) so that it takes minutes on a laptop's CPU. The full
/// set is `stimuli-gen render` (README).
pub fn reduced_render(out: PathBuf, seed: u64) -> RenderOptions {
    RenderOptions {
        size: crate::stimuli::REDUCED_SIZE,
        seed,
        model_scale: stimuli_gen::learned::Scale::QUICK,
        ..RenderOptions::new(out)
    }
}

/// What the worker has done so far, shared with the window.
#[derive(Debug, Default)]
struct RenderStatus {
    frames_total: u64,
    frames_done: u64,
    notes: Vec<String>,
    /// `Some` when the render has ended: its summary line, or why it failed.
    outcome: Option<Result<String, String>>,
}

/// The worker's [`Progress`]: into the shared status, asking the window to repaint.
struct SharedProgress {
    status: Arc<Mutex<RenderStatus>>,
    ctx: egui::Context,
}

impl SharedProgress {
    fn update(&self, change: impl FnOnce(&mut RenderStatus)) {
        if let Ok(mut status) = self.status.lock() {
            change(&mut status);
        }
        self.ctx.request_repaint();
    }
}

impl Progress for SharedProgress {
    fn set_length(&mut self, frames: u64) {
        self.update(|s| s.frames_total = frames);
    }
    fn advance(&mut self, frames: u64) {
        // The bar moves five times a second: a repaint per frame would take the CPU the
        // render needs (on a machine without a GPU both draw on the CPU).
        if let Ok(mut status) = self.status.lock() {
            status.frames_done += frames;
        }
        self.ctx
            .request_repaint_after(std::time::Duration::from_millis(200));
    }
    fn note(&mut self, text: &str) {
        self.update(|s| s.notes.push(text.to_owned()));
    }
}

enum Stage {
    /// The render has not started (it starts on the first frame, which gives it the context).
    Waiting(Box<RenderOptions>),
    Rendering {
        status: Arc<Mutex<RenderStatus>>,
        started: std::time::Instant,
        out: PathBuf,
        worker: std::thread::JoinHandle<()>,
    },
    Failed(String),
    Ready,
}

/// The window of the first start: the render's progress, then the session app.
pub struct FirstStart {
    stage: Stage,
    app: StudyApp,
}

impl std::fmt::Debug for FirstStart {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FirstStart")
            .field("app", &self.app)
            .finish_non_exhaustive()
    }
}

impl FirstStart {
    /// The session `app`, after rendering its protocol's stimuli with `render` (`None` when
    /// they are there: the app opens at once).
    pub fn new(app: StudyApp, render: Option<RenderOptions>) -> Self {
        let stage = match render {
            Some(options) => Stage::Waiting(Box::new(options)),
            None => Stage::Ready,
        };
        Self { stage, app }
    }

    /// The session app, once the stimuli are ready.
    pub fn app(&self) -> Option<&StudyApp> {
        matches!(self.stage, Stage::Ready).then_some(&self.app)
    }

    /// Whether the render is still going.
    pub fn rendering(&self) -> bool {
        matches!(self.stage, Stage::Waiting(_) | Stage::Rendering { .. })
    }

    pub fn show(&mut self, ui: &mut egui::Ui) {
        if let Stage::Waiting(options) = &self.stage {
            let options = (**options).clone();
            let status = Arc::new(Mutex::new(RenderStatus::default()));
            let mut progress = SharedProgress {
                status: status.clone(),
                ctx: ui.ctx().clone(),
            };
            let protocol = self.app.protocol().clone();
            let out = options.out.clone();
            let worker = std::thread::spawn(move || {
                let outcome =
                    stimuli_gen::generate::render_protocol(&protocol, &options, &mut progress)
                        .map(|s| {
                            format!(
                                "rendered {} stimuli ({} files) in {:.0} s on {}",
                                s.stimuli, s.files, s.total_seconds, s.renderer
                            )
                        })
                        .map_err(|e| format!("{e:#}"));
                progress.update(|s| s.outcome = Some(outcome));
            });
            self.stage = Stage::Rendering {
                status,
                started: std::time::Instant::now(),
                out,
                worker,
            };
        }
        let finished = match &self.stage {
            Stage::Rendering { status, worker, .. } => {
                let outcome = status.lock().ok().and_then(|s| s.outcome.clone());
                // A worker that ended without an outcome panicked (its message is on stderr).
                outcome.or_else(|| {
                    worker.is_finished().then(|| {
                        Err(
                            "the render stopped unexpectedly; its message is in the terminal"
                                .into(),
                        )
                    })
                })
            }
            _ => None,
        };
        match finished {
            Some(Ok(summary)) => {
                eprintln!("{summary}");
                self.stage = Stage::Ready;
            }
            Some(Err(message)) => self.stage = Stage::Failed(message),
            None => {}
        }
        match &mut self.stage {
            Stage::Ready => self.app.show(ui),
            Stage::Rendering {
                status,
                started,
                out,
                ..
            } => {
                let (done, total, notes) = status
                    .lock()
                    .map(|s| (s.frames_done, s.frames_total, s.notes.clone()))
                    .unwrap_or_default();
                let elapsed = started.elapsed().as_secs_f64();
                egui::CentralPanel::default().show(ui, |ui| {
                    ui.vertical_centered(|ui| {
                        ui.add_space(60.0);
                        ui.heading(&self.app.protocol().study.title);
                        ui.add_space(20.0);
                        ui.label(format!(
                            "Rendering the study's stimuli into {} (first start only; a reduced \
                             size — `stimuli-gen render` makes the full set).",
                            out.display()
                        ));
                        ui.add_space(10.0);
                        let fraction = if total > 0 {
                            done as f32 / total as f32
                        } else {
                            0.0
                        };
                        let remaining = if done > 0 && total > done {
                            format!(
                                ", about {:.0} s left",
                                elapsed / done as f64 * (total - done) as f64
                            )
                        } else {
                            String::new()
                        };
                        ui.add(
                            egui::ProgressBar::new(fraction)
                                .desired_width(480.0)
                                .text(format!("{done} / {total} frames{remaining}")),
                        );
                        for note in notes.iter().rev().take(3) {
                            ui.small(note);
                        }
                    });
                });
            }
            Stage::Failed(message) => {
                let message = message.clone();
                egui::CentralPanel::default().show(ui, |ui| {
                    ui.heading("The stimuli could not be rendered");
                    ui.label(message);
                    ui.label(
                        "Render them with `stimuli-gen render`, or bring stimuli made elsewhere \
                         and write their manifest with `study-app stimuli`; then start again.",
                    );
                });
            }
            Stage::Waiting(_) => {}
        }
    }
}

impl eframe::App for FirstStart {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.show(ui);
    }
}
