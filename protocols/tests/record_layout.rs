//! The results row follows the protocol: its columns, written out here by hand, for the
//! reference study and for the two example protocols of other shapes; rows round-trip; the
//! sidecar describes every column; a format 1 file still loads.
#![allow(clippy::unwrap_used)] // Test helpers: a failed unwrap is a failed test.

use std::collections::BTreeMap;
use std::path::Path;

use protocols::record::{RecordLayout, Response, ResponseValue, TrialRecord, TrialStatus, sidecar};
use protocols::{Protocol, load};

fn example(name: &str) -> Protocol {
    load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("examples")
            .join(name),
    )
    .unwrap()
}

/// The reference study keeps every column it had before the record followed the protocol.
#[test]
fn the_reference_header_is_the_one_miencap_sessions_have_always_had() {
    let expected = "study_id,app_version,protocol_sha256,participant_id,session_id,condition,seed,\
is_practice,trial_index,trial_number,stimulus_set,stimulus_kind,stimulus_id,stim_file,stim_sha256,\
character,character_role,method,target_emotion,response_emotion,correct,rating_intensity,\
rating_appeal,rt_choice_s,rt_intensity_s,rt_appeal_s,stim_onset_s,frames_expected,\
frames_presented,trial_start_utc,status";
    let layout = RecordLayout::new(&protocols::miencap().unwrap());
    assert_eq!(layout.csv_header(), expected);
}

#[test]
fn a_study_without_a_between_factor_has_its_own_columns() {
    let expected = "study_id,app_version,protocol_sha256,participant_id,session_id,seed,\
is_practice,trial_index,trial_number,stimulus_set,stimulus_kind,stimulus_id,stim_file,stim_sha256,\
style,animation_source,technique,technique_correct,naturalness,eerie,rt_technique_s,\
rt_naturalness_s,rt_eeriness_s,stim_onset_s,frames_expected,frames_presented,trial_start_utc,status";
    let layout = RecordLayout::new(&example("style-uncanny.toml"));
    assert_eq!(layout.csv_header(), expected);
}

#[test]
fn a_single_question_study_with_three_displays_has_its_own_columns() {
    let expected = "study_id,app_version,protocol_sha256,participant_id,session_id,condition,seed,\
is_practice,trial_index,trial_number,stimulus_set,stimulus_kind,stimulus_id,stim_file,stim_sha256,\
speaker,expression,intensity,rt_intensity_s,stim_onset_s,frames_expected,frames_presented,\
trial_start_utc,status";
    let layout = RecordLayout::new(&example("display-intensity.toml"));
    assert_eq!(layout.csv_header(), expected);
}

fn row(protocol: &Protocol, participant: u32, trial: usize) -> TrialRecord {
    let schedule = protocols::schedule(protocol, protocol.randomization.seed, participant).unwrap();
    let t = &schedule.trials[trial];
    let responses = protocol
        .questions
        .iter()
        .enumerate()
        .map(|(i, q)| {
            let value = match &q.kind {
                protocols::model::QuestionKind::Choice { options, .. } => {
                    ResponseValue::Option(options[i % options.len()].name.clone())
                }
                protocols::model::QuestionKind::Scale { max, .. } => ResponseValue::Point(*max),
                protocols::model::QuestionKind::Slider { min, max, .. } => {
                    ResponseValue::Position(min + (max - min) / 3.0)
                }
            };
            // Every other trial leaves the last question unanswered (optional, or timed out).
            (trial.is_multiple_of(2) || i + 1 < protocol.questions.len()).then_some(Response {
                value,
                rt_s: 1.25 + i as f64,
            })
        })
        .collect();
    TrialRecord {
        study_id: schedule.study_id.clone(),
        app_version: "test".into(),
        protocol_sha256: protocol.sha256.clone(),
        participant_id: "P01".into(),
        session_id: "1".into(),
        condition: protocol
            .between
            .as_ref()
            .map(|_| schedule.condition.clone()),
        seed: schedule.study_seed,
        is_practice: t.is_practice,
        trial_index: t.trial_index,
        trial_number: t.trial_number,
        stimulus_set: t.stimulus_set.clone(),
        stimulus_kind: t.kind.clone(),
        stimulus_id: t.stimulus_id.clone(),
        stim_file: t.stim_file.clone(),
        stim_sha256: "cd".repeat(32),
        levels: t.levels.clone(),
        responses,
        stim_onset_s: Some(12.5),
        frames_expected: 24,
        frames_presented: trial.is_multiple_of(3).then_some(23),
        trial_start_utc: "2026-12-14T09:30:00.123Z".into(),
        status: if trial.is_multiple_of(2) {
            TrialStatus::Completed
        } else {
            TrialStatus::TimedOut
        },
        pair: None,
    }
}

