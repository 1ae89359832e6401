//! The session state machine and write-through storage, without a window.
#![allow(clippy::unwrap_used)] // Test helpers: a failed unwrap is a failed test.

use std::path::PathBuf;

use protocols::record::{RecordLayout, ResponseValue};
use study_app::session::{
    KeyOutcome, Screen, Session, SessionError, SessionInfo, Tick, TrialPhase,
};
use study_app::storage::{self, SessionFile, StorageError};

fn protocol() -> protocols::Protocol {
    protocols::miencap().unwrap()
}

fn info() -> SessionInfo {
    SessionInfo {
        app_version: "test".into(),
        participant_id: "P01".into(),
        session_id: "1".into(),
    }
}

fn session_file(participant: &str) -> SessionFile {
    let protocol = protocol();
    SessionFile {
        study_id: "miencap".into(),
        protocol_sha256: protocol.sha256.clone(),
        app_version: "test".into(),
        participant_id: participant.into(),
        session_id: "1".into(),
        created_utc: "2026-12-14T00:00:00Z".into(),
        condition_override: None,
        pilot: false,
        schedule: protocols::schedule(&protocol, 3, 0).unwrap(),
        consent: None,
        display: None,
    }
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mien-app-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// A session of participant 1 (seed 3), resumed at its first main trial.
fn at_first_main_trial(protocol: &protocols::Protocol) -> Session {
    Session::new(
        protocol,
        protocols::schedule(protocol, 3, 0).unwrap(),
        info(),
        1,
    )
}

fn answer_all(s: &mut Session, t: f64) {
    s.answer(0, ResponseValue::Option("anger".into()), t + 1.0)
        .unwrap();
    s.answer(1, ResponseValue::Point(5), t + 2.0).unwrap();
    s.answer(2, ResponseValue::Point(3), t + 3.0).unwrap();
}

#[test]
fn the_flow_is_consent_instructions_practice_then_trials() {
    let protocol = protocol();
    let mut s = Session::new(
        &protocol,
        protocols::schedule(&protocol, 3, 0).unwrap(),
        info(),
        0,
    );
    assert_eq!(s.screen(), &Screen::Consent);
    s.begin(); // Not before consent.
    assert_eq!(s.screen(), &Screen::Consent);
    s.accept_consent();
    s.begin();
    assert_eq!(s.screen(), &Screen::Trial { index: 0 });
    assert!(s.current_trial().unwrap().is_practice);
}

#[test]
fn continue_needs_all_three_answers_which_can_change_until_then() {
    let protocol = protocol();
    let mut s = at_first_main_trial(&protocol);
    assert_eq!(
        s.answer(1, ResponseValue::Point(3), 1.0),
        Err(SessionError::NoOnset)
    );
    s.stimulus_onset(10.0, "2026-12-14T10:00:00Z").unwrap();
    s.answer(0, ResponseValue::Option("fear".into()), 11.0)
        .unwrap();
    s.answer(1, ResponseValue::Point(2), 12.0).unwrap();
    assert!(!s.can_continue());
    assert_eq!(
        s.finish_trial(),
        Err(SessionError::Unanswered("appeal".into()))
    );
    assert_eq!(
        s.answer(2, ResponseValue::Point(8), 12.5),
        Err(SessionError::InvalidAnswer {
            question: "appeal".into(),
            answer: "8".into()
        })
    );
    assert_eq!(
        s.answer(0, ResponseValue::Option("joy".into()), 12.5),
        Err(SessionError::InvalidAnswer {
            question: "expression".into(),
            answer: "joy".into()
        })
    );
    assert!(matches!(
        s.answer(1, ResponseValue::Option("fear".into()), 12.5),
        Err(SessionError::InvalidAnswer { .. })
    ));
    s.answer(2, ResponseValue::Point(6), 13.0).unwrap();
    s.answer(0, ResponseValue::Option("surprise".into()), 14.5)
        .unwrap(); // changed
    assert!(s.can_continue());
    let record = s.finish_trial().unwrap();
    let row = RecordLayout::new(&protocol).named_fields(&record);
    assert_eq!(row["response_emotion"], "surprise");
    assert_eq!(
        row["rt_choice_s"], "4.5",
        "time of the last choice, from onset"
    );
    assert_eq!(row["rt_intensity_s"], "2");
    assert_eq!(row["trial_index"], "1");
    let correct = if row["target_emotion"] == "surprise" {
        "1"
    } else {
        "0"
    };
    assert_eq!(row["correct"], correct);
    // Nothing advances until the record is stored.
    assert_eq!(s.screen(), &Screen::Trial { index: 1 });
    s.stored();
    assert_eq!(s.screen(), &Screen::Trial { index: 2 });
    assert!(s.answers().iter().all(Option::is_none));
}

/// Keys are session events: digits answer the first unanswered question that takes them,
/// Enter continues only when every required question is answered, Escape pauses.
#[test]
fn keys_answer_in_order_and_enter_continues_only_when_done() {
    let protocol = protocol();
    let mut s = at_first_main_trial(&protocol);
    s.stimulus_onset(0.0, "t").unwrap();
    assert_eq!(s.key("Enter", 0.5), KeyOutcome::Ignored);
    assert_eq!(s.key("6", 1.0), KeyOutcome::Answered { question: 0 });
    assert_eq!(s.key("x", 1.5), KeyOutcome::Ignored);
    assert_eq!(s.key("4", 2.0), KeyOutcome::Answered { question: 1 });
    assert_eq!(s.key("enter", 2.5), KeyOutcome::Ignored);
    assert_eq!(s.key("9", 2.7), KeyOutcome::Ignored, "appeal has 7 points");
    assert_eq!(s.key("5", 3.0), KeyOutcome::Answered { question: 2 });
    assert_eq!(s.key("Enter", 3.5), KeyOutcome::Continue);
    let values: Vec<String> = s
        .answers()
        .iter()
        .map(|a| a.as_ref().unwrap().value.to_string())
        .collect();
    assert_eq!(values, ["happiness", "4", "5"]);
    assert_eq!(s.key("Escape", 4.0), KeyOutcome::Pause);
    assert!(s.pause_requested());
    assert_eq!(s.key("Enter", 4.5), KeyOutcome::Ignored);
}

/// A protocol's own keys, an optional question, a slider: Continue waits only for what is
/// required; digits skip what they cannot answer.
#[test]
fn protocol_keys_optional_questions_and_sliders() {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../protocols/examples/style-uncanny.toml"),
    )
    .unwrap()
    .replace("column = \"eerie\"", "column = \"eerie\"\nrequired = false");
    let protocol = protocols::parse_bytes(std::path::Path::new("u.toml"), text.as_bytes()).unwrap();
    let schedule = protocols::schedule(&protocol, 11, 0).unwrap();
    let target = schedule.trials[0].levels["animation"].clone();
    let mut s = Session::new(&protocol, schedule, info(), 0);
    s.accept_consent();
    s.begin();
    s.stimulus_onset(0.0, "t").unwrap();
    // The choice has keys of its own, so digits go to the 5-point scale.
    assert_eq!(s.key("3", 0.5), KeyOutcome::Answered { question: 1 });
    assert_eq!(s.key("K", 1.0), KeyOutcome::Answered { question: 0 });
    assert_eq!(
        s.answers()[0].as_ref().unwrap().value,
        ResponseValue::Option("keyframed".into())
    );
    assert_eq!(s.key("c", 1.2), KeyOutcome::Answered { question: 0 });
    assert!(s.can_continue(), "the slider is optional here");
    assert!(matches!(
        s.answer(2, ResponseValue::Position(100.5), 1.5),
        Err(SessionError::InvalidAnswer { .. })
    ));
    s.answer(2, ResponseValue::Position(12.25), 2.0).unwrap();
    let record = s.finish_trial().unwrap();
    let row = RecordLayout::new(&protocol).named_fields(&record);
    assert_eq!(row["technique"], "captured");
    assert_eq!(
        row["technique_correct"],
        if target == "captured" { "1" } else { "0" }
    );
    assert_eq!(row["naturalness"], "3");
    assert_eq!(row["eerie"], "12.25");
    assert_eq!(row["rt_eeriness_s"], "2");
    assert!(
        !row.contains_key("condition"),
        "no between factor, no condition column"
    );
}

