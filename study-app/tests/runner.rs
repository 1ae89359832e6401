//! The session runner driven by events alone — no window, as a front end drives it: consent,
//! a questionnaire, the practice and the screen after it, a pause, a break, a timed-out trial
//! and a resume after a crash. The rows are the session's, in order, each stored once.
#![allow(clippy::unwrap_used)] // Test helpers: a failed unwrap is a failed test.

use std::path::{Path, PathBuf};

use protocols::questionnaire::Entry;
use protocols::record::ResponseValue;
use study_app::runner::clock::ManualClock;
use study_app::runner::{Event, Picture, Refusal, Runner, StimulusArea};
use study_app::session::Screen;
use study_app::storage::{self, SessionFile, Store};

/// Two styles, a practice trial, four main trials with a break after two, a 4-second response
/// window after a 0.5 s interval and a 0.3 s fixation, one questionnaire before the trials.
const PROTOCOL: &str = r#"
format_version = 2

[study]
id = "runner-events"
version = "0.1.0"
title = "The runner, driven by events"
description = "Two styles rated for naturalness."

[[factors]]
name = "style"
levels = ["real", "toon"]

[[stimulus_sets]]
id = "practice"
kind = "character"
fixed = { style = "real" }
stimulus_id = "practice_{style}"
files = { default = "images/{stimulus_id}.png" }

[[stimulus_sets]]
id = "faces"
kind = "character"
cross = ["style"]
stimulus_id = "{style}"
files = { default = "images/{stimulus_id}.png" }

[practice]
sets = ["practice"]
expected_trials = 1

[main]
sets = ["faces"]
repeat = 2
expected_trials = 4

[[questions]]
id = "naturalness"
kind = "scale"
prompt = "How natural was it?"
min = 1
max = 5
min_label = "Not at all"
max_label = "Very"

[[questionnaires]]
id = "about"
when = "before"
title = "About you"
fields = [{ id = "age", kind = "number", prompt = "Your age", min = 18, max = 99, integer = true }]

[breaks]
every = 2
message = "Take a short break."

[timeline]
iti_ms = 500
fixation_ms = 300
timeout_ms = 4000

[texts]
consent = "You will rate faces."
instructions = ["Rate each face.", "Enter continues."]
after_practice = "The practice is over."

[randomization]
seed = 5
order = "shuffle"
"#;

