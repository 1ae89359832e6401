//! The session window driven like a participant would (egui_kittest: no display needed):
//! experimenter setup, consent, instructions, every trial by keyboard, rows on disk.
#![allow(clippy::unwrap_used)] // Test helpers: a failed unwrap is a failed test.

use std::path::PathBuf;

use egui::Key;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use protocols::record::ResponseValue;
use study_app::gui::StudyApp;
use study_app::runner::Event;
use study_app::session::Screen;

/// A results CSV as a reader sees it: one map of column → value per row.
fn read_rows(csv: &std::path::Path) -> Vec<std::collections::BTreeMap<String, String>> {
    protocols::record::rows_by_column(&std::fs::read_to_string(csv).unwrap()).unwrap()
}

/// The header line of a CSV file.
fn header_of(csv: &std::path::Path) -> String {
    let text = std::fs::read_to_string(csv).unwrap();
    text.lines().next().unwrap().to_owned()
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mien-gui-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Small stand-in PNGs for every image stimulus of participant 1's schedule (the test needs
/// files to verify and preload, not faces), and their manifest.
fn write_stimuli(dir: &std::path::Path, protocol: &protocols::Protocol) {
    let schedule = protocols::schedule(protocol, protocol.randomization.seed, 0).unwrap();
    let mut stimuli = Vec::new();
    for trial in &schedule.trials {
        if stimuli
            .iter()
            .any(|s: &protocols::manifest::StimulusEntry| s.file == trial.stim_file)
        {
            continue; // a repeated stimulus is listed once
        }
        let path = dir.join(&trial.stim_file);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        image::RgbaImage::from_pixel(16, 16, image::Rgba([200, 180, 160, 255]))
            .save(&path)
            .unwrap();
        stimuli.push(protocols::manifest::StimulusEntry {
            stimulus_id: trial.stimulus_id.clone(),
            labels: trial.levels.clone(),
            file: trial.stim_file.clone(),
            sha256: study_app::hash::sha256_file(&path).unwrap(),
            frames: 1,
            fps: None,
            duration_s: None,
            apex_frame: None,
            audio: None,
        });
    }
    write_manifest(dir, protocol, stimuli);
}

/// The manifest of hand-made stand-in stimuli.
fn write_manifest(
    dir: &std::path::Path,
    protocol: &protocols::Protocol,
    stimuli: Vec<protocols::manifest::StimulusEntry>,
) {
    let manifest = protocols::manifest::Manifest {
        generator: None,
        format_version: 1,
        study_id: protocol.study.id.clone(),
        protocol_sha256: protocol.sha256.clone(),
        stimuli,
    };
    std::fs::write(
        dir.join("manifest.json"),
        serde_json::to_string_pretty(&manifest).unwrap(),
    )
    .unwrap();
}

/// Types a participant id into the experimenter form, as the experimenter would.
fn enter_participant(h: &mut Harness<'static, StudyApp>, id: &str) {
    h.get_by_label("Participant id").click();
    h.run();
    h.get_by_label("Participant id").type_text(id);
    h.run();
}

/// Enters the participant, starts the session and clicks through consent and instructions
/// (the caller runs the frame that shows the first trial).
fn start_and_begin(h: &mut Harness<'static, StudyApp>, id: &str) {
    let texts = protocols::texts::Texts::default();
    start_and_begin_in(h, id, &texts);
}

/// [`start_and_begin`] in the protocol's own words (one instruction page).
fn start_and_begin_in(
    h: &mut Harness<'static, StudyApp>,
    id: &str,
    texts: &protocols::texts::Texts,
) {
    enter_participant(h, id);
    h.get_by_label("Start session").click();
    h.run();
    h.get_by_label(&texts.agree).click();
    h.run();
    h.get_by_label(&texts.begin).click();
}

/// The session window on the protocol's own seed, writing to `results`.
fn window(
    protocol: &protocols::Protocol,
    results: &std::path::Path,
    stimuli: &std::path::Path,
) -> Harness<'static, StudyApp> {
    harness(StudyApp::new(
        protocol.clone(),
        protocol.randomization.seed,
        results.to_path_buf(),
        stimuli.to_path_buf(),
    ))
}

fn harness(app: StudyApp) -> Harness<'static, StudyApp> {
    Harness::builder()
        .with_size(egui::vec2(1024.0, 900.0))
        .build_ui_state(|ui, app: &mut StudyApp| app.show(ui), app)
}

