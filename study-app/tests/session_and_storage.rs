//! The session state machine and write-through storage, without a window.
#![allow(clippy::unwrap_used)] // Test helpers: a failed unwrap is a failed test.

use std::path::PathBuf;

use study_app::session::{Answer, Screen, Session, SessionError, SessionInfo};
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
    }
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mien-app-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn answer_all(s: &mut Session, t: f64) {
    s.answer(Answer::Expression("anger".into()), t + 1.0)
        .unwrap();
    s.answer(Answer::Intensity(5), t + 2.0).unwrap();
    s.answer(Answer::Appeal(3), t + 3.0).unwrap();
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
    let mut s = Session::new(
        &protocol,
        protocols::schedule(&protocol, 3, 0).unwrap(),
        info(),
        1,
    );
    assert_eq!(
        s.answer(Answer::Intensity(3), 1.0),
        Err(SessionError::NoOnset)
    );
    s.stimulus_onset(10.0, "2026-12-14T10:00:00Z").unwrap();
    s.answer(Answer::Expression("fear".into()), 11.0).unwrap();
    s.answer(Answer::Intensity(2), 12.0).unwrap();
    assert!(!s.can_continue());
    assert_eq!(s.finish_trial(), Err(SessionError::Unanswered));
    assert_eq!(
        s.answer(Answer::Appeal(8), 12.5),
        Err(SessionError::InvalidAnswer("8".into()))
    );
    assert_eq!(
        s.answer(Answer::Expression("joy".into()), 12.5),
        Err(SessionError::InvalidAnswer("joy".into()))
    );
    s.answer(Answer::Appeal(6), 13.0).unwrap();
    s.answer(Answer::Expression("surprise".into()), 14.5)
        .unwrap(); // changed
    assert!(s.can_continue());
    let record = s.finish_trial().unwrap();
    assert_eq!(record.response_emotion.as_deref(), Some("surprise"));
    assert_eq!(
        record.rt_choice_s,
        Some(4.5),
        "time of the last choice, from onset"
    );
    assert_eq!(record.rt_intensity_s, Some(2.0));
    assert_eq!(record.trial_index, 1);
    assert_eq!(
        record.correct,
        Some(u8::from(
            record.target_emotion.as_deref() == Some("surprise")
        ))
    );
    // Nothing advances until the record is stored.
    assert_eq!(s.screen(), &Screen::Trial { index: 1 });
    s.stored();
    assert_eq!(s.screen(), &Screen::Trial { index: 2 });
    assert_eq!(s.answers(), &Default::default());
}

#[test]
fn escape_pauses_and_a_write_failure_keeps_the_answers() {
    let protocol = protocol();
    let mut s = Session::new(
        &protocol,
        protocols::schedule(&protocol, 3, 0).unwrap(),
        info(),
        1,
    );
    s.stimulus_onset(0.0, "t").unwrap();
    answer_all(&mut s, 0.0);
    s.request_pause();
    assert_eq!(s.finish_trial(), Err(SessionError::Paused));
    s.resume();
    let record = s.finish_trial().unwrap();
    s.store_failed("disk full".into());
    assert_eq!(s.write_error(), Some("disk full"));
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
    study_app::simulate::simulate(&protocol, &results, 1, 3, &Default::default(), None).unwrap();
    let error = study_app::simulate::simulate(&protocol, &results, 1, 3, &Default::default(), None)
        .unwrap_err();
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
