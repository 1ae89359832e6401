//! An A/B preference session in the window: the example of EMOTE's shape with real (tiny)
//! H.264 clips, both members of each pair shown side by side at equal size, answered by mouse
//! and by keyboard alone; every row holds both members with their places and the chosen level.
#![allow(clippy::unwrap_used)] // Test code: a failed unwrap is a failed test.

use std::path::{Path, PathBuf};

use egui::Key;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use study_app::gui::StudyApp;
use study_app::session::Screen;

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mien-pairs-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn example() -> protocols::Protocol {
    protocols::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../protocols/examples/ab-preference.toml"),
    )
    .unwrap()
}

/// A 12-frame 32 × 32 clip per stimulus of participant 1's pairs (each a different grey, so
/// the members differ), and their manifest.
fn write_clips(dir: &Path, protocol: &protocols::Protocol) {
    let schedule = protocols::schedule(protocol, protocol.randomization.seed, 0).unwrap();
    let mut stimuli: Vec<protocols::manifest::StimulusEntry> = Vec::new();
    for trial in &schedule.trials {
        for (file, id) in trial.files().into_iter().zip(trial.stimulus_ids()) {
            if stimuli.iter().any(|s| s.file == file) {
                continue;
            }
            let path = dir.join(file);
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            let shade = (stimuli.len() * 5 % 200) as u8 + 30;
            let frames: Vec<Vec<u8>> = (0..12u8).map(|f| vec![shade + f; 32 * 32 * 3]).collect();
            std::fs::write(
                &path,
                stimuli_gen::video::encode_mp4(&frames, 32, 24.0, None).unwrap(),
            )
            .unwrap();
            stimuli.push(protocols::manifest::StimulusEntry {
                stimulus_id: id.to_owned(),
                labels: Default::default(),
                file: file.to_owned(),
                sha256: study_app::hash::sha256_file(&path).unwrap(),
                frames: 12,
                fps: Some(24.0),
                duration_s: Some(0.5),
                apex_frame: Some(6),
                audio: None,
            });
        }
    }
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

fn window(
    protocol: &protocols::Protocol,
    results: &Path,
    stimuli: &Path,
) -> Harness<'static, StudyApp> {
    let app = StudyApp::new(
        protocol.clone(),
        protocol.randomization.seed,
        results.to_path_buf(),
        stimuli.to_path_buf(),
    );
    Harness::builder()
        .with_size(egui::vec2(1024.0, 900.0))
        .build_ui_state(|ui, app: &mut StudyApp| app.show(ui), app)
}