#[test]
fn a_whole_session_clicked_by_label_writes_every_row_in_order() {
    let protocol = protocols::miencap().unwrap();
    let (results, stimuli) = (temp("results"), temp("stimuli"));
    write_stimuli(&stimuli, &protocol);
    let schedule = protocols::schedule(&protocol, protocol.randomization.seed, 0).unwrap();
    let options: Vec<protocols::model::Level> = protocol
        .questions
        .iter()
        .find_map(|q| match &q.kind {
            protocols::model::QuestionKind::Choice { options, .. } => Some(options.clone()),
            _ => None,
        })
        .unwrap();
    let mut h = window(&protocol, &results, &stimuli);
    h.run();
    assert!(
        h.query_by_label_contains("assigned by the protocol's balanced scheme: image")
            .is_some()
    );
    start_and_begin(&mut h, "P01");
    h.run();
    assert!(h.query_by_label("Practice trial").is_some());
    for (index, trial) in schedule.trials.iter().enumerate() {
        assert_eq!(
            h.state().screen(),
            Some(&Screen::Trial { index }),
            "trial {index}"
        );
        // The participant picks the intended emotion, intensity 1–7 in turn, appeal 7–1.
        let target = &trial.levels["emotion"];
        let (k, option) = options
            .iter()
            .enumerate()
            .find(|(_, o)| &o.name == target)
            .unwrap();
        let intensity = (index % 7 + 1).to_string();
        let appeal = (7 - index % 7).to_string();
        // Continue is refused until all three questions are answered.
        h.get_by_label("Continue").click();
        h.run();
        h.get_by_label(&format!("{} {}", k + 1, option.label))
            .click();
        h.run();
        h.get_by_label("Continue").click();
        h.run();
        h.get_all_by_label(&intensity).next().unwrap().click();
        h.run();
        h.get_by_label("Continue").click();
        h.run();
        assert_eq!(h.state().screen(), Some(&Screen::Trial { index }));
        // The two rating scales have the same labels: the second row is appeal.
        h.get_all_by_label(&appeal).nth(1).unwrap().click();
        h.run();
        h.get_by_label("Continue").click();
        h.run();
    }
    assert_eq!(h.state().screen(), Some(&Screen::End));
    let csv = results.join("miencap/sub-P01/sub-P01_ses-1_trials.csv");
    let text = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(text.lines().count(), 93, "header + 92 rows");
    let rows = read_rows(&csv);
    assert!(
        rows[0]["is_practice"] == "true"
            && rows.iter().skip(1).all(|r| r["is_practice"] == "false")
    );
    for (index, (r, trial)) in rows.iter().zip(&schedule.trials).enumerate() {
        // The schedule's order, the answers given, response times from the onset in the
        // order the questions were answered.
        assert_eq!(r["trial_index"], index.to_string());
        assert_eq!(r["stimulus_id"], trial.stimulus_id);
        assert_eq!(r["response_emotion"], trial.levels["emotion"]);
        assert_eq!(r["correct"], "1");
        assert_eq!(r["rating_intensity"], (index % 7 + 1).to_string());
        assert_eq!(r["rating_appeal"], (7 - index % 7).to_string());
        let time = |c: &str| r[c].parse::<f64>().unwrap();
        let (choice, intensity, appeal) = (
            time("rt_choice_s"),
            time("rt_intensity_s"),
            time("rt_appeal_s"),
        );
        assert!(
            0.0 <= choice && choice <= intensity && intensity <= appeal,
            "{r:?}"
        );
        assert!(time("stim_onset_s") >= 0.0);
        // Each row carries the verified hash of the file it showed.
        assert_eq!(
            r["stim_sha256"],
            study_app::hash::sha256_file(&stimuli.join(&r["stim_file"])).unwrap()
        );
    }
    // The same answers given to the runner without a window make the same rows: every column
    // but the times.
    let headless = temp("results-headless");
    let request = study_app::launch::LaunchRequest {
        participant_id: "P01".into(),
        session_id: "1".into(),
        participant_number: 1,
        condition_override: None,
        pilot: false,
        now_utc: "2026-12-21T09:00:00Z".into(),
        take_over_stale_lock: false,
    };
    let launched = study_app::launch::launch(
        &protocol,
        protocol.randomization.seed,
        &headless,
        &stimuli,
        &request,
    )
    .unwrap();
    let clock = study_app::runner::clock::ManualClock::new(time::OffsetDateTime::UNIX_EPOCH);
    let mut runner = study_app::runner::Runner::new(launched.session, launched.store, clock)
        .with_stimuli(launched.stimuli);
    while matches!(
        runner.session().screen(),
        Screen::Consent | Screen::Instructions
    ) {
        runner.handle(Event::Continue).unwrap();
    }
    for (index, trial) in schedule.trials.iter().enumerate() {
        runner.handle(Event::Tick).unwrap();
        let answers = [
            ResponseValue::Option(trial.levels["emotion"].clone()),
            ResponseValue::Point(index as i64 % 7 + 1),
            ResponseValue::Point(7 - index as i64 % 7),
        ];
        for (question, value) in answers.into_iter().enumerate() {
            runner.handle(Event::Answer { question, value }).unwrap();
        }
        runner.handle(Event::Continue).unwrap();
    }
    assert_eq!(runner.session().screen(), &Screen::End);
    drop(runner);
    let runner_rows = read_rows(&headless.join("miencap/sub-P01/sub-P01_ses-1_trials.csv"));
    assert_eq!(runner_rows.len(), rows.len());
    let timing = |column: &str| {
        column.starts_with("rt_") || column == "stim_onset_s" || column == "trial_start_utc"
    };
    for (window_row, runner_row) in rows.iter().zip(&runner_rows) {
        for (column, value) in window_row.iter().filter(|(c, _)| !timing(c)) {
            assert_eq!(&runner_row[column], value, "{column}");
        }
    }
    std::fs::remove_dir_all(&headless).unwrap();
    std::fs::remove_dir_all(&results).unwrap();
    std::fs::remove_dir_all(&stimuli).unwrap();
}

/// The number keys answer the first unanswered question; Enter continues only once all three
/// are answered.
#[test]
fn a_trial_can_be_answered_by_keyboard() {
    let protocol = protocols::miencap().unwrap();
    let (results, stimuli) = (temp("keys"), temp("keys-stimuli"));
    write_stimuli(&stimuli, &protocol);
    let mut h = window(&protocol, &results, &stimuli);
    h.run();
    start_and_begin(&mut h, "P01");
    h.run();
    for key in [Key::Enter, Key::Num6, Key::Enter, Key::Num4, Key::Enter] {
        h.key_press(key);
        h.run();
        assert_eq!(h.state().screen(), Some(&Screen::Trial { index: 0 }));
    }
    for key in [Key::Num5, Key::Enter] {
        h.key_press(key);
        h.run();
    }
    assert_eq!(h.state().screen(), Some(&Screen::Trial { index: 1 }));
    let row = &read_rows(&results.join("miencap/sub-P01/sub-P01_ses-1_trials.csv"))[0];
    assert_eq!(
        (
            row["response_emotion"].as_str(),
            row["rating_intensity"].as_str(),
            row["rating_appeal"].as_str()
        ),
        ("happiness", "4", "5")
    );
    std::fs::remove_dir_all(&results).unwrap();
    std::fs::remove_dir_all(&stimuli).unwrap();
}

#[test]
fn missing_stimuli_stop_the_start_with_a_clear_message() {
    let protocol = protocols::miencap().unwrap();
    let results = temp("nostim");
    let mut h = harness(StudyApp::new(
        protocol.clone(),
        1,
        results.clone(),
        temp("no-stimuli"),
    ));
    h.run();
    assert!(
        h.query_by_label_contains("No stimuli manifest in")
            .is_some(),
        "said before the start"
    );
    enter_participant(&mut h, "P02");
    h.get_by_label("Start session").click();
    h.run();
    assert!(
        h.query_by_label_contains("cannot read the stimuli manifest")
            .is_some()
    );
    assert_eq!(h.state().screen(), None, "still on the experimenter screen");
    assert!(
        !results.join("miencap/sub-P02").exists(),
        "no session files for a session that did not start"
    );
}

#[test]
fn an_invalid_participant_id_cannot_start() {
    let protocol = protocols::miencap().unwrap();
    let mut h = harness(StudyApp::new(
        protocol,
        1,
        temp("badid"),
        temp("badid-stimuli"),
    ));
    h.run();
    enter_participant(&mut h, "../P1");
    assert!(
        h.query_by_label_contains("letters, digits, - and _ only")
            .is_some()
    );
    h.get_by_label("Start session").click();
    h.run();
    assert_eq!(h.state().screen(), None);
}

#[test]
fn an_incomplete_session_is_offered_and_resumed_in_the_same_order() {
    let protocol = protocols::miencap().unwrap();
    let (results, stimuli) = (temp("resume"), temp("resume-stimuli"));
    write_stimuli(&stimuli, &protocol);
    // Three trials of participant number 1 were recorded before the app was closed.
    let schedule = protocols::schedule(&protocol, protocol.randomization.seed, 0).unwrap();
    let file = study_app::storage::SessionFile {
        study_id: "miencap".into(),
        protocol_sha256: protocol.sha256.clone(),
        app_version: study_app::APP_VERSION.into(),
        participant_id: "P03".into(),
        session_id: "1".into(),
        created_utc: "2026-12-14T09:00:00Z".into(),
        condition_override: None,
        pilot: false,
        schedule: schedule.clone(),
        consent: None,
        display: None,
    };
    let mut store = study_app::storage::open(&results, &protocol, file).unwrap();
    let info = study_app::session::SessionInfo {
        app_version: study_app::APP_VERSION.into(),
        participant_id: "P03".into(),
        session_id: "1".into(),
    };
    let mut session = study_app::session::Session::new(&protocol, schedule.clone(), info, 0);
    session.accept_consent();
    session.begin();
    for i in 0..3 {
        session.stimulus_onset(f64::from(i), "t").unwrap();
        for (question, answer) in [
            protocols::record::ResponseValue::Option("fear".into()),
            protocols::record::ResponseValue::Point(3),
            protocols::record::ResponseValue::Point(3),
        ]
        .into_iter()
        .enumerate()
        {
            session
                .answer(question, answer, f64::from(i) + 1.0)
                .unwrap();
        }
        store.append(&session.finish_trial().unwrap()).unwrap();
        session.stored();
    }
    drop(store);

    let mut h = window(&protocol, &results, &stimuli);
    h.run();
    enter_participant(&mut h, "P03");
    assert!(
        h.query_by_label_contains(
            "An incomplete session exists (3 trials recorded). Start will resume it at trial 4"
        )
        .is_some()
    );
    h.get_by_label("Start session").click();
    h.run();
    assert_eq!(
        h.state().screen(),
        Some(&Screen::Trial { index: 3 }),
        "no consent again, straight to the first unanswered trial"
    );
    std::fs::remove_dir_all(&results).unwrap();
    std::fs::remove_dir_all(&stimuli).unwrap();
}