#[test]
fn escape_pauses_and_a_write_failure_keeps_the_answers() {
    let protocol = protocol();
    let mut s = at_first_main_trial(&protocol);
    s.stimulus_onset(0.0, "t").unwrap();
    answer_all(&mut s, 0.0);
    s.request_pause();
    assert_eq!(s.finish_trial(), Err(SessionError::Paused));
    s.resume();
    let record = s.finish_trial().unwrap();
    s.store_failed("disk full".into(), record.clone());
    assert_eq!(s.write_error(), Some("disk full"));
    assert_eq!(s.failed_record(), Some(&record));
    assert_eq!(s.screen(), &Screen::Trial { index: 1 });
    assert_eq!(
        s.finish_trial().unwrap(),
        record,
        "the answer survives the failure"
    );
}

#[test]
fn breaks_come_after_every_n_main_trials() {
    let text = protocols::MIENCAP_PROTOCOL_TOML
        .replace("# [breaks]\n# every = 46", "[breaks]\nevery = 30");
    let protocol = protocols::parse_bytes(std::path::Path::new("b.toml"), text.as_bytes()).unwrap();
    let mut s = Session::new(
        &protocol,
        protocols::schedule(&protocol, 3, 0).unwrap(),
        info(),
        1,
    );
    let mut breaks = Vec::new();
    let mut t = 0.0;
    while s.screen() != &Screen::End {
        match s.screen().clone() {
            Screen::Break { after_main, .. } => {
                breaks.push(after_main);
                s.end_break();
            }
            _ => {
                s.stimulus_onset(t, "t").unwrap();
                answer_all(&mut s, t);
                s.finish_trial().unwrap();
                s.stored();
                t += 5.0;
            }
        }
    }
    assert_eq!(breaks, vec![30, 60, 90]);
}