fn fields(layout: &RecordLayout, record: &TrialRecord) -> BTreeMap<String, String> {
    layout.named_fields(record)
}

#[test]
fn rows_round_trip_with_n_a_for_what_a_trial_lacks() {
    for protocol in [
        protocols::miencap().unwrap(),
        example("style-uncanny.toml"),
        example("display-intensity.toml"),
    ] {
        let layout = RecordLayout::new(&protocol);
        let schedule = protocols::schedule(&protocol, protocol.randomization.seed, 0).unwrap();
        for trial in 0..schedule.trials.len() {
            let record = row(&protocol, 0, trial);
            let line = layout.to_csv_line(&record).unwrap();
            let text = format!("{}\n{line}\n", layout.csv_header());
            let mut reader = csv::Reader::from_reader(text.as_bytes());
            let back = layout
                .parse(&reader.records().next().unwrap().unwrap())
                .unwrap();
            assert_eq!(back, record, "{}: {line}", protocol.study.id);
        }
    }
    // A human trial of the reference study has no character or method: n/a.
    let protocol = protocols::miencap().unwrap();
    let layout = RecordLayout::new(&protocol);
    let schedule = protocols::schedule(&protocol, protocol.randomization.seed, 0).unwrap();
    let human = schedule
        .trials
        .iter()
        .position(|t| t.kind == "human")
        .unwrap();
    let values = fields(&layout, &row(&protocol, 0, human));
    assert_eq!(values["character"], "n/a");
    assert_eq!(values["character_role"], "n/a");
    assert_eq!(values["method"], "n/a");
    assert_eq!(values["response_emotion"], "neutral");
    // An answer without its time (or the reverse) is refused on reading, never half-read.
    let line = layout.to_csv_line(&row(&protocol, 0, 0)).unwrap();
    let text = format!(
        "{}\n{}\n",
        layout.csv_header(),
        line.replacen(",2.25,", ",n/a,", 1)
    );
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    let error = layout
        .parse(&reader.records().next().unwrap().unwrap())
        .unwrap_err();
    assert!(error.contains("answer without a response time"), "{error}");
    assert_eq!(
        values["target_emotion"],
        schedule.trials[human].levels["emotion"]
    );
}

#[test]
fn correctness_is_scored_against_the_protocols_correct_factor() {
    let protocol = example("style-uncanny.toml");
    let layout = RecordLayout::new(&protocol);
    let mut record = row(&protocol, 0, 0);
    let target = record.levels["animation"].clone();
    record.responses[0] = Some(Response {
        value: ResponseValue::Option(target.clone()),
        rt_s: 1.0,
    });
    assert_eq!(fields(&layout, &record)["technique_correct"], "1");
    let other = if target == "captured" {
        "keyframed"
    } else {
        "captured"
    };
    record.responses[0] = Some(Response {
        value: ResponseValue::Option(other.into()),
        rt_s: 1.0,
    });
    assert_eq!(fields(&layout, &record)["technique_correct"], "0");
    // An optional question left unanswered is n/a, its time too.
    record.responses[0] = None;
    let values = fields(&layout, &record);
    assert_eq!(
        (
            values["technique"].as_str(),
            values["technique_correct"].as_str(),
            values["rt_technique_s"].as_str()
        ),
        ("n/a", "n/a", "n/a")
    );
}