#[test]
fn a_changed_stimulus_stops_the_start() {
    let protocol = protocols::miencap().unwrap();
    let (results, stimuli) = (temp("changed"), temp("changed-stimuli"));
    write_stimuli(&stimuli, &protocol);
    let schedule = protocols::schedule(&protocol, protocol.randomization.seed, 0).unwrap();
    image::RgbaImage::from_pixel(16, 16, image::Rgba([0, 0, 0, 255]))
        .save(stimuli.join(&schedule.trials[5].stim_file))
        .unwrap();
    let mut h = window(&protocol, &results, &stimuli);
    h.run();
    enter_participant(&mut h, "P04");
    h.get_by_label("Start session").click();
    h.run();
    assert!(
        h.query_by_label_contains("differ from the SHA-256 in")
            .is_some()
    );
    assert_eq!(h.state().screen(), None);
    std::fs::remove_dir_all(&stimuli).unwrap();
}

/// Stand-in clips (12 frames, 32 × 32, H.264) for every stimulus of a schedule in the video
/// condition, and their manifest.
fn write_clips(
    dir: &std::path::Path,
    protocol: &protocols::Protocol,
    schedule: &protocols::Schedule,
) {
    let mut stimuli = Vec::new();
    for trial in &schedule.trials {
        let path = dir.join(&trial.stim_file);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        let frames: Vec<Vec<u8>> = (0..12u8).map(|f| vec![f * 20; 32 * 32 * 3]).collect();
        std::fs::write(
            &path,
            stimuli_gen::video::encode_mp4(&frames, 32, 24.0, None).unwrap(),
        )
        .unwrap();
        stimuli.push(protocols::manifest::StimulusEntry {
            stimulus_id: trial.stimulus_id.clone(),
            labels: trial.levels.clone(),
            file: trial.stim_file.clone(),
            sha256: study_app::hash::sha256_file(&path).unwrap(),
            frames: 12,
            fps: Some(24.0),
            duration_s: Some(0.5),
            apex_frame: Some(6),
            audio: None,
        });
    }
    write_manifest(dir, protocol, stimuli);
}

#[test]
fn a_clip_session_plays_each_clip_and_records_its_frames() {
    let protocol = protocols::miencap().unwrap();
    let (results, stimuli) = (temp("clips"), temp("clips-stimuli"));
    // Participant 2 of the reference seed is in the video condition.
    let schedule = protocols::schedule(&protocol, protocol.randomization.seed, 1).unwrap();
    assert_eq!(schedule.condition, "video");
    write_clips(&stimuli, &protocol, &schedule);
    // One earlier participant folder: the form proposes participant number 2.
    std::fs::create_dir_all(results.join("miencap/sub-P01")).unwrap();
    let mut h = window(&protocol, &results, &stimuli);
    h.run();
    assert!(
        h.query_by_label_contains("assigned by the protocol's balanced scheme: video")
            .is_some()
    );
    start_and_begin(&mut h, "P02");
    // A playing clip keeps asking for frames, so the harness steps rather than settles.
    h.run_steps(4);
    for index in 0..3 {
        assert_eq!(h.state().screen(), Some(&Screen::Trial { index }));
        // Let the clip play out in real time before answering.
        let started = std::time::Instant::now();
        while started.elapsed().as_secs_f64() < 0.7 {
            h.step();
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        for key in [Key::Num6, Key::Num4, Key::Num5, Key::Enter] {
            h.key_press(key);
            h.run_steps(2);
        }
    }
    let csv = results.join("miencap/sub-P02/sub-P02_ses-1_trials.csv");
    let rows = read_rows(&csv);
    assert_eq!(rows.len(), 3);
    for row in &rows {
        assert_eq!(row["condition"], "video");
        assert!(row["stim_file"].ends_with(".mp4"));
        assert_eq!(row["frames_expected"], "12");
        let presented: u32 = row["frames_presented"].parse().unwrap();
        assert!(
            (1..=12).contains(&presented),
            "{presented} frames presented"
        );
    }
    std::fs::remove_dir_all(&stimuli).unwrap();
}

/// A small tmpfs, unmounted on drop; `None` where mounting is not allowed (not root).
struct SmallDisk(PathBuf);

impl SmallDisk {
    fn mount(dir: PathBuf, size: &str) -> Option<Self> {
        std::fs::create_dir_all(&dir).unwrap();
        let mounted = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&dir)
            .output()
            .is_ok_and(|o| o.status.success());
        mounted.then_some(Self(dir))
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount").arg(&self.0).status();
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[test]
fn a_full_disk_pauses_the_session_and_loses_nothing() {
    let Some(disk) = SmallDisk::mount(temp("full-disk"), "128k") else {
        eprintln!("skipped: cannot mount a tmpfs here (needs root)");
        return;
    };
    let protocol = protocols::miencap().unwrap();
    let (results, stimuli) = (disk.0.join("results"), temp("full-disk-stimuli"));
    write_stimuli(&stimuli, &protocol);
    let mut h = window(&protocol, &results, &stimuli);
    h.run();
    start_and_begin(&mut h, "P01");
    h.run();
    let answer = |h: &mut Harness<'static, StudyApp>| {
        for key in [Key::Num6, Key::Num4, Key::Num5, Key::Enter] {
            h.key_press(key);
            h.run();
        }
    };
    answer(&mut h);
    assert_eq!(h.state().screen(), Some(&Screen::Trial { index: 1 }));
    // Fill the disk, then answer until the trials file cannot grow (its last page may still
    // have room for a row or two).
    let filler = disk.0.join("filler");
    {
        use std::io::Write as _;
        let mut file = std::fs::File::create(&filler).unwrap();
        while file.write_all(&[0u8; 4096]).is_ok() {}
        let _ = file.sync_all();
    }
    let csv = results.join("miencap/sub-P01/sub-P01_ses-1_trials.csv");
    let mut index = 1;
    while h
        .query_by_label_contains("Could not save this answer")
        .is_none()
    {
        assert!(index < 20, "a full disk never failed a write");
        assert_eq!(h.state().screen(), Some(&Screen::Trial { index }));
        answer(&mut h);
        if h.state().screen() == Some(&Screen::Trial { index: index + 1 }) {
            index += 1;
        }
    }
    // Paused on the same trial, the reason shown, the file holding only whole rows.
    assert_eq!(h.state().screen(), Some(&Screen::Trial { index }));
    assert!(
        h.query_by_label_contains("No space left on device")
            .is_some()
    );
    let rows = |csv: &PathBuf| {
        let text = std::fs::read_to_string(csv).unwrap();
        assert!(text.ends_with('\n'), "a torn row was left in the file");
        text.lines().count() - 1
    };
    assert_eq!(rows(&csv), index);
    // Answers cannot change while the write is pending.
    h.key_press(Key::Num2);
    h.run();
    // Space is freed; Continue again stores the kept answer and moves on.
    std::fs::remove_file(&filler).unwrap();
    h.get_by_label("Continue").click();
    h.run();
    assert_eq!(
        h.state().screen(),
        Some(&Screen::Trial { index: index + 1 })
    );
    assert!(h.query_by_label_contains("Could not save").is_none());
    assert_eq!(rows(&csv), index + 1);
    let last = read_rows(&csv).pop().unwrap();
    assert_eq!(last["trial_index"], index.to_string());
    assert_eq!(
        last["rating_intensity"], "4",
        "the answer given before the failure"
    );
    drop(h); // closes the trials file, so the disk can be unmounted
    drop(disk);
    std::fs::remove_dir_all(&stimuli).unwrap();
}

#[test]
fn a_pilot_run_is_marked_as_pilot_and_the_id_is_reserved_otherwise() {
    let protocol = protocols::miencap().unwrap();
    let (results, stimuli) = (temp("pilot"), temp("pilot-stimuli"));
    write_stimuli(&stimuli, &protocol);
    // Outside pilot mode the id is refused.
    let mut h = window(&protocol, &results, &stimuli);
    h.run();
    enter_participant(&mut h, "pilot");
    assert!(
        h.query_by_label_contains("reserved for pilot runs")
            .is_some()
    );
    h.get_by_label("Start session").click();
    h.run();
    assert_eq!(h.state().screen(), None);
    drop(h);
    // Two pilot runs: id `pilot`, sessions 1 and 2, marked in the session file.
    for session in ["1", "2"] {
        let mut h = harness(
            StudyApp::new(
                protocol.clone(),
                protocol.randomization.seed,
                results.clone(),
                stimuli.clone(),
            )
            .pilot(),
        );
        h.run();
        assert!(h.query_by_label_contains("PILOT").is_some());
        h.get_by_label("Start session").click();
        h.run();
        h.get_by_label("I agree to take part").click();
        h.run();
        h.get_by_label("Begin").click();
        h.run();
        for key in [Key::Num1, Key::Num1, Key::Num1, Key::Enter] {
            h.key_press(key);
            h.run();
        }
        assert_eq!(h.state().screen(), Some(&Screen::Trial { index: 1 }));
        let file = results.join(format!(
            "miencap/sub-pilot/sub-pilot_ses-{session}_session.json"
        ));
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
        assert_eq!(json["pilot"], true, "{}", file.display());
        assert_eq!(json["participant_id"], "pilot");
    }
    // A pilot does not take a participant number from the study.
    let mut h = window(&protocol, &results, &stimuli);
    h.run();
    assert!(
        h.query_by_label_contains("assigned by the protocol's balanced scheme: image")
            .is_some()
    );
    drop(h);
    std::fs::remove_dir_all(&results).unwrap();
    std::fs::remove_dir_all(&stimuli).unwrap();
}

fn example(name: &str) -> protocols::Protocol {
    protocols::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../protocols/examples")
            .join(name),
    )
    .unwrap()
}

