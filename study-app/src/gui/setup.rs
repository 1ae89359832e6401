//! The experimenter's setup screen: the form ([`crate::setup::Form`]) and what the disk says
//! about it ([`crate::setup::Setup`], refreshed before each paint), the display profile and a
//! refresh-rate check against it, and Start.

use egui::Color32;

use crate::setup::{Lab, Setup};

/// Paints timed on the setup screen before the refresh rate is reported.
const REFRESH_SAMPLES: usize = 61;

/// Draws the setup; `true` when Start was pressed (with ids and reason in order).
pub(super) fn setup(
    ui: &mut egui::Ui,
    lab: &Lab,
    setup: &mut Setup,
    paints: &mut Vec<f64>,
) -> bool {
    let protocol = &lab.protocol;
    ui.heading(format!(
        "{} v{} — experimenter",
        protocol.study.title, protocol.study.version
    ));
    if lab.pilot {
        ui.colored_label(
            Color32::YELLOW,
            "PILOT — these data are marked as pilot and left out of the report.",
        );
    }
    ui.add_space(8.0);
    let form = &mut setup.form;
    egui::Grid::new("setup")
        .num_columns(2)
        .spacing([12.0, 8.0])
        .show(ui, |ui| {
            let label = ui.label("Participant id");
            ui.add_enabled(
                !lab.pilot,
                egui::TextEdit::singleline(&mut form.participant_id).hint_text("e.g. P07"),
            )
            .labelled_by(label.id);
            ui.end_row();
            let label = ui.label("Session");
            ui.text_edit_singleline(&mut form.session_id)
                .labelled_by(label.id);
            ui.end_row();
            let label = ui.label("Participant number");
            ui.add(egui::DragValue::new(&mut form.participant_number).range(1..=100_000))
                .labelled_by(label.id);
            ui.end_row();
        });
    let (assigned, _) = protocols::assign_condition(
        protocol,
        lab.seed,
        form.participant_number.saturating_sub(1),
    );
    ui.label(format!(
        "Condition assigned by the protocol's balanced scheme: {assigned}"
    ));
    if let Some(line) = setup.stimuli_line() {
        if line.found {
            ui.label(line.text.as_str());
        } else {
            ui.colored_label(Color32::YELLOW, line.text.as_str());
        }
    }
    let side = super::trial::stimulus_side(
        ui.ctx(),
        protocol.timeline.stimulus_size,
        lab.display.as_ref().ok().and_then(Option::as_ref),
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
    display_profile(ui, lab, paints);
    let form = &mut setup.form;
    if let Some(between) = &protocol.between {
        ui.horizontal(|ui| {
            ui.label("Override:");
            ui.radio_value(&mut form.override_condition, None, "keep assigned");
            for level in &between.levels {
                ui.radio_value(
                    &mut form.override_condition,
                    Some(level.name.clone()),
                    level.label.as_str(),
                );
            }
        });
        if form.override_condition.is_some() {
            ui.horizontal(|ui| {
                let label = ui.label("Reason (logged)");
                ui.text_edit_singleline(&mut form.override_reason)
                    .labelled_by(label.id);
            });
        }
    }
    if setup.id_invalid() {
        ui.colored_label(
            Color32::RED,
            "Participant ids use letters, digits, - and _ only.",
        );
    }
    if setup.id_reserved(lab) {
        ui.colored_label(
            Color32::RED,
            "The id `pilot` is reserved for pilot runs (study-app run --pilot).",
        );
    }
    if let Some(rows) = setup.existing_rows() {
        let total = protocols::design::phase_trials(protocol, &protocol.practice).len()
            + protocols::design::phase_trials(protocol, &protocol.main).len();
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
        if let Some(holder) = setup.stale_lock() {
            let text = format!(
                "Take the session over from study-app pid {} (since {}), which is no longer running",
                holder.pid, holder.started_utc
            );
            ui.checkbox(&mut setup.form.take_over_stale_lock, text);
        }
    }
    let ready = setup.ids_ok(lab) && setup.reason_ok();
    ui.add_enabled(ready, egui::Button::new("Start session"))
        .clicked()
}

/// The display profile, and — when it names a refresh rate — the rate measured over 60
/// repaints, warned about when it differs by more than 5 %.
fn display_profile(ui: &mut egui::Ui, lab: &Lab, paints: &mut Vec<f64>) {
    let profile = match &lab.display {
        Err(message) => {
            ui.colored_label(Color32::RED, message.as_str());
            return;
        }
        Ok(None) => return,
        Ok(Some(profile)) => profile,
    };
    let size = match lab.protocol.timeline.stimulus_size {
        protocols::texts::StimulusSize::Degrees(d) => {
            format!("; stimuli {d}° = {:.1} cm", profile.centimetres(d))
        }
        _ => String::new(),
    };
    ui.label(format!(
        "Display profile: {} × {} cm at {} cm{size}",
        profile.width_cm, profile.height_cm, profile.distance_cm
    ));
    let Some(expected) = profile.refresh_hz else {
        return;
    };
    if paints.len() < REFRESH_SAMPLES {
        paints.push(ui.input(|i| i.time));
        ui.ctx().request_repaint();
    } else if let Some(measured) = crate::setup::refresh_rate(paints) {
        if (measured - expected).abs() <= 0.05 * expected {
            ui.label(format!(
                "Refresh rate {measured:.1} Hz, as the profile expects."
            ));
        } else {
            ui.colored_label(
                Color32::YELLOW,
                format!(
                    "The display profile expects {expected} Hz, but this screen refreshes at {measured:.1} Hz: set the display's mode (or correct refresh_hz in {}) before a session.",
                    lab.results.join(protocols::display::DISPLAY_PROFILE).display()
                ),
            );
        }
    }
}
