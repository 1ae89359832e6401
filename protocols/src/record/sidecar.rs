//! The JSON sidecar of a results file: every column described, from the protocol.

use serde_json::{Map, Value, json};

use super::{Column, RecordLayout};
use crate::model::{Protocol, QuestionKind};

/// The JSON sidecar (`…_trials.json`) describing every column, generated from the protocol.
/// Shaped like a BIDS `_beh.json`: one entry per column with `Description`, and `Levels`,
/// `Units`, or a scale's range and anchors where they apply.
pub fn sidecar(protocol: &Protocol) -> Value {
    let layout = RecordLayout::new(protocol);
    let levels_of = |levels: &[crate::level::Level]| {
        Value::Object(
            levels
                .iter()
                .map(|l| (l.name.clone(), Value::String(l.label.clone())))
                .collect(),
        )
    };
    let mut out = Map::new();
    for (name, column) in layout.names.iter().zip(&layout.columns) {
        let mut entry = Map::new();
        let mut put = |key: &str, value: Value| {
            entry.insert(key.to_owned(), value);
        };
        match column {
            Column::Metadata(meta) => {
                put("Description", json!(metadata_description(meta)));
                match *meta {
                    "is_practice" => put("Levels", json!({"true": "practice", "false": "main"})),
                    "stimulus_kind" => put(
                        "Levels",
                        json!({"human": "a recorded or rendered human performer", "character": "a character (rendered or authored)"}),
                    ),
                    "stim_onset_s" => put("Units", json!("s")),
                    "status" => put(
                        "Levels",
                        json!({"completed": "every required question answered", "skipped": "skipped by the experimenter; no responses", "timed_out": "the response window closed first; unanswered questions are n/a"}),
                    ),
                    _ => {}
                }
            }
            Column::Between => {
                if let Some(b) = &protocol.between {
                    let what = explained(&b.description);
                    put(
                        "Description",
                        json!(format!(
                            "Between-participants factor `{}`{what}; assigned by the protocol's scheme.",
                            b.name
                        )),
                    );
                    put("Levels", levels_of(&b.levels));
                }
            }
            Column::Factor(i) => {
                let f = &protocol.factors[*i];
                let what = explained(&f.description);
                put(
                    "Description",
                    json!(format!(
                        "Within factor `{}`{what}. n/a on trials of a stimulus set without it.",
                        f.name
                    )),
                );
                put("Levels", levels_of(&f.levels));
            }
            Column::Role(i) => {
                let f = &protocol.factors[*i];
                put(
                    "Description",
                    json!(format!(
                        "Role of the trial's `{}` level in the design; n/a on trials without it.",
                        f.name
                    )),
                );
                put(
                    "Levels",
                    json!({"primary": "the primary level (e.g. the character methods target directly)", "secondary": "a secondary level (e.g. driven through the primary)"}),
                );
            }
            Column::Answer(i) => {
                let q = &protocol.questions[*i];
                let optional = if q.required {
                    ""
                } else {
                    " Optional: n/a when not answered."
                };
                match &q.kind {
                    QuestionKind::Choice { options, .. } => {
                        put(
                            "Description",
                            json!(format!(
                                "Answer to \"{}\" (one option).{optional}",
                                q.prompt
                            )),
                        );
                        put("Levels", levels_of(options));
                    }
                    QuestionKind::Scale {
                        min,
                        max,
                        min_label,
                        max_label,
                        ..
                    } => {
                        let ends = [(json!(min), min_label), (json!(max), max_label)];
                        let what = (q.prompt.as_str(), "", optional);
                        range_entry(&mut entry, what, ends, "rating");
                    }
                    QuestionKind::Slider {
                        min,
                        max,
                        min_label,
                        max_label,
                    } => {
                        let ends = [(json!(min), min_label), (json!(max), max_label)];
                        let kind = "visual analogue scale, continuous: ";
                        let what = (q.prompt.as_str(), kind, optional);
                        range_entry(&mut entry, what, ends, "slider position");
                    }
                }
            }
            Column::Correct(i) => {
                let q = &protocol.questions[*i];
                let factor = q.correct_factor().unwrap_or_default();
                let factor_column = protocol
                    .factor(factor)
                    .map_or(factor, |f| f.column.as_str());
                put(
                    "Description",
                    json!(format!(
                        "1 if {} equals {factor_column}, else 0; n/a when unanswered or when the trial has no `{factor}` level.",
                        q.column
                    )),
                );
                put("Levels", json!({"0": "incorrect", "1": "correct"}));
            }
            Column::Pair(name) => {
                put("Description", json!(pair_description(name)));
                if *name == "pair_layout" {
                    put(
                        "Levels",
                        json!({"side_by_side": "both members at once; a on the left, b on the right", "sequential": "a first (labelled A), a blank, then b (B); the trial's onset is b's"}),
                    );
                }
            }
            Column::PreferredLevel(i) => {
                let q = &protocol.questions[*i];
                put(
                    "Description",
                    json!(format!(
                        "The level of the member chosen in {} (a_level or b_level), or tie; n/a when unanswered.",
                        q.column
                    )),
                );
            }
            Column::PairTiming => {
                put(
                    "Description",
                    json!(
                        "How much later b was first presented than a: side by side both start at once (ideally 0; n/a for images); sequential, a's duration plus the gap, as presented."
                    ),
                );
                put("Units", json!("ms"));
            }
            Column::ResponseTime(i) => {
                let q = &protocol.questions[*i];
                put(
                    "Description",
                    json!(format!(
                        "Time from stimulus onset to the last answer to question `{}` ({}).",
                        q.id, q.column
                    )),
                );
                put("Units", json!("s"));
            }
        }
        out.insert(name.clone(), Value::Object(entry));
    }
    Value::Object(out)
}