/// A protocol of another shape, clicked through like a participant would: no between factor,
/// factors that are not character/emotion/method, a choice scored against `animation` with
/// its options shuffled and lettered keys, a 5-point scale and a slider.
#[test]
fn a_study_with_a_slider_and_no_between_factor_is_clicked_through() {
    let protocol = example("style-uncanny.toml");
    let (results, stimuli) = (temp("uncanny"), temp("uncanny-stimuli"));
    write_stimuli(&stimuli, &protocol);
    let schedule = protocols::schedule(&protocol, protocol.randomization.seed, 0).unwrap();
    let mut h = window(&protocol, &results, &stimuli);
    h.run();
    start_and_begin(&mut h, "U01");
    h.run();
    let n = schedule.trials.len();
    for (index, trial) in schedule.trials.iter().enumerate() {
        assert_eq!(h.state().screen(), Some(&Screen::Trial { index }));
        let target = &trial.levels["animation"];
        let label = match target.as_str() {
            "keyframed" => "K By hand",
            _ => "C Motion capture",
        };
        h.get_by_label(label).click();
        h.run();
        h.get_all_by_label(&(index % 5 + 1).to_string())
            .next()
            .unwrap()
            .click();
        h.run();
        h.get_by_label("Continue").click();
        h.run();
        assert_eq!(
            h.state().screen(),
            Some(&Screen::Trial { index }),
            "the slider is required"
        );
        let slider =
            h.get_by_role_and_label(egui::accesskit::Role::Slider, "How eerie was the face?");
        let rect = slider.rect();
        let fraction = (index + 1) as f32 / (n + 1) as f32;
        let at = egui::pos2(rect.left() + fraction * rect.width(), rect.center().y);
        h.hover_at(at);
        h.drag_at(at);
        h.drop_at(at);
        h.run();
        h.get_by_label("Continue").click();
        h.run();
    }
    assert_eq!(h.state().screen(), Some(&Screen::End));
    let csv = results.join("style-uncanny/sub-U01/sub-U01_ses-1_trials.csv");
    assert_eq!(
        header_of(&csv),
        "study_id,app_version,protocol_sha256,participant_id,session_id,seed,is_practice,\
trial_index,trial_number,stimulus_set,stimulus_kind,stimulus_id,stim_file,stim_sha256,style,\
animation_source,technique,technique_correct,naturalness,eerie,rt_technique_s,rt_naturalness_s,\
rt_eeriness_s,stim_onset_s,frames_expected,frames_presented,trial_start_utc,status"
    );
    let rows = read_rows(&csv);
    assert_eq!(rows.len(), n);
    for (index, (r, trial)) in rows.iter().zip(&schedule.trials).enumerate() {
        assert_eq!(r["stimulus_id"], trial.stimulus_id);
        assert_eq!(r["animation_source"], trial.levels["animation"]);
        assert_eq!(r["technique"], trial.levels["animation"]);
        assert_eq!(r["technique_correct"], "1");
        assert_eq!(r["naturalness"], (index % 5 + 1).to_string());
        let eerie: f64 = r["eerie"].parse().unwrap();
        let expected = 100.0 * (index + 1) as f64 / (n + 1) as f64;
        assert!((eerie - expected).abs() < 0.5, "{eerie} vs {expected}");
        let time = |c: &str| r[c].parse::<f64>().unwrap();
        assert!(time("rt_technique_s") <= time("rt_naturalness_s"));
        assert!(time("rt_naturalness_s") <= time("rt_eeriness_s"));
    }
    // The participant's option order is in the session file.
    let session: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(results.join("style-uncanny/sub-U01/sub-U01_ses-1_session.json"))
            .unwrap(),
    )
    .unwrap();
    assert_eq!(
        session["schedule"]["option_orders"]["technique"],
        serde_json::json!(schedule.option_orders["technique"])
    );
    std::fs::remove_dir_all(&results).unwrap();
    std::fs::remove_dir_all(&stimuli).unwrap();
}

