//! The participant's screens other than trials: consent, instructions, the screen after the
//! practice, breaks, questionnaire pages, the pause and the end. Each draws the runner's state
//! and returns what was pressed as [`Event`]s; none changes the session itself.

use egui::{Color32, RichText};
use protocols::Protocol;
use protocols::questionnaire::{Entry, Field, FieldKind};
use protocols::texts::Texts;

use crate::runner::Event;
use crate::session::Session;

/// A questionnaire page's entries as typed (the runner checks and stores them on Continue).
#[derive(Debug)]
pub(super) struct Page {
    index: usize,
    entries: Vec<Entry>,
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

/// A button that Enter also presses (the runner handles the key), with the protocol's hint.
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

/// The protocol's `write_error` text: answers kept, the reason, how to retry.
pub(super) fn write_error_label(ui: &mut egui::Ui, texts: &Texts, error: &str) {
    ui.colored_label(
        Color32::RED,
        texts
            .write_error
            .replace("{error}", error)
            .replace("{continue}", &texts.continue_label),
    );
}

/// The pause screen: resume, or (the experimenter) end the session.
pub(super) fn pause(ui: &mut egui::Ui, texts: &Texts, events: &mut Vec<Event>) {
    ui.vertical_centered(|ui| {
        ui.add_space(60.0);
        ui.heading(texts.pause_title.as_str());
        ui.label(texts.pause.as_str());
        if ui.button(texts.resume.as_str()).clicked() {
            events.push(Event::Resume);
        }
        if ui.button("End session (experimenter)").clicked() {
            events.push(Event::Withdraw);
        }
    });
}

/// The information sheet and the agreement (with why storing it failed, for the experimenter).
pub(super) fn consent(
    ui: &mut egui::Ui,
    texts: &Texts,
    error: Option<&str>,
    events: &mut Vec<Event>,
) {
    ui.heading(texts.consent_title.as_str());
    paragraphs(ui, &texts.consent);
    if let Some(error) = error {
        ui.colored_label(
            Color32::RED,
            format!("Could not record the consent: {error}"),
        );
    }
    if enter_button(ui, &texts.agree, &texts.enter_hint) {
        events.push(Event::Continue);
    }
}

pub(super) fn instructions(
    ui: &mut egui::Ui,
    texts: &Texts,
    session: &Session,
    events: &mut Vec<Event>,
) {
    ui.heading(texts.instructions_title.as_str());
    let page = session.instruction_page();
    paragraphs(ui, texts.instructions.get(page).map_or("", String::as_str));
    let last = page + 1 >= texts.instructions.len();
    let label = if last { &texts.begin } else { &texts.next };
    if enter_button(ui, label, &texts.enter_hint) {
        events.push(Event::Continue);
    }
}

pub(super) fn after_practice(ui: &mut egui::Ui, texts: &Texts, events: &mut Vec<Event>) {
    paragraphs(ui, texts.after_practice.as_deref().unwrap_or_default());
    if enter_button(ui, &texts.continue_label, &texts.enter_hint) {
        events.push(Event::Continue);
    }
}

/// A break after `after_main` main trials.
pub(super) fn pause_break(
    ui: &mut egui::Ui,
    protocol: &Protocol,
    session: &Session,
    after_main: usize,
    events: &mut Vec<Event>,
) {
    let texts = &protocol.texts;
    let total = session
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
        events.push(Event::Continue);
    }
}

pub(super) fn end(ui: &mut egui::Ui, texts: &Texts) {
    ui.vertical_centered(|ui| {
        ui.add_space(80.0);
        for paragraph in reflow(&texts.end) {
            ui.heading(paragraph);
        }
    });
}

/// A questionnaire page: each field with its widget, what was wrong under it after Continue,
/// and Continue, which hands the entries to the runner (it checks and stores them).
pub(super) fn questionnaire(
    ui: &mut egui::Ui,
    protocol: &Protocol,
    index: usize,
    feedback: (&[(usize, String)], Option<&str>),
    page: &mut Option<Page>,
    events: &mut Vec<Event>,
) {
    let Some(questionnaire) = protocol.questionnaires.get(index) else {
        return;
    };
    if page.as_ref().is_none_or(|p| p.index != index) {
        *page = Some(Page {
            index,
            entries: questionnaire
                .fields
                .iter()
                .map(Field::empty_entry)
                .collect(),
        });
    }
    let Some(page) = page.as_mut() else {
        return;
    };
    let (problems, store_error) = feedback;
    let texts = &protocol.texts;
    ui.heading(questionnaire.title.as_str());
    egui::ScrollArea::vertical()
        .max_height(ui.available_height() - 80.0)
        .show(ui, |ui| {
            for (i, (field, entry)) in questionnaire
                .fields
                .iter()
                .zip(&mut page.entries)
                .enumerate()
            {
                ui.add_space(12.0);
                let prompt = if field.required {
                    field.prompt.clone()
                } else {
                    format!("{} {}", field.prompt, texts.optional_label)
                };
                let label = ui.label(RichText::new(prompt).strong());
                field_widget(ui, field, entry, label.id);
                if let Some((_, problem)) = problems.iter().find(|(k, _)| *k == i) {
                    ui.colored_label(Color32::RED, problem.as_str());
                }
            }
        });
    if let Some(error) = store_error {
        write_error_label(ui, texts, error);
    }
    ui.add_space(12.0);
    if ui.button(texts.continue_label.as_str()).clicked() {
        events.push(Event::Questionnaire(page.entries.clone()));
    }
}

/// One field's widget, editing its entry.
fn field_widget(ui: &mut egui::Ui, field: &Field, entry: &mut Entry, label: egui::Id) {
    match (&field.kind, entry) {
        (FieldKind::Number { .. } | FieldKind::Text { .. }, Entry::Text(text)) => {
            ui.add(egui::TextEdit::singleline(text).desired_width(320.0))
                .labelled_by(label);
        }
        (FieldKind::Choice { options }, Entry::Choice(choice)) => {
            ui.horizontal_wrapped(|ui| {
                for option in options {
                    ui.radio_value(choice, Some(option.name.clone()), option.label.as_str());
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
}
