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
            pair: None,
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

/// What study-app writes, the report reads as it was meant: for the reference and every
/// example protocol, each simulated row read by `analysis report`'s reader holds the levels,
/// condition, answers, scores and first response time the session recorded.
#[test]
fn the_report_reads_what_the_session_wrote_for_every_example() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../protocols/examples");
    let mut protocols = vec![protocols::miencap().unwrap()];
    for name in [
        "style-uncanny",
        "display-intensity",
        "zh-expression",
        "catch-trials",
    ] {
        protocols.push(protocols::load(&root.join(format!("{name}.toml"))).unwrap());
    }
    for protocol in &protocols {
        let dir = std::env::temp_dir().join(format!(
            "mien-contract-{}-{}",
            protocol.study.id,
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&dir);
        study_app::simulate::simulate(protocol, &dir, 3, 11, std::time::Duration::ZERO, None)
            .unwrap();
        let files = analysis::report::trials::find_trial_files(
            std::slice::from_ref(&dir),
            &analysis::input::ReadOptions::default(),
        )
        .unwrap();
        assert_eq!(files.len(), 3);
        let trials = analysis::report::trials::read_trials(
            &files,
            protocol,
            &analysis::report::trials::Mapping::default(),
        )
        .unwrap();
        assert_eq!(
            trials.protocol_sha256.as_deref(),
            Some(protocol.sha256.as_str())
        );
        let trials = trials.trials;
        let layout = RecordLayout::new(protocol);
        let mut records = Vec::new();
        for file in &files {
            let mut reader = csv::Reader::from_path(file).unwrap();
            records.extend(reader.records().map(|r| layout.parse(&r.unwrap()).unwrap()));
        }
        assert_eq!(trials.len(), records.len(), "{}", protocol.study.id);
        for (t, r) in trials.iter().zip(&records) {
            let what = format!("{} {}", protocol.study.id, t.place());
            assert_eq!(t.participant, r.participant_id, "{what}");
            assert_eq!(t.group, r.condition, "{what}");
            assert_eq!(t.is_practice, r.is_practice, "{what}");
            assert_eq!(t.stimulus_set, r.stimulus_set, "{what}");
            assert_eq!(
                t.stimulus_id.as_deref(),
                Some(r.stimulus_id.as_str()),
                "{what}"
            );
            assert_eq!(t.levels, r.levels, "{what}");
            for (q, response) in r.responses.iter().enumerate() {
                let written = response.as_ref().map(|x| x.value.to_string());
                assert_eq!(t.answers[q], written, "{what} question {q}");
                let number = match response.as_ref().map(|x| &x.value) {
                    Some(ResponseValue::Point(p)) => Some(*p as f64),
                    Some(ResponseValue::Position(p)) => Some(*p),
                    _ => None,
                };
                assert_eq!(t.values[q], number, "{what} question {q}");
                if protocol.questions[q].correct_factor().is_some() {
                    assert_eq!(
                        t.correct[q],
                        layout.correct(q, r).map(f64::from),
                        "{what} question {q}"
                    );
                }
            }
            let first = r
                .responses
                .iter()
                .flatten()
                .map(|x| x.rt_s)
                .min_by(f64::total_cmp);
            assert_eq!(t.first_rt_s, first, "{what}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