#[test]
fn storage_writes_through_resumes_and_never_overwrites() {
    let results = temp("store");
    let protocol = protocol();
    let mut store = storage::open(&results, &protocol, session_file("P01")).unwrap();
    let mut s = Session::new(
        &protocol,
        store.session.schedule.clone(),
        info(),
        store.next_trial(),
    );
    s.accept_consent();
    s.begin();
    for i in 0..5 {
        s.stimulus_onset(f64::from(i), "t").unwrap();
        answer_all(&mut s, f64::from(i));
        store.append(&s.finish_trial().unwrap()).unwrap();
        s.stored();
    }
    let path = store.paths.trials.clone();
    drop(store);
    // Power cut in the middle of the sixth row.
    let mut bytes = std::fs::read(&path).unwrap();
    bytes.extend_from_slice(b"miencap,test,abc,P01,1,ima");
    std::fs::write(&path, &bytes).unwrap();

    let store = storage::open(&results, &protocol, session_file("P01")).unwrap();
    assert_eq!(
        store.next_trial(),
        5,
        "resume at the first unanswered trial"
    );
    assert_eq!(store.torn_bytes, 26);
    let torn = std::fs::read_to_string(path.with_extension("csv.torn")).unwrap();
    assert!(
        torn.starts_with("miencap,test,abc,P01,1,ima"),
        "the torn bytes are kept"
    );
    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(text.lines().count(), 6, "header + 5 complete rows");
    assert!(text.ends_with('\n'));
    drop(store);

    // Another order for the same session is refused.
    let mut other = session_file("P01");
    other.schedule = protocols::schedule(&protocol, 4, 0).unwrap();
    assert!(matches!(
        storage::open(&results, &protocol, other),
        Err(StorageError::Mismatch { .. })
    ));
    std::fs::remove_dir_all(&results).unwrap();
}

#[test]
fn a_complete_session_is_refused() {
    let results = temp("complete");
    let protocol = protocol();
    let pause = std::time::Duration::ZERO;
    study_app::simulate::simulate(&protocol, &results, 1, 3, pause, None).unwrap();
    let error = study_app::simulate::simulate(&protocol, &results, 1, 3, pause, None).unwrap_err();
    assert!(
        error
            .to_string()
            .contains("session already complete (92 trials recorded)"),
        "{error}"
    );
    std::fs::remove_dir_all(&results).unwrap();
}

#[test]
fn ids_cannot_escape_the_results_folder() {
    let results = temp("ids");
    for bad in ["../evil", "a/b", "", "x y", "..", "é"] {
        let error = storage::open(&results, &protocol(), session_file(bad)).unwrap_err();
        assert!(
            matches!(error, StorageError::BadParticipantId(_)),
            "{bad}: {error}"
        );
    }
    assert!(!results.exists() || std::fs::read_dir(&results).unwrap().next().is_none());
}