/// One 9-point question and a three-level between factor, by mouse and by digit keys.
#[test]
fn a_single_question_study_with_three_displays_is_clicked_through() {
    let protocol = example("display-intensity.toml");
    let (results, stimuli) = (temp("display"), temp("display-stimuli"));
    write_stimuli(&stimuli, &protocol);
    let schedule = protocols::schedule(&protocol, protocol.randomization.seed, 0).unwrap();
    assert_eq!(schedule.condition, "monitor");
    let mut h = window(&protocol, &results, &stimuli);
    h.run();
    assert!(
        h.query_by_label_contains("assigned by the protocol's balanced scheme: monitor")
            .is_some()
    );
    start_and_begin_in(&mut h, "D01", &protocol.texts);
    h.run();
    for index in 0..schedule.trials.len() {
        assert_eq!(h.state().screen(), Some(&Screen::Trial { index }));
        let rating = index % 9 + 1;
        if index % 2 == 0 {
            h.get_all_by_label(&rating.to_string())
                .next()
                .unwrap()
                .click();
            h.run();
            h.get_by_label(&protocol.texts.continue_label).click();
        } else {
            h.key_press(egui::Key::from_name(&rating.to_string()).unwrap());
            h.run();
            h.key_press(Key::Enter);
        }
        h.run();
    }
    assert_eq!(h.state().screen(), Some(&Screen::End));
    let csv = results.join("display-intensity/sub-D01/sub-D01_ses-1_trials.csv");
    assert_eq!(
        header_of(&csv),
        "study_id,app_version,protocol_sha256,participant_id,session_id,condition,seed,\
is_practice,trial_index,trial_number,stimulus_set,stimulus_kind,stimulus_id,stim_file,\
stim_sha256,speaker,expression,intensity,rt_intensity_s,stim_onset_s,frames_expected,\
frames_presented,trial_start_utc,status"
    );
    for (index, r) in read_rows(&csv).iter().enumerate() {
        assert_eq!(r["condition"], "monitor");
        assert!(r["stim_file"].starts_with("monitor/"));
        assert_eq!(r["intensity"], (index % 9 + 1).to_string());
    }
    std::fs::remove_dir_all(&results).unwrap();
    std::fs::remove_dir_all(&stimuli).unwrap();
}

/// Steps the window in real time until `done` holds (at most `limit` seconds).
fn wait_until(
    h: &mut Harness<'static, StudyApp>,
    limit: f64,
    done: impl Fn(&Harness<'static, StudyApp>) -> bool,
) {
    let started = std::time::Instant::now();
    while !done(h) {
        assert!(
            started.elapsed().as_secs_f64() < limit,
            "waited {limit} s in vain"
        );
        h.step();
        std::thread::sleep(std::time::Duration::from_millis(15));
    }
    h.step();
}

/// The Chinese example, driven only by the keyboard from consent to the end: instruction
/// pages, a fixation cross and an interval before each clip, looping clips, the screen after
/// the practice, and a trial left unanswered until its response window closes.
#[test]
fn a_chinese_study_with_a_timeline_is_run_by_keyboard_alone() {
    // The example's own timeline, with shorter waits so the test takes seconds.
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../protocols/examples/zh-expression.toml"),
    )
    .unwrap()
    .replace("iti_ms = 800", "iti_ms = 300")
    .replace("fixation_ms = 500", "fixation_ms = 300")
    .replace("timeout_ms = 6000", "timeout_ms = 1500");
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../protocols/examples/zh-expression.test.toml");
    let protocol = protocols::parse_bytes(&path, text.as_bytes()).unwrap();
    assert_eq!(
        protocol.texts.fonts.len(),
        1,
        "the font is found next to the protocol"
    );
    let (results, stimuli) = (temp("zh"), temp("zh-stimuli"));
    let schedule = protocols::schedule(&protocol, protocol.randomization.seed, 0).unwrap();
    write_clips(&stimuli, &protocol, &schedule);
    let mut h = window(&protocol, &results, &stimuli);
    h.run();
    enter_participant(&mut h, "Z01");
    h.get_by_label("Start session").click(); // the experimenter's last click
    h.run();
    assert!(h.query_by_label("我同意参加").is_some());
    // Enter leaves a screen once it has shown half a second (no double-press skipping).
    let read = |h: &mut Harness<'static, StudyApp>| {
        let shown = std::time::Instant::now();
        let before = h.state().screen().cloned();
        h.key_press(Key::Enter);
        h.step();
        assert_eq!(
            h.state().screen(),
            before.as_ref(),
            "an early Enter is ignored"
        );
        while shown.elapsed().as_secs_f64() < 0.55 {
            h.step();
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        h.key_press(Key::Enter);
    };
    read(&mut h);
    h.run();
    assert!(
        h.query_by_label_contains("请注视十字").is_some(),
        "instructions, page 1"
    );
    read(&mut h);
    h.run();
    assert!(
        h.query_by_label_contains("每题限时六秒").is_some(),
        "page 2"
    );
    read(&mut h);
    h.step(); // trials keep repainting (timeline, clips): step, do not settle
    let options = protocol.questions[0].option_names();
    let unanswered = 4; // this trial's window closes
    for (index, trial) in schedule.trials.iter().enumerate() {
        assert_eq!(h.state().screen(), Some(&Screen::Trial { index }));
        // The interval and the fixation come first: no question yet.
        assert!(h.query_by_label("这张脸表达的是哪种情绪？").is_none());
        wait_until(&mut h, 5.0, |h| {
            h.query_by_label("这张脸表达的是哪种情绪？").is_some()
        });
        if index == unanswered {
            wait_until(&mut h, 5.0, |h| {
                h.state().screen() != Some(&Screen::Trial { index })
            });
            continue;
        }
        let k = options
            .iter()
            .position(|o| o == &trial.levels["feeling"])
            .unwrap();
        for key in [format!("{}", k + 1), "3".to_owned()] {
            h.key_press(Key::from_name(&key).unwrap());
            h.step();
        }
        h.key_press(Key::Enter);
        h.step();
        h.step();
        if trial.is_practice {
            assert!(h.query_by_label("练习结束。正式实验现在开始。").is_some());
            read(&mut h);
            h.step();
        }
    }
    wait_until(&mut h, 5.0, |h| h.state().screen() == Some(&Screen::End));
    assert!(h.query_by_label("谢谢！实验结束。").is_some());
    let rows = read_rows(&results.join("zh-expression/sub-Z01/sub-Z01_ses-1_trials.csv"));
    assert_eq!(rows.len(), 9);
    for (index, r) in rows.iter().enumerate() {
        if index == unanswered {
            assert_eq!(r["status"], "timed_out");
            assert_eq!(
                (r["recognised"].as_str(), r["intensity"].as_str()),
                ("n/a", "n/a")
            );
        } else {
            assert_eq!(r["status"], "completed", "{r:?}");
            assert_eq!(r["recognised"], r["feeling"]);
            assert_eq!(r["recognised_correct"], "1");
            assert_eq!(r["intensity"], "3");
        }
    }
    // The consent is in the session file, with the text agreed to.
    let session: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(results.join("zh-expression/sub-Z01/sub-Z01_ses-1_session.json"))
            .unwrap(),
    )
    .unwrap();
    let agreed = format!("{}\n{}", protocol.texts.consent, protocol.texts.agree);
    assert_eq!(
        session["consent"]["text_sha256"],
        protocols::hex_sha256(agreed.as_bytes())
    );
    assert!(
        session["consent"]["given_utc"]
            .as_str()
            .unwrap()
            .starts_with("20")
    );
    std::fs::remove_dir_all(&results).unwrap();
    std::fs::remove_dir_all(&stimuli).unwrap();
}

