//! The lab window: a thin egui view over the experimenter's setup ([`crate::setup`]) and the
//! session runner ([`crate::runner`]). Each paint ticks the runner, hands it the keys pressed,
//! draws its state (one view per screen and per question kind), and hands it what was
//! clicked. The window decides nothing about the session and stores nothing.

mod screens;
mod setup;
mod trial;

use std::path::PathBuf;

use protocols::Protocol;

use crate::runner::{Event, Runner};
use crate::session::Screen;
use crate::setup::{Lab, Setup};

enum Stage {
    Setup(Box<Setup>),
    Running(Box<Running>),
    /// The experimenter ended the session early or it finished; data are on disk.
    Closed(String),
}

/// A session on screen: its runner and what only the window keeps.
struct Running {
    runner: Runner,
    textures: trial::Textures,
    /// The questionnaire page being filled in.
    page: Option<screens::Page>,
    /// The display profile the session started with (sizes the stimulus area).
    display: Option<protocols::display::DisplayProfile>,
}

/// The whole window's state; [`StudyApp::show`] draws it into any `Ui` (a window or a test).
pub struct StudyApp {
    lab: Lab,
    stage: Stage,
    /// Whether the protocol's fonts are installed in the egui context.
    fonts_installed: bool,
    /// The setup screen's paint times (s), for the refresh rate the profile expects.
    paints: Vec<f64>,
}

impl std::fmt::Debug for StudyApp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StudyApp")
            .field("study", &self.lab.protocol.study.id)
            .finish_non_exhaustive()
    }
}

impl StudyApp {
    pub fn new(protocol: Protocol, seed: u64, results: PathBuf, stimuli: PathBuf) -> Self {
        let lab = Lab {
            display: protocols::display::read(&results),
            protocol,
            seed,
            results,
            stimuli,
            pilot: false,
            frame_log: None,
        };
        Self {
            stage: Stage::Setup(Box::new(Setup::new(&lab))),
            lab,
            fonts_installed: false,
            paints: Vec::new(),
        }
    }

    /// Logs each clip's presented frames (trial, frame, due and presented milliseconds from
    /// the onset) to a CSV at `path`, appending.
    pub fn with_frame_log(mut self, path: PathBuf) -> Self {
        self.lab.frame_log = Some(path);
        self
    }

    /// Pilot mode: the participant id is `pilot` (reserved for it), each run takes the next
    /// free session number, the session file says `"pilot": true`, and `analysis report`
    /// leaves the rows out. For trying a protocol on a colleague or oneself.
    pub fn pilot(mut self) -> Self {
        self.lab.pilot = true;
        self.stage = Stage::Setup(Box::new(Setup::new(&self.lab)));
        self
    }

    /// The current trial's stimulus area and the picture's rectangle in it, as last painted
    /// (points), for checking sizes and letterboxing; `None` before its stimulus shows. Of a
    /// pair, the first member's ([`StudyApp::pair_rects`] has both).
    pub fn stimulus_rects(&self) -> Option<(egui::Rect, egui::Rect)> {
        self.pair_rects().and_then(|rects| rects.first().copied())
    }

    /// Every stimulus of the current trial as last painted: its area and picture rectangle,
    /// in place order.
    pub fn pair_rects(&self) -> Option<Vec<(egui::Rect, egui::Rect)>> {
        let Stage::Running(r) = &self.stage else {
            return None;
        };
        let Screen::Trial { index } = r.runner.session().screen() else {
            return None;
        };
        r.textures
            .rects
            .as_ref()
            .filter(|(trial, _)| trial == index)
            .map(|(_, rects)| rects.clone())
    }

    /// The protocol this app runs.
    pub fn protocol(&self) -> &Protocol {
        &self.lab.protocol
    }

    /// The current screen, for tests and the window title.
    pub fn screen(&self) -> Option<&Screen> {
        match &self.stage {
            Stage::Running(r) => Some(r.runner.session().screen()),
            _ => None,
        }
    }