#[test]
fn a_write_failure_is_an_error_not_a_lost_row() {
    // The results "folder" is a file: creating the session fails with the path named.
    let results = temp("blocked");
    std::fs::write(&results, b"not a folder").unwrap();
    let error = storage::open(&results, &protocol(), session_file("P01")).unwrap_err();
    assert!(matches!(error, StorageError::Io { .. }), "{error}");
    std::fs::remove_file(&results).unwrap();
}

#[test]
fn a_start_killed_before_the_trials_file_appeared_is_redone_with_its_leftovers_kept() {
    let results = temp("interrupted");
    let protocol = protocol();
    // What a start killed after writing the session file (half of it) leaves behind.
    let dir = results.join("miencap/sub-P09");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("sub-P09_ses-1_session.json"),
        b"{\"study_id\": \"mienc",
    )
    .unwrap();
    let store = storage::open(&results, &protocol, session_file("P09")).unwrap();
    assert_eq!(store.next_trial(), 0);
    assert!(store.paths.trials.exists());
    let kept = std::fs::read(dir.join("sub-P09_ses-1_session.json.interrupted")).unwrap();
    assert_eq!(kept, b"{\"study_id\": \"mienc");
    let _ = std::fs::remove_dir_all(&results);
}

/// The reference study's simulated sessions are byte for byte what the simulator wrote before
/// the record, the questions and the planted effects became data, in every column but
/// `protocol_sha256` (the protocol file changed). Golden files: tests/golden/, made by
/// make_miencap_golden.py from the earlier build.
#[test]
fn the_reference_simulation_reproduces_the_sessions_made_before_it_was_data() {
    let results = temp("golden");
    let protocol = protocol();
    study_app::simulate::simulate(
        &protocol,
        &results,
        24,
        protocol.randomization.seed,
        std::time::Duration::ZERO,
        None,
    )
    .unwrap();
    let golden = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden");
    let hashes = std::fs::read_to_string(golden.join("miencap-simulated.sha256")).unwrap();
    let mut differing = Vec::new();
    for (p, line) in (1..=24).zip(hashes.lines()) {
        let csv = results.join(format!("miencap/sub-S{p:02}/sub-S{p:02}_ses-1_trials.csv"));
        let mut reader = csv::Reader::from_path(&csv).unwrap();
        let header = reader.headers().unwrap().clone();
        let drop = header.iter().position(|c| c == "protocol_sha256").unwrap();
        let mut writer = csv::WriterBuilder::new()
            .terminator(csv::Terminator::Any(b'\n'))
            .from_writer(Vec::new());
        for record in std::iter::once(Ok(header)).chain(reader.records()) {
            let record = record.unwrap();
            let kept: Vec<&str> = record
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != drop)
                .map(|(_, f)| f)
                .collect();
            writer.write_record(kept).unwrap();
        }
        let text = String::from_utf8(writer.into_inner().unwrap()).unwrap();
        if p <= 2 {
            let expected =
                std::fs::read_to_string(golden.join(format!("miencap-simulated-S{p:02}.csv")))
                    .unwrap();
            for (n, (ours, theirs)) in text.lines().zip(expected.lines()).enumerate() {
                assert_eq!(ours, theirs, "S{p:02} line {}", n + 1);
            }
            assert_eq!(text.lines().count(), expected.lines().count());
        }
        let expected = line.split_whitespace().next().unwrap();
        if protocols::hex_sha256(text.as_bytes()) != expected {
            differing.push(p);
        }
    }
    assert!(
        differing.is_empty(),
        "participants {differing:?} differ from the golden files"
    );
    std::fs::remove_dir_all(&results).unwrap();
}

