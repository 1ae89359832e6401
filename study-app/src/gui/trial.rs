//! A trial screen: progress, the stimulus area as the runner says (empty, a fixation cross,
//! the stimuli letterboxed in one square), and the questions once the stimulus has shown —
//! option buttons in the participant's order, scale points, the slider. Clicks become
//! [`Event`]s; the textures are the view's own.

use egui::{Align, Color32, Layout, RichText, TextureHandle, TextureOptions};
use protocols::Protocol;
use protocols::model::{Question, QuestionKind};
use protocols::record::ResponseValue;
use protocols::texts::{Progress, StimulusSize};

use crate::frames::Frame;
use crate::runner::{Event, Picture, Runner, StimulusArea};

/// The trial screens' pictures on the GPU: each image uploaded at the start (per trial and
/// member), one texture per member for the clips on screen (each due frame replaces its
/// pixels), and where the last stimuli were painted.
#[derive(Default)]
pub(super) struct Textures {
    images: Vec<Vec<Option<TextureHandle>>>,
    /// Per member: the trial whose clip it shows, and its texture.
    clips: Vec<Option<(usize, TextureHandle)>>,
    /// The stimuli last painted: their trial, and per picture its area and the picture's
    /// rectangle within it.
    pub(super) rects: Option<(usize, Vec<(egui::Rect, egui::Rect)>)>,
}

impl Textures {
    /// Uploads the runner's images (named by their stimulus ids).
    pub(super) fn upload(ctx: &egui::Context, runner: &mut Runner) -> Self {
        let names: Vec<Vec<String>> = runner
            .session()
            .schedule()
            .trials
            .iter()
            .map(|t| t.stimulus_ids().into_iter().map(str::to_owned).collect())
            .collect();
        let mut images: Vec<Vec<Option<TextureHandle>>> =
            names.iter().map(|n| vec![None; n.len()]).collect();
        for ((trial, member), image) in runner.take_images() {
            let size = [image.width() as usize, image.height() as usize];
            if let Some(slot) = images.get_mut(trial).and_then(|m| m.get_mut(member)) {
                *slot = Some(ctx.load_texture(
                    names[trial][member].clone(),
                    egui::ColorImage::from_rgba_unmultiplied(size, image.as_raw()),
                    TextureOptions::LINEAR,
                ));
            }
        }
        Self {
            images,
            clips: Vec::new(),
            rects: None,
        }
    }

    /// Puts `frame` of trial `trial`'s clip of member `member` into that member's texture.
    fn set_clip_frame(
        &mut self,
        ctx: &egui::Context,
        trial: usize,
        member: usize,
        name: &str,
        frame: Frame,
    ) {
        let image = color_image(frame);
        if self.clips.len() <= member {
            self.clips.resize_with(member + 1, || None);
        }
        let slot = &mut self.clips[member];
        match slot {
            // Same size: written into the existing texture (no new GPU allocation).
            Some((t, texture)) if *t == trial && image.size == texture.size() => {
                texture.set_partial([0, 0], image, TextureOptions::LINEAR);
            }
            Some((t, texture)) if *t == trial => texture.set(image, TextureOptions::LINEAR),
            _ => {
                let texture =
                    ctx.load_texture(format!("{name}#clip"), image, TextureOptions::LINEAR);
                *slot = Some((trial, texture));
            }
        }
    }