/// The questionnaire pages as a participant fills them in: after the consent, a bad age is
/// refused with the protocol's message under the field, a good page goes on to the
/// instructions; after the last trial the debrief, then the end; the answers are in the
/// session's questionnaire CSV.
#[test]
fn questionnaires_are_filled_in_checked_and_stored() {
    let protocol = example("style-questionnaires.toml");
    let (results, stimuli) = (temp("questionnaires"), temp("questionnaires-stimuli"));
    write_stimuli(&stimuli, &protocol);
    let texts = &protocol.texts;
    let mut h = window(&protocol, &results, &stimuli);
    h.run();
    enter_participant(&mut h, "Q01");
    h.get_by_label("Start session").click();
    h.run();
    h.get_by_label(&texts.agree).click();
    h.run();
    assert_eq!(
        h.state().screen(),
        Some(&Screen::Questionnaire { index: 0 })
    );
    h.get_by_label("Your age in years").click();
    h.run();
    h.get_by_label("Your age in years").type_text("abc");
    h.run();
    h.get_by_label("Continue").click();
    h.run();
    assert_eq!(
        h.state().screen(),
        Some(&Screen::Questionnaire { index: 0 })
    );
    h.get_by_label("“abc” is not a number.");
    h.get_by_label("Please answer this question.");
    h.get_by_label("Your age in years").click();
    h.run();
    for _ in 0..3 {
        h.key_press(egui::Key::Backspace);
        h.run();
    }
    h.get_by_label("Your age in years").type_text("27");
    h.run();
    h.get_by_label("Prefer not to say").click();
    h.run();
    h.get_by_label("German").click();
    h.run();
    h.get_by_label("Continue").click();
    h.run();
    assert_eq!(h.state().screen(), Some(&Screen::Instructions));
    let csv = results.join("style-questionnaires/sub-Q01/sub-Q01_ses-1_questionnaire.csv");
    let rows = read_rows(&csv);
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0]["age"], "27");
    assert_eq!(rows[0]["sex"], "not_said");
    assert_eq!(rows[0]["languages"], "german");
    assert_eq!(rows[0]["comments"], "n/a");
    std::fs::remove_dir_all(&results).unwrap();
    std::fs::remove_dir_all(&stimuli).unwrap();
}

/// A session left locked by a study-app that was killed: the start is refused with the
/// reason, the setup screen offers the takeover, and once the experimenter ticks it the
/// session starts.
#[test]
fn a_lock_left_by_a_killed_study_app_is_offered_for_takeover() {
    let protocol = example("style-uncanny.toml");
    let (results, stimuli) = (temp("takeover"), temp("takeover-stimuli"));
    write_stimuli(&stimuli, &protocol);
    let dir = results.join("style-uncanny/sub-K01");
    std::fs::create_dir_all(&dir).unwrap();
    let mut child = std::process::Command::new("sleep")
        .arg("30")
        .spawn()
        .unwrap();
    let dead_pid = child.id();
    child.kill().unwrap();
    child.wait().unwrap();
    let left = study_app::storage::LockInfo {
        host: study_app::storage::host_name(),
        pid: dead_pid,
        started_utc: "2026-12-17T09:00:00Z".into(),
        app_version: "0.1.0".into(),
    };
    std::fs::write(
        dir.join("sub-K01_ses-1.lock"),
        serde_json::to_string(&left).unwrap(),
    )
    .unwrap();
    let mut h = window(&protocol, &results, &stimuli);
    h.run();
    enter_participant(&mut h, "K01");
    h.get_by_label("Start session").click();
    h.run();
    assert_eq!(h.state().screen(), None, "still on the setup screen");
    assert!(
        h.query_all_by_role(egui::accesskit::Role::Label)
            .any(|node| format!("{node:?}").contains("which is no longer running (it crashed")),
        "the refusal says why"
    );
    let offer = format!(
        "Take the session over from study-app pid {dead_pid} (since 2026-12-17T09:00:00Z), which is no longer running"
    );
    h.get_by_label(&offer).click();
    h.run();

    h.get_by_label("Start session").click();
    h.run();
    assert_eq!(h.state().screen(), Some(&Screen::Consent));
    std::fs::remove_dir_all(&results).unwrap();
    std::fs::remove_dir_all(&stimuli).unwrap();
}

/// The first start (`study-app` with no command, with a display): the stimuli are rendered
/// with a progress bar, then the window is the experimenter's setup screen, and the folder
/// holds the render's manifest. (Reduced here to the practice stimulus at 64 px.)
#[test]
fn the_first_start_renders_the_stimuli_then_opens_the_setup_screen() {
    use study_app::first_start::{FirstStart, has_stimuli, reduced_render};
    let protocol = protocols::miencap().unwrap();
    let results = temp("first-start-results");
    let stimuli = temp("first-start-stimuli");
    assert!(!has_stimuli(&stimuli));
    let mut render = reduced_render(stimuli.clone(), protocol.randomization.seed);
    render.size = 64;
    render.frames = 3;
    render.only = vec!["stimulus_set=practice".into()];
    let app = StudyApp::new(
        protocol.clone(),
        protocol.randomization.seed,
        results.clone(),
        stimuli.clone(),
    );
    let mut h = Harness::builder()
        .with_size(egui::vec2(1024.0, 768.0))
        .build_ui_state(
            |ui, first: &mut FirstStart| first.show(ui),
            FirstStart::new(app, Some(render)),
        );
    h.step();
    assert!(h.state().rendering());
    assert!(
        h.query_by_label_contains("Rendering the study's stimuli")
            .is_some(),
        "the progress screen is shown while rendering"
    );
    let started = std::time::Instant::now();
    while h.state().rendering() {
        assert!(started.elapsed().as_secs() < 300, "the render did not end");
        std::thread::sleep(std::time::Duration::from_millis(50));
        h.step();
    }
    h.run();
    assert!(
        h.query_by_label_contains("could not be rendered").is_none(),
        "the render failed"
    );
    assert!(h.state().app().is_some());
    assert!(
        h.query_by_label("Participant id").is_some(),
        "the setup screen"
    );
    assert!(
        h.query_by_label_contains("Stimuli: 2 files in").is_some()
            && h.query_by_label_contains("at 64 px").is_some(),
        "the setup screen says what the folder holds"
    );
    let text = std::fs::read_to_string(stimuli.join("manifest.json")).unwrap();
    let manifest =
        protocols::manifest::Manifest::parse(&stimuli.join("manifest.json"), &text).unwrap();
    assert_eq!(manifest.study_id, "miencap");
    assert_eq!(manifest.generator.as_ref().unwrap().size, 64);
    assert!(
        manifest
            .stimuli
            .iter()
            .all(|e| e.stimulus_id.starts_with("practice_")),
        "only the practice stimulus was asked for"
    );
    assert_eq!(manifest.stimuli.len(), 2, "its image and its clip");
    let _ = std::fs::remove_dir_all(&results);
    let _ = std::fs::remove_dir_all(&stimuli);
}