/// Steps frames (10 ms apart in wall time, as the clips play on the system clock) until `done`.
fn wait_until(
    h: &mut Harness<'static, StudyApp>,
    done: impl Fn(&Harness<'static, StudyApp>) -> bool,
) {
    for _ in 0..500 {
        if done(h) {
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
        h.step();
    }
    panic!("timed out waiting");
}

fn begin(h: &mut Harness<'static, StudyApp>, id: &str) {
    h.run();
    h.get_by_label("Participant id").click();
    h.run();
    h.get_by_label("Participant id").type_text(id);
    h.run();
    h.get_by_label("Start session").click();
    h.run();
    let texts = protocols::texts::Texts::default();
    h.get_by_label(&texts.agree).click();
    h.run();
    h.get_by_label(&texts.begin).click();
    // Playing clips keep asking for frames, so the harness steps rather than settles.
    h.run_steps(4);
}

fn rows(csv: &Path) -> Vec<std::collections::BTreeMap<String, String>> {
    protocols::record::rows_by_column(&std::fs::read_to_string(csv).unwrap()).unwrap()
}

/// Both clips of the trial on screen: two areas of equal size side by side, each with its
/// first frame.
fn both_members_shown(h: &Harness<'static, StudyApp>) -> bool {
    let Some(rects) = h.state().pair_rects() else {
        return false;
    };
    let [(left, _), (right, _)] = rects.as_slice() else {
        return false;
    };
    assert_eq!(left.size(), right.size(), "equal size");
    assert!(right.left() > left.right(), "side by side");
    assert!((left.top() - right.top()).abs() < 0.5, "on one row");
    true
}

#[test]
fn an_ab_session_is_answered_by_mouse_with_both_clips_side_by_side() {
    let protocol = example();
    let (results, stimuli) = (temp("mouse"), temp("mouse-stimuli"));
    write_clips(&stimuli, &protocol);
    let schedule = protocols::schedule(&protocol, protocol.randomization.seed, 0).unwrap();
    let mut h = window(&protocol, &results, &stimuli);
    begin(&mut h, "M01");
    let labels = ["1 Left", "2 Right", "3 No preference"];
    for (index, _) in schedule.trials.iter().enumerate() {
        assert_eq!(h.state().screen(), Some(&Screen::Trial { index }));
        wait_until(&mut h, both_members_shown);
        h.get_by_label(labels[index % 3]).click();
        h.run_steps(2);
        h.get_by_label("Continue").click();
        h.run_steps(2);
    }
    assert_eq!(h.state().screen(), Some(&Screen::End));
    let rows = rows(&results.join("ab-preference/sub-M01/sub-M01_ses-1_trials.csv"));
    assert_eq!(rows.len(), schedule.trials.len());
    for (index, (row, trial)) in rows.iter().zip(&schedule.trials).enumerate() {
        let pair = trial.pair.as_ref().unwrap();
        assert_eq!(row["a_stimulus_id"], pair.a.stimulus_id);
        assert_eq!(row["b_stim_file"], pair.b.stim_file);
        assert_eq!(row["a_level"], pair.a.level);
        assert_eq!(row["pair_layout"], "side_by_side");
        assert_eq!(row["a_stim_sha256"].len(), 64, "the member's hash");
        let (place, level) = match index % 3 {
            0 => ("a", pair.a.level.as_str()),
            1 => ("b", pair.b.level.as_str()),
            _ => ("tie", "tie"),
        };
        assert_eq!(row["natural"], place);
        assert_eq!(row["natural_level"], level);
        // Both clips started on the same tick: their first frames within one 24 fps frame.
        let difference: f64 = row["pair_onset_difference_ms"].parse().unwrap();
        assert!(difference.abs() < 1000.0 / 24.0, "{difference} ms");
    }
    drop(h);
    std::fs::remove_dir_all(&results).unwrap();
    std::fs::remove_dir_all(&stimuli).unwrap();
}

#[test]
fn an_ab_session_is_answered_by_keyboard_alone() {
    let protocol = example();
    let (results, stimuli) = (temp("keys"), temp("keys-stimuli"));
    write_clips(&stimuli, &protocol);
    let schedule = protocols::schedule(&protocol, protocol.randomization.seed, 0).unwrap();
    let mut h = window(&protocol, &results, &stimuli);
    begin(&mut h, "K01");
    let keys = [
        Key::ArrowLeft,
        Key::ArrowRight,
        Key::ArrowDown,
        Key::Num1,
        Key::Num2,
        Key::Num3,
    ];
    for (index, _) in schedule.trials.iter().enumerate() {
        wait_until(&mut h, both_members_shown);
        h.key_press(keys[index % keys.len()]);
        h.run_steps(2);
        h.key_press(Key::Enter);
        h.run_steps(2);
    }
    assert_eq!(h.state().screen(), Some(&Screen::End));
    let rows = rows(&results.join("ab-preference/sub-K01/sub-K01_ses-1_trials.csv"));
    let answers: Vec<&str> = rows.iter().map(|r| r["natural"].as_str()).collect();
    let expected: Vec<&str> = (0..rows.len()).map(|i| ["a", "b", "tie"][i % 3]).collect();
    assert_eq!(answers, expected);
    drop(h);
    std::fs::remove_dir_all(&results).unwrap();
    std::fs::remove_dir_all(&stimuli).unwrap();
}

/// Sequential clip pairs: the first clip plays alone under "A", a 100 ms blank, then the second
/// under "B"; the questions come with the second, and the row's onset difference is the first
/// clip's length (0.5 s) plus the gap.
#[test]
fn sequential_clip_pairs_play_one_after_the_other() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../protocols/examples/ab-preference.toml"),
    )
    .unwrap()
    .replace(
        "against = \"ours\" }",
        "against = \"ours\", layout = \"sequential\", gap_ms = 100 }",
    )
    .replace(
        "{ identical = true }",
        "{ identical = true, layout = \"sequential\", gap_ms = 100 }",
    )
    .replace(
        "better = \"truth\" }",
        "better = \"truth\", layout = \"sequential\", gap_ms = 100 }",
    );
    let protocol = protocols::parse_bytes(Path::new("sequential.toml"), text.as_bytes()).unwrap();
    let (results, stimuli) = (temp("sequential"), temp("sequential-stimuli"));
    write_clips(&stimuli, &protocol);
    let mut h = window(&protocol, &results, &stimuli);
    begin(&mut h, "Q01");
    for index in 0..3 {
        assert_eq!(h.state().screen(), Some(&Screen::Trial { index }));
        // One square at a time, never two.
        wait_until(&mut h, |h| {
            h.state().pair_rects().is_some_and(|r| {
                assert_eq!(r.len(), 1);
                true
            })
        });
        wait_until(&mut h, |h| h.query_by_label("1 A").is_some());
        h.key_press(Key::Num1);
        h.run_steps(2);
        h.key_press(Key::Enter);
        h.run_steps(2);
    }
    let rows = rows(&results.join("ab-preference/sub-Q01/sub-Q01_ses-1_trials.csv"));
    assert_eq!(rows.len(), 3);
    for row in &rows {
        assert_eq!(row["pair_layout"], "sequential");
        assert_eq!(row["natural"], "a");
        let difference: f64 = row["pair_onset_difference_ms"].parse().unwrap();
        assert!((590.0..900.0).contains(&difference), "{difference} ms");
    }
    drop(h);
    std::fs::remove_dir_all(&results).unwrap();
    std::fs::remove_dir_all(&stimuli).unwrap();
}