    fn picture(&self, picture: Picture) -> Option<&TextureHandle> {
        match picture {
            Picture::Image { trial, member } => self
                .images
                .get(trial)
                .and_then(|m| m.get(member))
                .and_then(Option::as_ref),
            Picture::ClipFrame { trial, member, .. } => self
                .clips
                .get(member)
                .and_then(Option::as_ref)
                .filter(|(t, _)| *t == trial)
                .map(|(_, texture)| texture),
        }
    }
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

/// The side of the stimulus area in points: the protocol's pixels, its degrees of visual angle
/// through the display profile (the screen's width in pixels is the monitor's, or the window's
/// when the monitor is unknown, as in a full-screen session), or 45 % of the screen height.
pub(super) fn stimulus_side(
    ctx: &egui::Context,
    size: StimulusSize,
    display: Option<&protocols::display::DisplayProfile>,
) -> f32 {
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

/// A stimulus in its box: the box is always `rect` (so the questions below never move), the
/// picture scaled to fit it with its aspect ratio kept and centred — letterboxed or
/// pillarboxed, never stretched. Returns the area and the picture's rectangle.
fn letterboxed(
    ui: &egui::Ui,
    texture: &TextureHandle,
    rect: egui::Rect,
) -> (egui::Rect, egui::Rect) {
    let area = rect.size();
    let size = texture.size_vec2();
    let scale = (area.x / size.x.max(1.0)).min(area.y / size.y.max(1.0));
    let fitted = egui::Rect::from_center_size(rect.center(), size * scale);
    egui::Image::new(texture).paint_at(ui, fitted);
    (rect, fitted)
}

/// A sequential pair's member's place label ("A", "B": the preference question's labels of
/// its places) in the top-left corner of its square, over the picture.
fn place_label(ui: &egui::Ui, protocol: &Protocol, picture: Picture, cell: egui::Rect) {
    let member = match picture {
        Picture::Image { member, .. } | Picture::ClipFrame { member, .. } => member,
    };
    let label = protocol
        .questions
        .iter()
        .find(|q| q.preference.is_some())
        .and_then(|q| match &q.kind {
            QuestionKind::Choice { options, .. } => options.get(member),
            _ => None,
        })
        .map_or_else(|| ["A", "B"][member.min(1)].to_owned(), |o| o.label.clone());
    let at = cell.min + egui::vec2(8.0, 6.0);
    let font = egui::FontId::proportional(28.0);
    let painter = ui.painter();
    let galley = painter.layout_no_wrap(label, font, Color32::WHITE);
    let back = egui::Rect::from_min_size(at, galley.size()).expand(4.0);
    painter.rect_filled(back, 4.0, Color32::from_black_alpha(160));
    painter.galley(at, galley, Color32::WHITE);
}

/// Trial k of n in the phase, as the protocol asks (text or a thin bar).
fn progress(ui: &mut egui::Ui, protocol: &Protocol, runner: &Runner) {
    let Some(trial) = runner.session().current_trial() else {
        return;
    };
    let n = runner
        .session()
        .schedule()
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

/// Trial `index`: what the runner shows, then (from the onset) the questions and Continue.
pub(super) fn trial(
    ui: &mut egui::Ui,
    protocol: &Protocol,
    runner: &mut Runner,
    display: Option<&protocols::display::DisplayProfile>,
    textures: &mut Textures,
    index: usize,
    events: &mut Vec<Event>,
) {
    let Some((is_practice, stimulus_ids)) = runner.session().current_trial().map(|t| {
        let ids: Vec<String> = t.stimulus_ids().into_iter().map(str::to_owned).collect();
        (t.is_practice, ids)
    }) else {
        return;
    };
    let texts = &protocol.texts;
    progress(ui, protocol, runner);
    if is_practice {
        ui.label(RichText::new(texts.practice_label.as_str()).italics());
    }
    // A due clip frame is uploaded whatever shows: the first one before the onset.
    for (member, frame) in runner.take_frames() {
        let name = stimulus_ids.get(member).map_or("", String::as_str);
        textures.set_clip_frame(ui.ctx(), index, member, name, frame);
    }
    if let Some(error) = runner.media_error() {
        ui.colored_label(Color32::RED, error);
        return;
    }
    // The stimulus area keeps its place through the interval, the fixation and the blank: one
    // square, or a pair's two squares side by side at equal size (narrowed to fit the window);
    // a sequential pair's members take the one square in turn, each under its place's label.
    let sequential = runner
        .session()
        .current_trial()
        .and_then(|t| protocol.stimulus_set(&t.stimulus_set))
        .and_then(protocols::model::StimulusSet::sequential_gap_s)
        .is_some();
    let members = if sequential {
        1
    } else {
        stimulus_ids.len().max(1)
    };
    let gap = 16.0;
    let side = stimulus_side(ui.ctx(), protocol.timeline.stimulus_size, display)
        .min((ui.available_width() - gap * (members - 1) as f32) / members as f32);
    let area = egui::vec2(side, side);
    let whole = egui::vec2(side * members as f32 + gap * (members - 1) as f32, side);
    ui.with_layout(Layout::top_down(Align::Center), |ui| {
        match runner.stimulus_area() {
            StimulusArea::Empty => {
                ui.allocate_exact_size(whole, egui::Sense::hover());
            }
            StimulusArea::Fixation => {
                let (rect, _) = ui.allocate_exact_size(whole, egui::Sense::hover());
                fixation_cross(ui, rect);
            }
            StimulusArea::Stimuli(pictures) => {
                let (row, _) = ui.allocate_exact_size(whole, egui::Sense::hover());
                let mut painted = Vec::new();
                for (k, picture) in pictures.iter().enumerate() {
                    let min = row.min + egui::vec2((side + gap) * k as f32, 0.0);
                    let cell = egui::Rect::from_min_size(min, area);
                    if let Some(texture) = textures.picture(*picture) {
                        painted.push(letterboxed(ui, texture, cell));
                    }
                    if sequential {
                        place_label(ui, protocol, *picture, cell);
                    }
                }
                if !painted.is_empty() {
                    textures.rects = Some((index, painted));
                }
            }
        }
    });
    // The questions come with the stimulus.
    if runner.session().onset_s().is_none() {
        return;
    }
    questions(ui, protocol, runner, events);
    ui.add_space(10.0);
    if let Some(error) = runner.session().write_error() {
        super::screens::write_error_label(ui, texts, error);
    }
    // After a failed write, Continue stores the kept record again (a timed-out one too).
    let session = runner.session();
    let enabled = session.failed_record().is_some() || session.can_continue();
    if ui
        .add_enabled(enabled, egui::Button::new(texts.continue_label.as_str()))
        .clicked()
    {
        events.push(Event::Continue);
    }
}

/// Every question of the protocol with its answer so far; a click is an answer event.
fn questions(ui: &mut egui::Ui, protocol: &Protocol, runner: &Runner, events: &mut Vec<Event>) {
    let session = runner.session();
    for (q, question) in protocol.questions.iter().enumerate() {
        ui.add_space(6.0);
        let prompt = if question.required {
            question.prompt.clone()
        } else {
            format!("{} {}", question.prompt, protocol.texts.optional_label)
        };
        ui.label(RichText::new(prompt).strong());
        let current = session.answers()[q].as_ref().map(|a| &a.value);
        let chosen = match &question.kind {
            QuestionKind::Choice { keys, .. } => {
                // The options in this participant's order (borrowed, not copied every frame).
                let shown = session.schedule().options_shown(question);
                let mut chosen = None;
                ui.horizontal_wrapped(|ui| {
                    for (i, option) in shown.iter().enumerate() {
                        // A preference's buttons show its digits (its arrow keys answer too;
                        // egui's fonts have no arrow glyphs).
                        let own_key = keys
                            .get(&option.name)
                            .filter(|_| question.preference.is_none());
                        let key = own_key.map(|k| k.to_uppercase()).or_else(|| {
                            (question.takes_default_digits() && i < 9).then(|| (i + 1).to_string())
                        });
                        let text = match key {
                            Some(key) => format!("{key} {}", option.label),
                            None => option.label.clone(),
                        };
                        let selected =
                            matches!(current, Some(ResponseValue::Option(o)) if *o == option.name);
                        if ui.selectable_label(selected, text).clicked() {
                            chosen = Some(ResponseValue::Option(option.name.clone()));
                        }
                    }
                });
                chosen
            }
            QuestionKind::Scale {
                min,
                max,
                min_label,
                max_label,
                keys,
            } => {
                let mut chosen = None;
                // Anchors centred on the buttons' row, not on its top edge.
                let row = Layout::left_to_right(Align::Center).with_main_wrap(true);
                ui.allocate_ui_with_layout(answer_row(ui), row, |ui| {
                    ui.label(min_label.as_str());
                    for v in *min..=*max {
                        let text = match keys.get(&v) {
                            Some(key) => format!("{v} ({})", key.to_uppercase()),
                            None => v.to_string(),
                        };
                        let selected = current == Some(&ResponseValue::Point(v));
                        if ui.selectable_label(selected, text).clicked() {
                            chosen = Some(ResponseValue::Point(v));
                        }
                    }
                    ui.label(max_label.as_str());
                });
                chosen
            }
            QuestionKind::Slider {
                min,
                max,
                min_label,
                max_label,
            } => {
                let position = match current {
                    Some(ResponseValue::Position(p)) => Some(*p),
                    _ => None,
                };
                slider(ui, question, (*min, *max), (min_label, max_label), position)
                    .map(ResponseValue::Position)
            }
        };
        if let Some(value) = chosen {
            events.push(Event::Answer { question: q, value });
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
    (min, max): (f64, f64),
    (min_label, max_label): (&str, &str),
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
        let stroke = egui::Stroke::new(2.0, ui.visuals().widgets.inactive.fg_stroke.color);
        let painter = ui.painter();
        painter.line_segment(
            [
                egui::pos2(rect.left(), line_y),
                egui::pos2(rect.right(), line_y),
            ],
            stroke,
        );
        for x in [rect.left(), rect.right()] {
            painter.line_segment(
                [egui::pos2(x, rect.top()), egui::pos2(x, rect.bottom())],
                stroke,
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