/// The timeline as a function of the timestamps the session is given: the interval only
/// between trials, the fixation, an image for `stimulus_ms` then a blank, the response window
/// closing into a `timed_out` record; and Enter on every participant screen, a break's only
/// after a second.
#[test]
fn the_timeline_and_every_screen_follow_the_clock_and_the_keyboard() {
    let text = protocols::MIENCAP_PROTOCOL_TOML
        .replace("# [breaks]\n# every = 46", "[breaks]\nevery = 2")
        .replace(
            "[randomization]",
            "[timeline]\niti_ms = 500\nfixation_ms = 250\nstimulus_ms = 1000\ntimeout_ms = 3500\n\n[randomization]",
        )
        .replace(
            "end = \"Thank you",
            "after_practice = \"Now the real trials.\"\nend = \"Thank you",
        )
        .replace("instructions = [\"\"\"", "instructions = [\"Page one.\", \"\"\"");
    let protocol = protocols::parse_bytes(std::path::Path::new("t.toml"), text.as_bytes()).unwrap();
    let mut s = Session::new(
        &protocol,
        protocols::schedule(&protocol, 3, 0).unwrap(),
        info(),
        0,
    );
    assert_eq!(s.key("enter", 0.0), KeyOutcome::Advanced);
    assert!(s.consent_given());
    assert_eq!(
        (s.screen(), s.instruction_page()),
        (&Screen::Instructions, 0)
    );
    assert_eq!(s.key("enter", 0.1), KeyOutcome::Advanced);
    assert_eq!(s.instruction_page(), 1);
    assert_eq!(s.key("enter", 0.2), KeyOutcome::Advanced);
    assert_eq!(s.screen(), &Screen::Trial { index: 0 });
    // The session's first trial: no interval, the fixation, then the stimulus.
    s.tick(10.0);
    assert_eq!(s.trial_phase(10.1), TrialPhase::Fixation);
    assert_eq!(s.trial_phase(10.3), TrialPhase::Stimulus);
    s.stimulus_onset(10.3, "t").unwrap();
    assert_eq!(s.trial_phase(11.2), TrialPhase::Stimulus);
    assert_eq!(
        s.trial_phase(11.4),
        TrialPhase::Blank,
        "the image is gone after 1 s"
    );
    answer_all(&mut s, 10.3);
    assert_eq!(s.tick(12.0), Tick::Nothing);
    s.finish_trial().unwrap();
    s.stored();
    assert_eq!(s.screen(), &Screen::AfterPractice { next: 1 });
    assert_eq!(s.key("Enter", 13.0), KeyOutcome::Advanced);
    // Later trials: the interval first.
    s.tick(20.0);
    assert_eq!(s.trial_phase(20.4), TrialPhase::Interval);
    assert_eq!(s.trial_phase(20.6), TrialPhase::Fixation);
    assert_eq!(s.trial_phase(20.8), TrialPhase::Stimulus);
    s.stimulus_onset(20.8, "t").unwrap();
    s.answer(0, ResponseValue::Option("fear".into()), 21.0)
        .unwrap();
    assert_eq!(s.tick(24.2), Tick::Nothing);
    assert_eq!(s.tick(24.3), Tick::TimedOut, "3.5 s after the onset");
    let record = s.finish_timed_out().unwrap();
    let row = RecordLayout::new(&protocol).named_fields(&record);
    assert_eq!(row["status"], "timed_out");
    assert_eq!(row["response_emotion"], "fear", "what was answered is kept");
    assert_eq!(row["rating_intensity"], "n/a");
    s.stored();
    // Two main trials later, a break: Enter ends it only after a second.
    s.tick(30.0);
    s.stimulus_onset(30.8, "t").unwrap();
    answer_all(&mut s, 30.8);
    s.finish_trial().unwrap();
    s.stored();
    assert!(matches!(s.screen(), Screen::Break { after_main: 2, .. }));
    s.tick(40.0);
    assert_eq!(
        s.key("enter", 40.3),
        KeyOutcome::Ignored,
        "not yet half a second"
    );
    assert_eq!(s.key("enter", 40.6), KeyOutcome::Advanced);
    assert_eq!(s.screen(), &Screen::Trial { index: 3 });
    // A pause does not use up the response window: paused 10 s, the window closes 10 s later.
    s.tick(50.0);
    s.stimulus_onset(50.8, "t").unwrap();
    s.request_pause();
    s.tick(51.0);
    s.resume();
    s.tick(61.0);
    assert_eq!(s.tick(64.2), Tick::Nothing);
    s.answer(0, ResponseValue::Option("fear".into()), 64.2)
        .unwrap();
    assert_eq!(s.tick(64.3), Tick::TimedOut);
    assert_eq!(
        s.answer(1, ResponseValue::Point(2), 64.3),
        Err(SessionError::WindowClosed),
        "no answer after the window closed"
    );
    // A timed-out record that cannot be stored stays, and Enter stores that same record.
    let record = s.finish_timed_out().unwrap();
    s.store_failed("disk full".into(), record.clone());
    assert_eq!(
        s.tick(64.0),
        Tick::Nothing,
        "no second timeout while the write is pending"
    );
    assert_eq!(s.key("enter", 64.9), KeyOutcome::Continue);
    assert_eq!(s.failed_record(), Some(&record));
}