/// A study whose clips are picked by their names (the RAVDESS example and its committed
/// folder): the manifest `study-app stimuli` writes binds each trial to its clip, and a
/// session by keyboard shows all 28 and records each one's file.
#[test]
fn a_session_of_clips_picked_by_name_shows_each_bound_clip() {
    let protocol = example("ravdess-recognition.toml");
    let source = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/ravdess");
    let (results, stimuli) = (temp("ravdess"), temp("ravdess-stimuli"));
    for actor in ["Actor_01", "Actor_02"] {
        std::fs::create_dir_all(stimuli.join(actor)).unwrap();
        for entry in std::fs::read_dir(source.join(actor)).unwrap() {
            let entry = entry.unwrap();
            std::fs::copy(entry.path(), stimuli.join(actor).join(entry.file_name())).unwrap();
        }
    }
    let inventory = study_app::inventory::take(&protocol, &stimuli, &mut |_| {});
    assert!(inventory.problems.is_empty(), "{:?}", inventory.problems);
    study_app::inventory::write(&protocol, &stimuli, &inventory).unwrap();
    let mut h = window(&protocol, &results, &stimuli);
    h.run();
    start_and_begin(&mut h, "R01");
    h.run_steps(4);
    for index in 0..28 {
        assert_eq!(h.state().screen(), Some(&Screen::Trial { index }));
        // The clip plays (0.25 s) before the answers.
        let started = std::time::Instant::now();
        while started.elapsed().as_secs_f64() < 0.35 {
            h.step();
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        for key in [Key::Num2, Key::Num4, Key::Enter] {
            h.key_press(key);
            h.run_steps(2);
        }
    }
    let rows = read_rows(&results.join("ravdess-recognition/sub-R01/sub-R01_ses-1_trials.csv"));
    assert_eq!(rows.len(), 28);
    let mut shown = std::collections::BTreeSet::new();
    for row in &rows {
        let entry = inventory
            .entries
            .iter()
            .find(|e| e.stimulus_id == row["stimulus_id"])
            .unwrap();
        assert_eq!(row["stim_file"], entry.file);
        assert_eq!(row["stim_sha256"], entry.sha256);
        assert_eq!(row["frames_expected"], "6");
        assert_ne!(row["frames_presented"], "0");
        shown.insert(row["stim_file"].clone());
    }
    assert_eq!(shown.len(), 28, "every bound clip once");
    std::fs::remove_dir_all(&results).unwrap();
    std::fs::remove_dir_all(&stimuli).unwrap();
}

/// Copies `names` from this crate's `tests/data` into `dir/sub`.
fn copy_data(dir: &std::path::Path, sub: &str, names: &[&str]) {
    let data = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    std::fs::create_dir_all(dir.join(sub)).unwrap();
    for name in names {
        let from = data.join(name);
        let to = dir.join(sub).join(from.file_name().unwrap());
        std::fs::copy(&from, &to).unwrap_or_else(|e| panic!("{}: {e}", from.display()));
    }
}

/// Stimuli from elsewhere, one of each kind (`data/outside-stimuli.toml`): JPEG, WebP, a
/// 16-bit PNG, an H.264 MOV, a 4:4:4 MP4, an image sequence and RAVDESS clips picked by name.
/// The folder's two problems — the 4:4:4 clip (refused with its ffmpeg command) and a frame
/// missing from the sequence — are exactly what `study-app stimuli` lists, and no manifest is
/// written; once fixed, a session presents all eight, each rendered (wgpu) at its aspect ratio
/// in the same square area, letterboxed or pillarboxed, the 16-bit ramp dark to light.
#[test]
fn every_kind_of_outside_stimulus_is_checked_then_presented_letterboxed() {
    let data = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let protocol = protocols::load(&data.join("outside-stimuli.toml")).unwrap();
    let (results, dir) = (temp("outside-results"), temp("outside-stimuli"));
    copy_data(
        &dir,
        "images",
        &["face-64x48.jpg", "face-64x48.webp", "gray16-256x4.png"],
    );
    copy_data(&dir, "clips", &["clip-64x48.mov", "yuv444-32x32.mp4"]);
    copy_data(
        &dir,
        "sequence",
        &(1..=6)
            .filter(|n| *n != 3)
            .map(|n| format!("sequence/f_000{n}.png"))
            .collect::<Vec<_>>()
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    let ravdess: Vec<String> = std::fs::read_dir(data.join("ravdess/Actor_01"))
        .unwrap()
        .map(|e| {
            format!(
                "ravdess/Actor_01/{}",
                e.unwrap().file_name().to_string_lossy()
            )
        })
        .collect();
    copy_data(
        &dir,
        "ravdess/Actor_01",
        &ravdess.iter().map(String::as_str).collect::<Vec<_>>(),
    );

    let inventory = study_app::inventory::take(&protocol, &dir, &mut |_| {});
    let problems: Vec<String> = inventory.problems.iter().map(ToString::to_string).collect();
    assert_eq!(problems.len(), 2, "{problems:#?}");
    assert!(
        problems[0].starts_with("clips/yuv444-32x32.mp4: the clip is H.264 High 4:4:4")
            && problems[0].contains("ffmpeg -i in.mp4 -c:v libx264 -pix_fmt yuv420p"),
        "{problems:#?}"
    );
    assert!(
        problems[1].starts_with("sequence/f_####.png: ")
            && problems[1].contains("frame 3 is missing (the frames run from 1 to 6)"),
        "{problems:#?}"
    );
    assert!(study_app::inventory::write(&protocol, &dir, &inventory).is_err());
    assert!(!dir.join("manifest.json").exists());

    // Fixed: the clip converted by the command the refusal gives, the frame put back.
    std::fs::copy(
        data.join("yuv444-32x32-as-420.mp4"),
        dir.join("clips/yuv444-32x32.mp4"),
    )
    .unwrap();
    copy_data(&dir, "sequence", &["sequence/f_0003.png"]);
    let inventory = study_app::inventory::take(&protocol, &dir, &mut |_| {});
    assert!(inventory.problems.is_empty(), "{:?}", inventory.problems);
    assert_eq!(inventory.entries.len(), 8);
    assert!(inventory.unused.is_empty(), "{:?}", inventory.unused);
    let sequence = inventory
        .entries
        .iter()
        .find(|e| e.stimulus_id == "sequence")
        .unwrap();
    assert_eq!((sequence.frames, sequence.fps), (6, Some(12.0)));
    study_app::inventory::write(&protocol, &dir, &inventory).unwrap();

    let app = StudyApp::new(
        protocol.clone(),
        protocol.randomization.seed,
        results.clone(),
        dir.clone(),
    );
    let mut h = Harness::builder()
        .with_size(egui::vec2(1024.0, 768.0))
        .build_ui_state(|ui, app: &mut StudyApp| app.show(ui), app);
    h.run();
    start_and_begin(&mut h, "O01");
    // (stimulus id, picture width, height) in the fixed order of the sets.
    let expected = [
        ("jpeg", 64.0, 48.0),
        ("webp", 64.0, 48.0),
        ("png16", 256.0, 4.0),
        ("mov", 64.0, 48.0),
        ("h264", 32.0, 32.0),
        ("sequence", 48.0, 64.0),
        ("ravdess_neutral", 64.0, 48.0),
        ("ravdess_happy", 64.0, 48.0),
    ];
    for (index, (id, width, height)) in expected.into_iter().enumerate() {
        wait_until(&mut h, 10.0, |h| {
            h.state().screen() == Some(&Screen::Trial { index })
                && h.state().stimulus_rects().is_some()
        });
        h.step();
        let (area, picture) = h.state().stimulus_rects().unwrap();
        assert!(
            (area.width() - area.height()).abs() < 0.5,
            "{id}: a square area"
        );
        let aspect = picture.width() / picture.height();
        assert!(
            (aspect - width / height).abs() < 0.02 * (width / height),
            "{id}: {aspect} for {width} × {height}"
        );
        assert!(
            (picture.width() - area.width()).abs() < 0.5
                || (picture.height() - area.height()).abs() < 0.5,
            "{id}: fills the area on its long side"
        );
        assert!(
            area.contains_rect(picture.shrink(0.5))
                && (picture.center() - area.center()).length() < 0.5,
            "{id}: centred"
        );
        let frame = h.render().unwrap();
        let pixel = |x: f32, y: f32| *frame.get_pixel(x as u32, y as u32);
        // The screen just left of the area (nothing is drawn there).
        let background = pixel(area.left() - 4.0, area.center().y);
        let inside = pixel(picture.center().x, picture.center().y);
        if id != "png16" {
            assert_ne!(inside, background, "{id}: the picture is drawn");
        }
        // The bars of the area outside the picture are the screen's background.
        if picture.height() + 8.0 < area.height() {
            assert_eq!(
                pixel(area.center().x, area.top() + 2.0),
                background,
                "{id}: letterbox"
            );
        }
        if picture.width() + 8.0 < area.width() {
            assert_eq!(
                pixel(area.left() + 2.0, area.center().y),
                background,
                "{id}: pillarbox"
            );
        }
        if id == "png16" {
            // The 16-bit ramp: column x holds x·257, shown as 8-bit x.
            let y = picture.center().y;
            let left = pixel(picture.left() + picture.width() * 0.05, y);
            let right = pixel(picture.left() + picture.width() * 0.95, y);
            assert!(left.0[0] < 40 && right.0[0] > 215, "{left:?} … {right:?}");
        }
        h.key_press(Key::Num4);
        h.run_steps(2);
        h.key_press(Key::Enter);
        h.run_steps(2);
    }
    let rows = read_rows(&results.join("outside-stimuli/sub-O01/sub-O01_ses-1_trials.csv"));
    assert_eq!(rows.len(), 8);
    assert_eq!(rows[5]["stim_file"], "sequence/f_####.png");
    assert_eq!(rows[5]["frames_expected"], "6");
    assert_eq!(
        rows[6]["stim_file"],
        "ravdess/Actor_01/02-01-01-01-01-01-01.mp4"
    );
    std::fs::remove_dir_all(&results).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The display-intensity example with its timeline's stimulus size replaced.
fn sized_example(size: &str) -> protocols::Protocol {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../protocols/examples/display-intensity.toml");
    let text = std::fs::read_to_string(&path).unwrap().replacen(
        "[timeline]\nprogress = \"bar\"",
        &format!("[timeline]\nprogress = \"bar\"\n{size}"),
        1,
    );
    assert!(text.contains(size));
    protocols::parse_bytes(&path, text.as_bytes()).unwrap()
}

/// Stimulus sizes: in pixels the area is that many pixels; in degrees of visual angle a
/// session needs the lab machine's display profile (`results/display.toml`) — refused without
/// one, saying what to write — and the area is 2·d·tan(θ/2) of the screen's width in pixels.
#[test]
fn stimuli_are_sized_in_pixels_or_in_degrees_through_the_display_profile() {
    let screen = egui::vec2(1024.0, 768.0);
    let sized_window = |protocol: &protocols::Protocol, name: &str| {
        let (results, stimuli) = (
            temp(&format!("{name}-results")),
            temp(&format!("{name}-stimuli")),
        );
        write_stimuli(&stimuli, protocol);
        (results, stimuli)
    };
    let area_side =
        |protocol: &protocols::Protocol, results: &std::path::Path, stimuli: &std::path::Path| {
            let mut h = Harness::builder().with_size(screen).build_ui_state(
                |ui, app: &mut StudyApp| app.show(ui),
                StudyApp::new(
                    protocol.clone(),
                    protocol.randomization.seed,
                    results.to_path_buf(),
                    stimuli.to_path_buf(),
                ),
            );
            h.run();
            start_and_begin_in(&mut h, "P01", &protocol.texts);
            wait_until(&mut h, 5.0, |h| h.state().stimulus_rects().is_some());
            h.state().stimulus_rects().unwrap().0.width()
        };

    let pixels = sized_example("stimulus_px = 300");
    let (results, stimuli) = sized_window(&pixels, "px");
    assert!((area_side(&pixels, &results, &stimuli) - 300.0).abs() < 0.01);

    let degrees = sized_example("stimulus_degrees = 10");
    let (results, stimuli) = sized_window(&degrees, "deg");
    let mut h = window(&degrees, &results, &stimuli);
    h.run();
    enter_participant(&mut h, "P01");
    h.get_by_label("Start session").click();
    h.run();
    assert!(
        h.query_by_label_contains("needs its display profile: write")
            .is_some(),
        "refused without a profile"
    );
    assert_eq!(h.state().screen(), None);
    drop(h);
    std::fs::create_dir_all(&results).unwrap();
    std::fs::write(
        results.join("display.toml"),
        "width_cm = 53\nheight_cm = 30\ndistance_cm = 57\n",
    )
    .unwrap();
    let side = area_side(&degrees, &results, &stimuli);
    // 2 · 57 · tan(5°) = 9.9738 cm of a 53 cm screen 1024 px wide.
    let expected = 2.0 * 57.0 * (5.0f64).to_radians().tan() * 1024.0 / 53.0;
    // (egui places rectangles on a 1/16-point grid)
    assert!(
        (f64::from(side) - expected).abs() < 0.07,
        "{side} for {expected}"
    );
    let session: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(
            results.join("display-intensity/sub-P01/sub-P01_ses-1_session.json"),
        )
        .unwrap(),
    )
    .unwrap();
    assert_eq!(
        session["display"]["distance_cm"], 57.0,
        "recorded with the session"
    );
}

/// The setup screen times its paints and warns when the screen's refresh rate is not the one
/// the display profile expects (here the harness paints at 60 Hz).
#[test]
fn a_refresh_rate_other_than_the_profiles_is_warned_about() {
    let protocol = example("display-intensity.toml");
    for (expected, warned) in [(120, true), (60, false)] {
        let results = temp(&format!("refresh-{expected}"));
        std::fs::create_dir_all(&results).unwrap();
        std::fs::write(
            results.join("display.toml"),
            format!("width_cm = 53\nheight_cm = 30\ndistance_cm = 60\nrefresh_hz = {expected}\n"),
        )
        .unwrap();
        let mut h = Harness::builder()
            .with_size(egui::vec2(1024.0, 768.0))
            .with_step_dt(1.0 / 60.0)
            .build_ui_state(
                |ui, app: &mut StudyApp| app.show(ui),
                StudyApp::new(
                    protocol.clone(),
                    1,
                    results.clone(),
                    temp("refresh-stimuli"),
                ),
            );
        h.run_steps(80);
        assert_eq!(
            h.query_by_label_contains("this screen refreshes at 60.0 Hz")
                .is_some(),
            warned,
            "profile {expected} Hz"
        );
        assert_eq!(
            h.query_by_label_contains("Refresh rate 60.0 Hz, as the profile expects")
                .is_some(),
            !warned
        );
        std::fs::remove_dir_all(&results).unwrap();
    }
}