#[test]
fn the_sidecar_describes_every_column_from_the_protocol() {
    for protocol in [
        protocols::miencap().unwrap(),
        example("style-uncanny.toml"),
        example("display-intensity.toml"),
    ] {
        let layout = RecordLayout::new(&protocol);
        let sidecar = sidecar(&protocol);
        for column in layout.columns() {
            assert!(sidecar[column]["Description"].is_string(), "{column}");
        }
        assert_eq!(sidecar.as_object().unwrap().len(), layout.columns().len());
    }
    let reference = sidecar(&protocols::miencap().unwrap());
    assert_eq!(reference["response_emotion"]["Levels"]["other"], "Other");
    assert_eq!(reference["condition"]["Levels"]["video"], "Video");
    assert_eq!(reference["target_emotion"]["Levels"]["fear"], "Fear");
    assert_eq!(reference["rating_appeal"]["Anchors"]["7"], "Extremely");
    let uncanny = sidecar(&example("style-uncanny.toml"));
    assert_eq!(uncanny["eerie"]["MaxValue"], 100.0);
    assert_eq!(uncanny["rt_eeriness_s"]["Units"], "s");
    assert_eq!(
        uncanny["animation_source"]["Levels"]["captured"],
        "Performance capture"
    );
    let display = sidecar(&example("display-intensity.toml"));
    assert_eq!(display["condition"]["Levels"]["headset"], "VR-Brille");
    assert_eq!(display["intensity"]["MinValue"], 1);
}

/// The reference protocol as it was written in format 1 still loads, with the same design
/// and the same participant orders and the same results columns.
#[test]
fn a_format_1_protocol_still_loads_with_the_same_schedules() {
    let old = load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/miencap-format1.toml"))
        .unwrap();
    let new = protocols::miencap().unwrap();
    assert_eq!(old.format_version, 1);
    assert_eq!(new.format_version, 2);
    for participant in 0..4 {
        let (mut a, mut b) = (
            protocols::schedule(&old, 20240501, participant).unwrap(),
            protocols::schedule(&new, 20240501, participant).unwrap(),
        );
        a.protocol_sha256.clear();
        b.protocol_sha256.clear();
        assert_eq!(a, b);
    }
    // Its sessions' columns, so a format 1 session in progress still resumes.
    assert_eq!(
        RecordLayout::new(&old).csv_header(),
        RecordLayout::new(&new).csv_header()
    );
    assert!(!old.simulation.declared);
}

#[test]
fn the_reference_simulation_spec_is_the_planted_effects() {
    let spec = protocols::miencap().unwrap().simulation;
    assert!(spec.declared);
    assert_eq!(spec.measures.len(), 3);
    assert_eq!(spec.measures[0].mean, Some(0.75));
    assert_eq!(spec.measures[0].effects[0].cell["method"], "blendshape");
    assert_eq!(spec.measures[0].confusions["fear"], "surprise");
    assert_eq!(spec.measures[2].answer_s, 1.7);
}

#[test]
fn shuffled_options_are_seeded_per_participant_and_recorded() {
    let protocol = example("style-uncanny.toml");
    let orders: Vec<Vec<String>> = (0..12)
        .map(|p| protocols::schedule(&protocol, 11, p).unwrap().option_orders["technique"].clone())
        .collect();
    assert_eq!(
        orders[3],
        protocols::schedule(&protocol, 11, 3).unwrap().option_orders["technique"]
    );
    assert!(
        orders.iter().any(|o| o[0] == "keyframed") && orders.iter().any(|o| o[0] == "captured")
    );
    // A protocol without shuffled questions records none (its session files are unchanged).
    let reference = protocols::schedule(&protocols::miencap().unwrap(), 1, 0).unwrap();
    assert!(reference.option_orders.is_empty());
    assert!(
        !serde_json::to_string(&reference)
            .unwrap()
            .contains("option_orders")
    );
}
