//! Sequential pairs, driven by events on a manual clock: the first member (its image for
//! `stimulus_ms`) under "A", the gap's blank, then the second under "B" — the trial's onset,
//! where answers start — and the row's onset difference is the first member's time plus the
//! gap; the simulator collects such sessions too.
#![allow(clippy::unwrap_used)] // Test code: a failed unwrap is a failed test.

use std::path::{Path, PathBuf};

use protocols::record::ResponseValue;
use study_app::runner::clock::ManualClock;
use study_app::runner::{Event, Picture, Runner, StimulusArea};
use study_app::session::Screen;
use study_app::storage::{self, SessionFile, Store};

const PROTOCOL: &str = r#"
format_version = 2
[study]
id = "sequential-pairs"
version = "0.1.0"
[[factors]]
name = "method"
levels = ["ours", "theirs", "other"]
[[stimulus_sets]]
id = "faces"
kind = "character"
cross = ["method"]
stimulus_id = "{method}"
files = { default = "images/{stimulus_id}.png" }
pairs = { compare = "method", against = "ours", layout = "sequential", gap_ms = 200 }
[main]
sets = ["faces"]
[[questions]]
id = "better"
kind = "preference"
prompt = "Which was more natural?"
[timeline]
stimulus_ms = 300
[texts]
consent = "You will compare faces."
[randomization]
order = "fixed"
"#;

fn protocol() -> protocols::Protocol {
    protocols::parse_bytes(Path::new("sequential.toml"), PROTOCOL.as_bytes()).unwrap()
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mien-sequential-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn epoch() -> time::OffsetDateTime {
    time::Date::from_calendar_date(2026, time::Month::December, 21)
        .unwrap()
        .midnight()
        .assume_utc()
}

fn open(protocol: &protocols::Protocol, results: &Path) -> Runner<Store, ManualClock> {
    let file = SessionFile {
        study_id: protocol.study.id.clone(),
        protocol_sha256: protocol.sha256.clone(),
        app_version: study_app::APP_VERSION.into(),
        participant_id: "Q01".into(),
        session_id: "1".into(),
        created_utc: "2026-12-21T00:00:00Z".into(),
        condition_override: None,
        pilot: false,
        schedule: protocols::schedule(protocol, 1, 0).unwrap(),
        consent: None,
        display: None,
    };
    let store = storage::open_with(results, protocol, file, false).unwrap();
    let session = study_app::launch::session_for(protocol, &store, Default::default()).unwrap();
    Runner::new(session, store, ManualClock::new(epoch()))
}

fn at(runner: &mut Runner<Store, ManualClock>, t: f64, event: Event) {
    runner.clock_mut().set(t);
    let _ = runner.handle(event);
}

#[test]
fn a_sequential_pair_shows_a_then_the_gap_then_b_and_answers_start_with_b() {
    let protocol = protocol();
    let labels: Vec<String> = match &protocol.questions[0].kind {
        protocols::model::QuestionKind::Choice { options, .. } => {
            options.iter().map(|o| o.label.clone()).collect()
        }
        _ => unreachable!(),
    };
    assert_eq!(labels, ["A", "B"], "sequential places are labelled A and B");
    let results = temp("runner");
    let mut runner = open(&protocol, &results);
    at(&mut runner, 0.0, Event::Continue); // consent
    at(&mut runner, 1.0, Event::Continue); // instructions
    for (k, start) in [10.0, 20.0].into_iter().enumerate() {
        assert_eq!(runner.session().screen(), &Screen::Trial { index: k });
        at(&mut runner, start, Event::Tick);
        // The first member, alone, from its own onset; no answer yet.
        assert_eq!(
            runner.stimulus_area(),
            &StimulusArea::Stimuli(vec![Picture::Image {
                trial: k,
                member: 0
            }])
        );
        assert_eq!(runner.session().onset_s(), None);
        let value = ResponseValue::Option("a".into());
        let early = runner.handle(Event::Answer {
            question: 0,
            value: value.clone(),
        });
        assert!(early.is_err(), "answers wait for the second member");
        assert_eq!(runner.sequential_due_s(), Some(start + 0.3));
        at(&mut runner, start + 0.3, Event::Tick);
        assert_eq!(runner.stimulus_area(), &StimulusArea::Empty, "the gap");
        assert_eq!(runner.sequential_due_s(), Some(start + 0.5));
        at(&mut runner, start + 0.5, Event::Tick);
        assert_eq!(
            runner.stimulus_area(),
            &StimulusArea::Stimuli(vec![Picture::Image {
                trial: k,
                member: 1
            }])
        );
        assert_eq!(runner.session().onset_s(), Some(start + 0.5));
        at(
            &mut runner,
            start + 1.5,
            Event::Answer { question: 0, value },
        );
        at(&mut runner, start + 2.0, Event::Continue);
    }
    assert_eq!(runner.session().screen(), &Screen::End);
    let csv = results.join("sequential-pairs/sub-Q01/sub-Q01_ses-1_trials.csv");
    let rows = protocols::record::rows_by_column(&std::fs::read_to_string(csv).unwrap()).unwrap();
    for row in &rows {
        assert_eq!(row["pair_layout"], "sequential");
        let difference: f64 = row["pair_onset_difference_ms"].parse().unwrap();
        assert!((difference - 500.0).abs() < 1e-6, "{difference}");
        let rt: f64 = row["rt_better_s"].parse().unwrap();
        assert!((rt - 1.0).abs() < 1e-9, "from the second onset: {rt}");
    }
    std::fs::remove_dir_all(&results).unwrap();
}

#[test]
fn sequential_pairs_are_simulated_and_checked_at_load() {
    let protocol = protocol();
    let results = temp("simulate");
    study_app::simulate::simulate(&protocol, &results, 2, 3, std::time::Duration::ZERO, None)
        .unwrap();
    let csv = results.join("sequential-pairs/sub-S01/sub-S01_ses-1_trials.csv");
    let rows = protocols::record::rows_by_column(&std::fs::read_to_string(csv).unwrap()).unwrap();
    assert_eq!(rows.len(), 2);
    for row in &rows {
        let difference: f64 = row["pair_onset_difference_ms"].parse().unwrap();
        assert!((difference - 500.0).abs() < 1e-6, "{difference}");
    }
    std::fs::remove_dir_all(&results).unwrap();
    // Images need a duration of their own; clips cannot loop.
    let without = PROTOCOL.replace("[timeline]\nstimulus_ms = 300\n", "");
    let error = protocols::parse_bytes(Path::new("p.toml"), without.as_bytes()).unwrap_err();
    assert!(
        error.to_string().contains("set [timeline] stimulus_ms"),
        "{error}"
    );
    let looping = PROTOCOL
        .replace("images/{stimulus_id}.png", "clips/{stimulus_id}.mp4")
        .replace("stimulus_ms = 300", "clip = \"loop\"");
    let error = protocols::parse_bytes(Path::new("p.toml"), looping.as_bytes()).unwrap_err();
    assert!(error.to_string().contains("so they cannot loop"), "{error}");
}