    pub fn show(&mut self, ui: &mut egui::Ui) {
        if !self.fonts_installed {
            install_fonts(ui.ctx(), &self.lab.protocol.texts.fonts);
            self.fonts_installed = true;
        }
        match &mut self.stage {
            // What the disk says about the form, looked at before the paint.
            Stage::Setup(setup) => setup.refresh(&self.lab, ui.input(|i| i.time)),
            // Participant screens: larger, calmer type than the experimenter's form, scaled
            // with the screen (24 px body text at 1080 lines, never under 18).
            Stage::Running(_) => participant_style(ui),
            Stage::Closed(_) => {}
        }
        let lab = &self.lab;
        let paints = &mut self.paints;
        let mut next = None;
        egui::CentralPanel::default().show(ui, |ui| match &mut self.stage {
            Stage::Setup(setup) => {
                if setup::setup(ui, lab, setup, paints)
                    && let Some((mut runner, note)) = setup.start(lab)
                {
                    eprintln!("{note}");
                    let textures = trial::Textures::upload(ui.ctx(), &mut runner);
                    let display = runner.store().session.display;
                    next = Some(Stage::Running(Box::new(Running {
                        runner,
                        textures,
                        page: None,
                        display,
                    })));
                }
            }
            Stage::Running(running) => {
                // One centred column, so the eye does not travel across a wide screen.
                let width = ui.available_width();
                let column = width.min(1000.0);
                ui.horizontal_top(|ui| {
                    ui.add_space(((width - column) / 2.0).max(0.0));
                    ui.vertical(|ui| {
                        ui.set_width(column);
                        if let Some(message) = running_view(ui, lab, running) {
                            next = Some(Stage::Closed(message));
                        }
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
        if let Some(stage) = next {
            self.stage = stage;
        }
    }
}

fn participant_style(ui: &mut egui::Ui) {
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

/// One paint of a running session: time, keys, the screen, clicks. Returns the closing message
/// once the participant has withdrawn.
fn running_view(ui: &mut egui::Ui, lab: &Lab, running: &mut Running) -> Option<String> {
    let runner = &mut running.runner;
    // Time first, so a key in the frame the response window closes cannot answer late.
    let _ = runner.handle(Event::Tick);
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
    for key in keys {
        let _ = runner.handle(Event::Key(key));
    }
    for note in runner.take_notes() {
        eprintln!("{note}");
    }
    let protocol = &lab.protocol;
    let texts = &protocol.texts;
    let mut events = Vec::new();
    if runner.session().pause_requested() {
        screens::pause(ui, texts, &mut events);
    } else {
        match runner.session().screen().clone() {
            Screen::Consent => screens::consent(ui, texts, runner.consent_error(), &mut events),
            Screen::Instructions => {
                screens::instructions(ui, texts, runner.session(), &mut events);
            }
            Screen::Questionnaire { index } => screens::questionnaire(
                ui,
                protocol,
                index,
                runner.questionnaire_feedback(),
                &mut running.page,
                &mut events,
            ),
            Screen::AfterPractice { .. } => screens::after_practice(ui, texts, &mut events),
            Screen::Break { after_main, .. } => {
                screens::pause_break(ui, protocol, runner.session(), after_main, &mut events);
            }
            Screen::End => screens::end(ui, texts),
            Screen::Trial { index } => trial::trial(
                ui,
                protocol,
                runner,
                running.display.as_ref(),
                &mut running.textures,
                index,
                &mut events,
            ),
        }
    }
    for event in events {
        let _ = runner.handle(event);
    }
    for note in runner.take_notes() {
        eprintln!("{note}");
    }
    if runner.withdrawn() {
        return Some(format!(
            "Session ended by the experimenter after {} trials; it can be resumed later.",
            runner.recorded_trials()
        ));
    }
    if runner.time_driven() {
        ui.ctx().request_repaint();
    }
    None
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

impl eframe::App for StudyApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.show(ui);
    }
}