/// A scale's or slider's entry: "prompt (kind anchors).optional", its units, range and anchor
/// labels.
fn range_entry(
    entry: &mut Map<String, Value>,
    (prompt, kind, optional): (&str, &str, &str),
    ends: [(Value, &String); 2],
    units: &str,
) {
    let [(min, min_label), (max, max_label)] = ends;
    entry.insert(
        "Description".into(),
        json!(format!(
            "{prompt} ({kind}{min} = {min_label}, {max} = {max_label}).{optional}"
        )),
    );
    entry.insert("Units".into(), json!(units));
    entry.insert(
        "Anchors".into(),
        json!({ min.to_string(): min_label, max.to_string(): max_label }),
    );
    entry.insert("MinValue".into(), min);
    entry.insert("MaxValue".into(), max);
}

/// `": description"`, or nothing for an empty one.
fn explained(description: &str) -> String {
    if description.is_empty() {
        String::new()
    } else {
        format!(": {description}")
    }
}

fn metadata_description(column: &str) -> &'static str {
    match column {
        "study_id" => "Study identifier from the protocol file.",
        "app_version" => "Version of the Mien study app that recorded the row.",
        "protocol_sha256" => "SHA-256 of the protocol file the session ran.",
        "participant_id" => "Participant identifier (letters, digits, - and _).",
        "session_id" => "Session identifier within the participant.",
        "seed" => "Study seed from which this participant's order was derived.",
        "is_practice" => "true for practice trials, which analyses exclude.",
        "trial_index" => "Position in the session, counting practice trials, from 0.",
        "trial_number" => "Position within the phase (practice or main), from 1.",
        "stimulus_set" => "Stimulus set of the protocol the trial came from.",
        "stimulus_kind" => "What the stimulus shows.",
        "stimulus_id" => "Stimulus identifier (stimuli manifest key).",
        "stim_file" => "Stimulus file, relative to the stimulus folder.",
        "stim_sha256" => "SHA-256 of the stimulus file as presented.",
        "stim_onset_s" => "Stimulus onset on the session's monotonic clock.",
        "frames_expected" => "Frames the stimulus should show (1 for an image).",
        "frames_presented" => "Frames actually presented.",
        "trial_start_utc" => "Wall-clock start of the trial, RFC 3339 UTC.",
        _ => "Whether the trial was answered.",
    }
}

fn pair_description(column: &str) -> &'static str {
    match column {
        "pair_layout" => "How the pair was shown.",
        "a_stimulus_id" => {
            "Stimulus in place a, on the left or shown first (stimuli manifest key)."
        }
        "a_stim_file" => "File of the stimulus in place a, relative to the stimulus folder.",
        "a_stim_sha256" => "SHA-256 of the stimulus file in place a as presented.",
        "a_level" => {
            "Level of the compared factor of the stimulus in place a (n/a for a stimulus against itself)."
        }
        "b_stimulus_id" => {
            "Stimulus in place b, on the right or shown second (stimuli manifest key)."
        }
        "b_stim_file" => "File of the stimulus in place b, relative to the stimulus folder.",
        "b_stim_sha256" => "SHA-256 of the stimulus file in place b as presented.",
        _ => {
            "Level of the compared factor of the stimulus in place b (n/a for a stimulus against itself)."
        }
    }
}
