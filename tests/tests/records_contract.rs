//! The contract between the tools: a schedule becomes results rows that any CSV reader parses
//! back into the same records, with the protocol's design on every row.
#![allow(clippy::unwrap_used)] // Test helpers: a failed unwrap is a failed test.

use protocols::record::{COLUMNS, TrialRecord, TrialStatus, csv_header};

#[test]
fn a_whole_session_of_rows_round_trips_through_csv() {
    let protocol = protocols::miencap().unwrap();
    let schedule = protocols::schedule(&protocol, 5, 3).unwrap();
    let character = protocol.character_factor().unwrap();
    let rows: Vec<TrialRecord> = schedule
        .trials
        .iter()
        .map(|t| TrialRecord {
            study_id: schedule.study_id.clone(),
            app_version: "test".into(),
            protocol_sha256: schedule.protocol_sha256.clone(),
            participant_id: "P04".into(),
            session_id: "1".into(),
            condition: schedule.condition.clone(),
            seed: schedule.study_seed,
            is_practice: t.is_practice,
            trial_index: t.trial_index,
            trial_number: t.trial_number,
            stimulus_set: t.stimulus_set.clone(),
            stimulus_kind: t.kind.clone(),
            stimulus_id: t.stimulus_id.clone(),
            stim_file: t.stim_file.clone(),
            stim_sha256: "0".repeat(64),
            character: t.levels.get("character").cloned(),
            character_role: t
                .levels
                .get("character")
                .and_then(|c| character.role_of(c))
                .map(|r| r.as_str().to_owned()),
            method: t.levels.get("method").cloned(),
            target_emotion: t.levels.get("emotion").cloned(),
            response_emotion: Some("other".into()),
            correct: Some(0),
            rating_intensity: Some(4),
            rating_appeal: Some(4),
            rt_choice_s: Some(1.0),
            rt_intensity_s: Some(2.0),
            rt_appeal_s: Some(3.0),
            stim_onset_s: Some(0.5),
            frames_expected: 1,
            frames_presented: Some(1),
            trial_start_utc: "2026-12-14T00:00:00Z".into(),
            status: TrialStatus::Completed,
        })
        .collect();
    let mut text = csv_header();
    text.push('\n');
    for row in &rows {
        text += &row.to_csv_line().unwrap();
        text.push('\n');
    }
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    assert_eq!(
        reader.headers().unwrap().iter().collect::<Vec<_>>(),
        COLUMNS
    );
    let back: Vec<TrialRecord> = reader.deserialize().collect::<Result<_, _>>().unwrap();
    assert_eq!(back, rows);
    assert_eq!(
        back.iter().filter(|r| r.character.is_none()).count(),
        7,
        "the 7 human trials have no character"
    );
}