fn protocol() -> protocols::Protocol {
    protocols::parse_bytes(Path::new("runner-events.toml"), PROTOCOL.as_bytes()).unwrap()
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mien-runner-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn epoch() -> time::OffsetDateTime {
    time::Date::from_calendar_date(2026, time::Month::December, 21)
        .unwrap()
        .with_hms(9, 0, 0)
        .unwrap()
        .assume_utc()
}

/// Opens (or resumes) participant R01's session, as the lab's start does.
fn open(
    protocol: &protocols::Protocol,
    results: &Path,
    take_over: bool,
) -> Runner<Store, ManualClock> {
    let file = SessionFile {
        study_id: protocol.study.id.clone(),
        protocol_sha256: protocol.sha256.clone(),
        app_version: study_app::APP_VERSION.into(),
        participant_id: "R01".into(),
        session_id: "1".into(),
        created_utc: "2026-12-21T09:00:00Z".into(),
        condition_override: None,
        pilot: false,
        schedule: protocols::schedule(protocol, 5, 0).unwrap(),
        consent: None,
        display: None,
    };
    let store = storage::open_with(results, protocol, file, take_over).unwrap();
    let session = study_app::launch::session_for(protocol, &store, Default::default()).unwrap();
    Runner::new(session, store, ManualClock::new(epoch()))
}

/// Sets the clock to `t` and handles `event`.
fn at(runner: &mut Runner<Store, ManualClock>, t: f64, event: Event) -> Result<(), Refusal> {
    runner.clock_mut().set(t);
    runner.handle(event)
}

/// From a trial's first tick at `t` to its stimulus: the interval, the fixation, the onset.
/// Returns the onset.
fn to_onset(runner: &mut Runner<Store, ManualClock>, t: f64, after_trial: bool) -> f64 {
    at(runner, t, Event::Tick).unwrap();
    let due = runner.session().stimulus_due_s().unwrap();
    let expected = if after_trial { 0.8 } else { 0.3 };
    assert!((due - t - expected).abs() < 1e-9, "due {due} after {t}");
    if after_trial {
        assert_eq!(runner.stimulus_area(), &StimulusArea::Empty, "the interval");
    }
    at(runner, due - 0.1, Event::Tick).unwrap();
    assert_eq!(runner.stimulus_area(), &StimulusArea::Fixation);
    assert_eq!(runner.session().onset_s(), None);
    // No answer before the stimulus.
    assert!(at(runner, due - 0.05, Event::Key("3".into())).is_ok());
    assert!(runner.session().answers()[0].is_none());
    at(runner, due, Event::Tick).unwrap();
    let Screen::Trial { index } = *runner.session().screen() else {
        panic!("not on a trial: {:?}", runner.session().screen());
    };
    assert_eq!(
        runner.stimulus_area(),
        &StimulusArea::Stimuli(vec![Picture::Image {
            trial: index,
            member: 0
        }])
    );
    runner.session().onset_s().unwrap()
}

/// A lock as a study-app killed on this computer leaves it: its process is gone.
fn leave_stale_lock(results: &Path) {
    let mut child = std::process::Command::new("true").spawn().unwrap();
    let pid = child.id();
    child.wait().unwrap();
    let lock = results.join("runner-events/sub-R01/sub-R01_ses-1.lock");
    let holder = storage::LockInfo {
        pid,
        ..storage::LockInfo::current()
    };
    std::fs::write(&lock, serde_json::to_string(&holder).unwrap()).unwrap();
}

#[test]
fn a_session_runs_on_events_alone_and_resumes_after_a_crash() {
    let protocol = protocol();
    let results = temp("events");
    let mut runner = open(&protocol, &results, false);
    let dir = results.join("runner-events/sub-R01");

    // Consent: stored in the session file before anything else happens.
    assert_eq!(runner.session().screen(), &Screen::Consent);
    at(&mut runner, 1.0, Event::Continue).unwrap();
    let session_file: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("sub-R01_ses-1_session.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(session_file["consent"]["given_utc"], "2026-12-21T09:00:01Z");

    // The questionnaire: refused with the problem by field, then stored.
    assert_eq!(
        runner.session().screen(),
        &Screen::Questionnaire { index: 0 }
    );
    let refused = at(
        &mut runner,
        5.0,
        Event::Questionnaire(vec![Entry::Text("12".into())]),
    );
    assert!(
        matches!(refused, Err(Refusal::Questionnaire(ref p)) if p.len() == 1 && p[0].0 == 0),
        "{refused:?}"
    );
    assert_eq!(runner.questionnaire_feedback().0.len(), 1);
    at(
        &mut runner,
        8.0,
        Event::Questionnaire(vec![Entry::Text("34".into())]),
    )
    .unwrap();
    assert!(runner.questionnaire_feedback().0.is_empty());
    assert_eq!(runner.session().screen(), &Screen::Instructions);

    // Two instruction pages; Enter on a page is ignored until it has shown 0.5 s.
    at(&mut runner, 9.0, Event::Tick).unwrap();
    at(&mut runner, 9.2, Event::Key("enter".into())).unwrap();
    assert_eq!(runner.session().instruction_page(), 0);
    at(&mut runner, 9.6, Event::Key("enter".into())).unwrap();
    assert_eq!(runner.session().instruction_page(), 1);
    at(&mut runner, 10.0, Event::Continue).unwrap();

    // The practice trial: fixation (no interval before the first trial), then the stimulus.
    assert_eq!(runner.session().screen(), &Screen::Trial { index: 0 });
    let onset = to_onset(&mut runner, 10.0, false);
    at(&mut runner, onset + 1.25, Event::Key("4".into())).unwrap();
    at(&mut runner, onset + 1.5, Event::Key("enter".into())).unwrap();
    assert_eq!(
        runner.session().screen(),
        &Screen::AfterPractice { next: 1 }
    );
    at(&mut runner, 20.0, Event::Continue).unwrap();

    // Main trial 1, with a pause of 10 s: the response window (4 s) is extended by it.
    let onset = to_onset(&mut runner, 20.0, true);
    at(&mut runner, onset + 1.0, Event::Key("escape".into())).unwrap();
    assert!(runner.session().pause_requested());
    assert_eq!(
        at(&mut runner, onset + 2.0, Event::Continue),
        Err(Refusal::Paused)
    );
    at(&mut runner, onset + 11.0, Event::Resume).unwrap();
    at(
        &mut runner,
        onset + 12.0,
        Event::Answer {
            question: 0,
            value: ResponseValue::Point(2),
        },
    )
    .unwrap();
    at(&mut runner, onset + 12.5, Event::Continue).unwrap();

    // Main trial 2 times out unanswered; the break follows the second main trial.
    let onset = to_onset(&mut runner, 40.0, true);
    at(&mut runner, onset + 3.9, Event::Tick).unwrap();
    assert!(matches!(
        runner.session().screen(),
        Screen::Trial { index: 2 }
    ));
    at(&mut runner, onset + 4.0, Event::Tick).unwrap();
    assert_eq!(
        runner.session().screen(),
        &Screen::Break {
            after_main: 2,
            next: 3
        }
    );
    at(&mut runner, 60.0, Event::Continue).unwrap();

    // Main trial 3 is answered, then the computer crashes before Continue: the process is gone
    // (nothing dropped, nothing cleaned up) and its lock stays behind.
    let onset = to_onset(&mut runner, 61.0, true);
    at(&mut runner, onset + 1.0, Event::Key("5".into())).unwrap();
    std::mem::forget(runner);
    leave_stale_lock(&results);
    assert_eq!(
        storage::recorded_rows(&results, "runner-events", "R01", "1"),
        Some(3)
    );

    // The resumed session starts at trial 3 again, without consent or questionnaire.
    let mut runner = open(&protocol, &results, true);
    assert_eq!(runner.session().screen(), &Screen::Trial { index: 3 });
    let onset = to_onset(&mut runner, 0.0, false);
    at(&mut runner, onset + 0.75, Event::Key("1".into())).unwrap();
    at(&mut runner, onset + 1.0, Event::Key("enter".into())).unwrap();
    let onset = to_onset(&mut runner, 10.0, true);
    at(
        &mut runner,
        onset + 2.0,
        Event::Answer {
            question: 0,
            value: ResponseValue::Point(3),
        },
    )
    .unwrap();
    at(&mut runner, onset + 2.5, Event::Continue).unwrap();
    assert_eq!(runner.session().screen(), &Screen::End);
    assert_eq!(at(&mut runner, 30.0, Event::Continue), Err(Refusal::NotNow));
    drop(runner);

    // Every trial once, in the schedule's order, with what was answered and when.
    let schedule = protocols::schedule(&protocol, 5, 0).unwrap();
    let mut reader = csv::Reader::from_path(dir.join("sub-R01_ses-1_trials.csv")).unwrap();
    let header = reader.headers().unwrap().clone();
    let rows: Vec<std::collections::BTreeMap<String, String>> = reader
        .records()
        .map(|r| {
            header
                .iter()
                .zip(r.unwrap().iter())
                .map(|(h, v)| (h.to_owned(), v.to_owned()))
                .collect()
        })
        .collect();
    let column = |name: &str| rows.iter().map(|r| r[name].as_str()).collect::<Vec<_>>();
    assert_eq!(column("trial_index"), ["0", "1", "2", "3", "4"]);
    assert_eq!(
        column("stimulus_id"),
        schedule
            .trials
            .iter()
            .map(|t| t.stimulus_id.as_str())
            .collect::<Vec<_>>()
    );
    assert_eq!(
        column("is_practice"),
        ["true", "false", "false", "false", "false"]
    );
    assert_eq!(column("naturalness"), ["4", "2", "n/a", "1", "3"]);
    let rts = column("rt_naturalness_s");
    assert_eq!(rts[2], "n/a");
    for (rt, expected) in rts.iter().zip([1.25, 12.0, f64::NAN, 0.75, 2.0]) {
        if !expected.is_nan() {
            let rt: f64 = rt.parse().unwrap();
            assert!((rt - expected).abs() < 1e-9, "{rts:?}");
        }
    }
    assert_eq!(
        column("status"),
        [
            "completed",
            "completed",
            "timed_out",
            "completed",
            "completed"
        ]
    );
    let questionnaire =
        std::fs::read_to_string(dir.join("sub-R01_ses-1_questionnaire.csv")).unwrap();
    assert_eq!(questionnaire.lines().count(), 2, "{questionnaire}");
    assert!(
        questionnaire.lines().nth(1).unwrap().contains(",34"),
        "{questionnaire}"
    );
    assert!(
        !dir.join("sub-R01_ses-1.lock").exists(),
        "the lock goes with the runner"
    );
    std::fs::remove_dir_all(&results).unwrap();
}
