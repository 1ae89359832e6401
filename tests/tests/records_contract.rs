//! The contract between the tools: a schedule becomes results rows that any CSV reader parses
//! back into the same records, with the protocol's design on every row.
#![allow(clippy::unwrap_used)] // Test helpers: a failed unwrap is a failed test.

use protocols::record::{RecordLayout, Response, ResponseValue, TrialRecord, TrialStatus};

#[test]
fn a_whole_session_of_rows_round_trips_through_csv() {
    let protocol = protocols::miencap().unwrap();
    let layout = RecordLayout::new(&protocol);
    let schedule = protocols::schedule(&protocol, 5, 3).unwrap();
    let answer = |value, rt_s| Some(Response { value, rt_s });
    let rows: Vec<TrialRecord> = schedule
        .trials
        .iter()
        .map(|t| TrialRecord {
            study_id: schedule.study_id.clone(),
            app_version: "test".into(),
            protocol_sha256: schedule.protocol_sha256.clone(),
            participant_id: "P04".into(),
            session_id: "1".into(),
            condition: Some(schedule.condition.clone()),
            seed: schedule.study_seed,
            is_practice: t.is_practice,
            trial_index: t.trial_index,
            trial_number: t.trial_number,
            stimulus_set: t.stimulus_set.clone(),
            stimulus_kind: t.kind.clone(),
            stimulus_id: t.stimulus_id.clone(),
            stim_file: t.stim_file.clone(),
            stim_sha256: "0".repeat(64),
            levels: t.levels.clone(),
            responses: vec![
                answer(ResponseValue::Option("other".into()), 1.0),
                answer(ResponseValue::Point(4), 2.0),
                answer(ResponseValue::Point(4), 3.0),
            ],
            stim_onset_s: Some(0.5),
            frames_expected: 1,
            frames_presented: Some(1),
            trial_start_utc: "2026-12-14T00:00:00Z".into(),
            status: TrialStatus::Completed,
        })
        .collect();
    let mut text = layout.csv_header();
    text.push('\n');
    for row in &rows {
        text += &layout.to_csv_line(row).unwrap();
        text.push('\n');
    }
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    assert_eq!(
        reader.headers().unwrap().iter().collect::<Vec<_>>(),
        layout.columns()
    );
    let back: Vec<TrialRecord> = reader
        .records()
        .map(|r| layout.parse(&r.unwrap()).unwrap())
        .collect();
    assert_eq!(back, rows);
    let character = layout
        .columns()
        .iter()
        .position(|c| c == "character")
        .unwrap();
    let no_character = text
        .lines()
        .skip(1)
        .filter(|line| line.split(',').nth(character) == Some("n/a"))
        .count();
    assert_eq!(no_character, 7, "the 7 human trials have no character");
}