/// Two stores on one session: the second is refused, naming the first's computer and process,
/// before it touches any file; once the first is closed, the session opens again.
#[test]
fn a_second_instance_on_an_open_session_is_refused_naming_the_first() {
    let results = temp("locked");
    let protocol = protocol();
    let first = storage::open(&results, &protocol, session_file("P03")).unwrap();
    let lock = std::fs::read_to_string(&first.paths.lock).unwrap();
    let holder: storage::LockInfo = serde_json::from_str(&lock).unwrap();
    assert_eq!(holder.pid, std::process::id());
    assert_eq!(holder.host, storage::host_name());
    let files_before: Vec<_> = std::fs::read_dir(&first.paths.dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    let error = storage::open(&results, &protocol, session_file("P03")).unwrap_err();
    assert!(matches!(error, StorageError::Locked { .. }), "{error}");
    let message = error.to_string();
    assert!(
        message.contains(&format!(
            "(`{}`, pid {},",
            storage::host_name(),
            std::process::id()
        )),
        "{message}"
    );
    let files_after: Vec<_> = std::fs::read_dir(&first.paths.dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(files_before, files_after, "nothing set aside or created");
    let lock_path = first.paths.lock.clone();
    drop(first);
    assert!(!lock_path.exists(), "closing the session removes its lock");
    let again = storage::open(&results, &protocol, session_file("P03")).unwrap();
    assert_eq!(again.next_trial(), 0);
    drop(again);
    std::fs::remove_dir_all(&results).unwrap();
}

/// The lock a killed instance left: recognised (its process is gone), refused until the
/// experimenter takes it over, then taken over; a lock from another computer is reported with
/// that computer's name and never taken over.
#[test]
fn a_lock_left_by_a_killed_process_is_taken_over_and_another_hosts_is_not() {
    let results = temp("stale-lock");
    let protocol = protocol();
    let store = storage::open(&results, &protocol, session_file("P04")).unwrap();
    let lock_path = store.paths.lock.clone();
    drop(store);
    // A process that ran and was killed: its pid is free now.
    let mut child = std::process::Command::new("sleep")
        .arg("30")
        .spawn()
        .unwrap();
    let dead_pid = child.id();
    child.kill().unwrap();
    child.wait().unwrap();
    let left = storage::LockInfo {
        host: storage::host_name(),
        pid: dead_pid,
        started_utc: "2026-12-17T09:00:00Z".into(),
        app_version: "0.1.0".into(),
    };
    std::fs::write(&lock_path, serde_json::to_string(&left).unwrap()).unwrap();
    assert_eq!(
        storage::lock_state(&lock_path).unwrap(),
        storage::LockState::Stale(left.clone())
    );
    let error = storage::open(&results, &protocol, session_file("P04")).unwrap_err();
    assert!(matches!(error, StorageError::StaleLock { .. }), "{error}");
    assert!(error.to_string().contains("no longer running"), "{error}");
    let taken = storage::open_with(&results, &protocol, session_file("P04"), true).unwrap();
    assert_eq!(taken.lock_holder().pid, std::process::id());
    drop(taken);

    let elsewhere = storage::LockInfo {
        host: "lab-pc-2".into(),
        ..left
    };
    std::fs::write(&lock_path, serde_json::to_string(&elsewhere).unwrap()).unwrap();
    let error = storage::open_with(&results, &protocol, session_file("P04"), true).unwrap_err();
    assert!(
        matches!(error, StorageError::LockedElsewhere { .. }),
        "{error}"
    );
    assert!(
        error.to_string().contains("open on computer `lab-pc-2`"),
        "{error}"
    );
    assert!(lock_path.exists(), "another computer's lock is left alone");
    std::fs::remove_dir_all(&results).unwrap();
}

fn questionnaire_example() -> protocols::Protocol {
    protocols::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../protocols/examples/style-questionnaires.toml"),
    )
    .unwrap()
}

/// Consent, then the `before` questionnaire, whose bad entries are refused with a message per
/// field, then the instructions; after the last trial the `after` questionnaire, then the end.
#[test]
fn questionnaires_come_before_and_after_the_trials_and_refuse_bad_entries() {
    use protocols::questionnaire::{Answer, Entry};
    let protocol = questionnaire_example();
    let schedule = protocols::schedule(&protocol, 11, 0).unwrap();
    let trials = schedule.trials.len();
    let mut s = Session::new(&protocol, schedule.clone(), info(), 0);
    s.accept_consent();
    assert_eq!(s.screen(), &Screen::Questionnaire { index: 0 });
    let text = |t: &str| Entry::Text(t.to_owned());
    let problems = s
        .check_questionnaire(&[text("abc"), Entry::Choice(None), Entry::Multiple(vec![])])
        .unwrap_err();
    assert_eq!(
        problems,
        vec![
            (0, "“abc” is not a number.".to_owned()),
            (1, "Please answer this question.".to_owned())
        ],
        "the optional multiple choice may stay empty"
    );
    assert!(
        s.check_questionnaire(&[
            text("17"),
            Entry::Choice(Some("male".into())),
            Entry::Multiple(vec![])
        ])
        .is_err()
    );
    let answers = s
        .check_questionnaire(&[
            text("34"),
            Entry::Choice(Some("female".into())),
            Entry::Multiple(vec!["german".into(), "english".into()]),
        ])
        .unwrap();
    assert_eq!(
        answers,
        vec![
            Some(Answer::Number(34.0)),
            Some(Answer::Choice("female".into())),
            Some(Answer::Multiple(vec!["english".into(), "german".into()]))
        ]
    );
    assert_eq!(
        s.screen(),
        &Screen::Questionnaire { index: 0 },
        "checking does not advance"
    );
    s.questionnaire_stored();
    assert_eq!(s.screen(), &Screen::Instructions);

    // A session whose trials are all recorded shows the debrief it lacks, then ends.
    let mut done = Session::new(&protocol, schedule, info(), trials)
        .with_answered_questionnaires(vec!["demographics".into()]);
    assert_eq!(done.screen(), &Screen::Questionnaire { index: 1 });
    assert!(
        done.check_questionnaire(&[text("11"), text("")]).is_err(),
        "0–10"
    );
    assert!(
        done.check_questionnaire(&[text("7.5"), text("")]).is_ok(),
        "not integer-only"
    );
    done.questionnaire_stored();
    assert_eq!(done.screen(), &Screen::End);
}

/// Simulated participants answer every field kind through the real storage: one row per
/// questionnaire in each session's CSV (with its sidecar), and `participants.tsv` with a row
/// per participant.
#[test]
fn questionnaire_answers_are_in_the_session_csv_and_participants_tsv() {
    let protocol = questionnaire_example();
    let results = temp("questionnaire-files");
    study_app::simulate::simulate(&protocol, &results, 3, 11, std::time::Duration::ZERO, None)
        .unwrap();
    let study = results.join("style-questionnaires");
    let csv =
        std::fs::read_to_string(study.join("sub-S02/sub-S02_ses-1_questionnaire.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(
        lines[0],
        "participant_id,session_id,questionnaire,completed_utc,age,sex,languages,overall_naturalness,comments"
    );
    assert_eq!(
        lines.len(),
        3,
        "a header and one row per questionnaire: {csv}"
    );
    assert!(
        lines[1].starts_with("S02,1,demographics,2026-01-01T"),
        "{csv}"
    );
    assert!(lines[1].ends_with(",19,male,chinese,n/a,n/a"), "{csv}");
    assert!(lines[2].starts_with("S02,1,debrief,"), "{csv}");
    assert!(lines[2].ends_with(",n/a,n/a,n/a,5,n/a"), "{csv}");
    let sidecar: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(study.join("sub-S02/sub-S02_ses-1_questionnaire.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(sidecar["sex"]["Levels"]["not_said"], "Prefer not to say");
    assert_eq!(sidecar["age"]["Minimum"], 18.0);
    let tsv = std::fs::read_to_string(study.join("participants.tsv")).unwrap();
    assert_eq!(
        tsv,
        "participant_id\tage\tsex\tlanguages\toverall_naturalness\tcomments\n\
         sub-S01\t18\tfemale\tenglish\t5\tn/a\n\
         sub-S02\t19\tmale\tchinese\t5\tn/a\n\
         sub-S03\t20\tother\tgerman\t5\tn/a\n"
    );
    assert!(study.join("participants.json").exists());
    // A rerun does not record a questionnaire twice: the sessions are complete.
    assert!(
        study_app::simulate::simulate(&protocol, &results, 3, 11, std::time::Duration::ZERO, None)
            .is_err()
    );
    std::fs::remove_dir_all(&results).unwrap();
}
