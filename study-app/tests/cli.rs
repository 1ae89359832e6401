//! The `study-app` binary as a user runs it.
#![allow(clippy::unwrap_used)] // Test helpers: a failed unwrap is a failed test.

use std::process::Command;

/// The binary, as on a machine without a display (with one, no command opens the window).
fn study_app(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_study-app"))
        .args(args)
        .env_remove("DISPLAY")
        .output()
        .expect("study-app runs")
}

#[test]
fn default_run_checks_the_reference_study_and_plans_24_participants() {
    let out = study_app(&[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("1 practice + 91 main per participant"),
        "{text}"
    );
    let participants: Vec<&str> = text
        .lines()
        .filter(|l| l.starts_with("participant "))
        .collect();
    assert_eq!(participants.len(), 24, "{text}");
    assert!(
        text.contains("no display (DISPLAY is not set), so the session window does not open"),
        "{text}"
    );
    assert_eq!(
        participants
            .iter()
            .filter(|l| l.contains(" image "))
            .count(),
        12,
        "{text}"
    );
    assert_eq!(
        participants
            .iter()
            .filter(|l| l.contains(" video "))
            .count(),
        12,
        "{text}"
    );
    assert!(text.contains("participant  24"));
}

#[test]
fn plan_json_is_reproducible() {
    let a = study_app(&["plan", "--participants", "2", "--seed", "9", "--json"]);
    let b = study_app(&["plan", "--participants", "2", "--seed", "9", "--json"]);
    assert!(a.status.success());
    assert_eq!(a.stdout, b.stdout);
    let schedules: serde_json::Value = serde_json::from_slice(&a.stdout).unwrap();
    assert_eq!(schedules.as_array().unwrap().len(), 2);
    assert_eq!(schedules[0]["trials"].as_array().unwrap().len(), 92);
    assert_eq!(schedules[0]["generator"], "chacha20");
}

#[test]
fn a_bad_protocol_fails_with_its_location() {
    let dir = std::env::temp_dir().join(format!("mien-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.toml");
    let text =
        protocols::MIENCAP_PROTOCOL_TOML.replace("expected_trials = 91", "expected_trials = 90");
    std::fs::write(&path, text).unwrap();
    let out = study_app(&["check", "--protocol", path.to_str().unwrap()]);
    assert!(!out.status.success());
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(
        stderr.contains("bad.toml:") && stderr.contains("expected_trials = 90"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

fn example(name: &str) -> String {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../protocols/examples")
        .join(name)
        .to_string_lossy()
        .into_owned()
}

/// A results CSV as a reader sees it: one map of column → value per row.
fn rows(csv: &std::path::Path) -> Vec<std::collections::BTreeMap<String, String>> {
    protocols::record::rows_by_column(&std::fs::read_to_string(csv).unwrap()).unwrap()
}

/// `study-app check` of a protocol that must pass; its summary.
fn check(protocol: &str) -> String {
    let out = study_app(&["check", "--protocol", protocol]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// The header line of a CSV file.
fn header(csv: &std::path::Path) -> String {
    let text = std::fs::read_to_string(csv).unwrap();
    text.lines().next().unwrap().to_owned()
}

/// `study-app simulate` of `participants` on an example protocol into `out`; each
/// participant's rows.
fn simulate(
    protocol: &str,
    study: &str,
    participants: u32,
    out: &std::path::Path,
) -> Vec<Vec<std::collections::BTreeMap<String, String>>> {
    let n = participants.to_string();
    let out_arg = out.to_str().unwrap();
    let args = [
        "simulate",
        "--protocol",
        protocol,
        "--participants",
        &n,
        "--out",
        out_arg,
    ];
    let run = study_app(&args);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    (1..=participants)
        .map(|p| rows(&out.join(format!("{study}/sub-S{p:02}/sub-S{p:02}_ses-1_trials.csv"))))
        .collect()
}

fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let values: Vec<f64> = values.collect();
    values.iter().sum::<f64>() / values.len() as f64
}

/// The example without a between factor: checked, planned, and simulated with its own planted
/// effects (photoreal faces eerier and more natural, toons recognised less often) and its
/// inattentive participant 4 (one rating throughout, answered too fast).
#[test]
fn the_style_example_checks_plans_and_simulates_its_own_effects() {
    let protocol = example("style-uncanny.toml");
    let text = check(&protocol);
    assert!(
        text.contains("within  style      photoreal, stylized, toon"),
        "{text}"
    );
    assert!(
        text.contains("trials  0 practice + 12 main per participant"),
        "{text}"
    );
    let plan = study_app(&["plan", "--protocol", &protocol, "--participants", "3"]);
    assert!(plan.status.success());
    assert!(
        String::from_utf8(plan.stdout)
            .unwrap()
            .contains("participant   3  n/a    12 trials")
    );

    let out = std::env::temp_dir().join(format!("mien-cli-uncanny-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let sessions = simulate(&protocol, "style-uncanny", 16, &out);
    assert_eq!(
        header(&out.join("style-uncanny/sub-S01/sub-S01_ses-1_trials.csv")),
        "study_id,app_version,protocol_sha256,participant_id,session_id,seed,is_practice,\
trial_index,trial_number,stimulus_set,stimulus_kind,stimulus_id,stim_file,stim_sha256,style,\
animation_source,technique,technique_correct,naturalness,eerie,rt_technique_s,rt_naturalness_s,\
rt_eeriness_s,stim_onset_s,frames_expected,frames_presented,trial_start_utc,status"
    );
    let all: Vec<_> = sessions.into_iter().flatten().collect();
    let attentive: Vec<_> = all
        .iter()
        .filter(|r| r["participant_id"] != "S04")
        .collect();
    let by_style = |style: &str, column: &str| {
        mean(
            attentive
                .iter()
                .filter(|r| r["style"] == style)
                .map(|r| r[column].parse::<f64>().unwrap()),
        )
    };
    assert!(by_style("photoreal", "eerie") > by_style("stylized", "eerie") + 25.0);
    assert!(by_style("photoreal", "naturalness") > by_style("stylized", "naturalness") + 0.6);
    assert!(
        by_style("stylized", "technique_correct") > by_style("toon", "technique_correct") + 0.15
    );
    // Every slider answer is a position in 0..100, not a scale point.
    assert!(attentive.iter().any(|r| r["eerie"].contains('.')));
    assert!(
        all.iter()
            .all(|r| (0.0..=100.0).contains(&r["eerie"].parse::<f64>().unwrap()))
    );
    let careless: Vec<_> = all
        .iter()
        .filter(|r| r["participant_id"] == "S04")
        .collect();
    assert_eq!(careless.len(), 12);
    assert!(
        careless
            .iter()
            .all(|r| r["naturalness"] == careless[0]["naturalness"])
    );
    assert!(careless.iter().all(|r| r["eerie"] == careless[0]["eerie"]));
    assert!(
        careless
            .iter()
            .all(|r| r["rt_technique_s"].parse::<f64>().unwrap() < 0.3)
    );
    // The same seed gives the same bytes.
    let again = out.join("again");
    simulate(&protocol, "style-uncanny", 16, &again);
    let file = "style-uncanny/sub-S07/sub-S07_ses-1_trials.csv";
    assert_eq!(
        std::fs::read(out.join(file)).unwrap(),
        std::fs::read(again.join(file)).unwrap()
    );
    std::fs::remove_dir_all(&out).unwrap();
}

/// The example with one 9-point question and three displays between participants: the
/// displays alternate, the neutral expression is rated lower, as its table plants.
#[test]
fn the_display_example_checks_plans_and_simulates_its_own_effects() {
    let protocol = example("display-intensity.toml");
    let text = check(&protocol);
    assert!(
        text.contains("between display    monitor, headset, phone (alternating)"),
        "{text}"
    );
    let plan = study_app(&["plan", "--protocol", &protocol, "--participants", "3"]);
    assert!(plan.status.success());
    let plan = String::from_utf8(plan.stdout).unwrap();
    for (n, display) in ["monitor", "headset", "phone"].iter().enumerate() {
        let line = format!("participant {:>3}  {display:<6} 12 trials", n + 1);
        assert!(plan.contains(&line), "{line:?} in {plan}");
    }
    let out = std::env::temp_dir().join(format!("mien-cli-display-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let sessions = simulate(&protocol, "display-intensity", 9, &out);
    assert_eq!(
        header(&out.join("display-intensity/sub-S01/sub-S01_ses-1_trials.csv")),
        "study_id,app_version,protocol_sha256,participant_id,session_id,condition,seed,\
is_practice,trial_index,trial_number,stimulus_set,stimulus_kind,stimulus_id,stim_file,\
stim_sha256,speaker,expression,intensity,rt_intensity_s,stim_onset_s,frames_expected,\
frames_presented,trial_start_utc,status"
    );
    for (p, session) in sessions.iter().enumerate() {
        let display = ["monitor", "headset", "phone"][p % 3];
        assert!(session.iter().all(|r| r["condition"] == display));
    }
    let all: Vec<_> = sessions.into_iter().flatten().collect();
    let by = |expression: &str| {
        mean(
            all.iter()
                .filter(|r| r["expression"] == expression)
                .map(|r| r["intensity"].parse::<f64>().unwrap()),
        )
    };
    assert!(
        by("smile") > by("neutral") + 3.0,
        "{} {}",
        by("smile"),
        by("neutral")
    );
    assert!(
        all.iter()
            .all(|r| (1..=9).contains(&r["intensity"].parse::<i64>().unwrap()))
    );
    std::fs::remove_dir_all(&out).unwrap();
}

/// The Chinese example's timeline in simulation: participant 3 answers too slowly, so every one
/// of their trials ends with its response window and says `timed_out`; the others complete.
#[test]
fn a_simulated_timeout_writes_timed_out_rows() {
    let protocol = example("zh-expression.toml");
    let out = std::env::temp_dir().join(format!("mien-cli-zh-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let sessions = simulate(&protocol, "zh-expression", 4, &out);
    for (p, session) in sessions.iter().enumerate() {
        assert_eq!(session.len(), 9);
        for r in session {
            if p == 2 {
                assert_eq!(r["status"], "timed_out", "{r:?}");
                assert_eq!(r["recognised"], "n/a");
                assert_eq!(r["rt_recognised_s"], "n/a");
            } else {
                assert_eq!(r["status"], "completed", "{r:?}");
                let rt: f64 = r["rt_intensity_s"].parse().unwrap();
                assert!(rt < 6.0, "answered inside the 6 s window: {rt}");
            }
        }
    }
    std::fs::remove_dir_all(&out).unwrap();
}

/// The assignment sheet for several computers: each participant number's condition, as
/// `plan` assigns it, with blank columns to fill in.
#[test]
fn the_assignment_sheet_equals_plans_conditions() {
    let sheet = study_app(&["plan", "--participants", "8", "--csv"]);
    assert!(
        sheet.status.success(),
        "{}",
        String::from_utf8_lossy(&sheet.stderr)
    );
    let plan = study_app(&["plan", "--participants", "8", "--json"]);
    let schedules: Vec<serde_json::Value> = serde_json::from_slice(&plan.stdout).unwrap();
    let mut reader = csv::Reader::from_reader(sheet.stdout.as_slice());
    assert_eq!(
        reader.headers().unwrap().iter().collect::<Vec<_>>(),
        [
            "participant_number",
            "condition",
            "condition_label",
            "participant_id",
            "computer",
            "date"
        ]
    );
    let rows: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), 8);
    for (row, schedule) in rows.iter().zip(&schedules) {
        let number = schedule["participant_index"].as_u64().unwrap() + 1;
        assert_eq!(row[0], number.to_string());
        assert_eq!(&row[1], schedule["condition"].as_str().unwrap());
        assert!(!row[2].is_empty(), "the condition's label");
        assert_eq!(&row[3], "");
    }
}

/// Stimuli made elsewhere: `study-app stimuli` lists exactly what is wrong with a folder (a
/// missing file, a file that is not an image, a file the protocol never names) and writes no
/// manifest; once fixed, it writes one that a session's check accepts.
#[test]
fn a_folder_of_outside_stimuli_is_checked_and_gets_a_manifest() {
    let protocol = example("display-intensity.toml");
    let dir = std::env::temp_dir().join(format!("mien-outside-stimuli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let png = |path: &std::path::Path, shade: u8| {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        image::RgbaImage::from_pixel(48, 32, image::Rgba([shade, shade, shade, 255]))
            .save(path)
            .unwrap();
    };
    let mut named = 0;
    for display in ["monitor", "headset", "phone"] {
        for speaker in ["a", "b"] {
            for expression in ["smile", "frown", "neutral"] {
                png(
                    &dir.join(format!("{display}/{speaker}_{expression}.png")),
                    named * 10,
                );
                named += 1;
            }
        }
    }
    std::fs::remove_file(dir.join("phone/b_frown.png")).unwrap();
    std::fs::write(dir.join("headset/a_smile.png"), b"not a png").unwrap();
    std::fs::write(dir.join("notes.txt"), b"render settings").unwrap();
    let dir_arg = dir.to_str().unwrap();
    let refused = study_app(&["--protocol", &protocol, "stimuli", "--stimuli", dir_arg]);
    let out = String::from_utf8_lossy(&refused.stdout);
    let err = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(1), "{out}{err}");
    assert!(
        out.contains(
            "16 file(s) the protocol names are ready (16 image(s), 0 clip(s)); 2 problem(s)"
        ),
        "{out}"
    );
    assert!(
        out.contains("problem: phone/b_frown.png: missing (named by b_frown)"),
        "{out}"
    );
    assert!(out.contains("problem: headset/a_smile.png: "), "{out}");
    assert!(
        out.contains("not named by the protocol (left alone): notes.txt"),
        "{out}"
    );
    assert_eq!(out.matches("problem: ").count(), 2, "{out}");
    assert!(
        !dir.join("manifest.json").exists(),
        "no manifest while files are missing"
    );
    png(&dir.join("phone/b_frown.png"), 200);
    png(&dir.join("headset/a_smile.png"), 210);
    let checked = study_app(&[
        "--protocol",
        &protocol,
        "stimuli",
        "--stimuli",
        dir_arg,
        "--check",
    ]);
    assert!(
        checked.status.success(),
        "{}",
        String::from_utf8_lossy(&checked.stdout)
    );
    assert!(
        !dir.join("manifest.json").exists(),
        "--check writes nothing"
    );
    let written = study_app(&["--protocol", &protocol, "stimuli", "--stimuli", dir_arg]);
    assert!(
        written.status.success(),
        "{}",
        String::from_utf8_lossy(&written.stdout)
    );
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["stimuli"].as_array().unwrap().len(), 18);
    assert_eq!(manifest["stimuli"][0]["labels"]["display"], "monitor");
    // A session's start accepts it: simulate checks every schedule against the manifest.
    let results = dir.join("results");
    let run = study_app(&[
        "--protocol",
        &protocol,
        "simulate",
        "--participants",
        "3",
        "--stimuli",
        dir_arg,
        "--out",
        results.to_str().unwrap(),
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// RAVDESS-named clips (`data/make_ravdess_names.sh`) picked by the example protocol's
/// pattern: a missing repetition and a third one crowding a cell are the only problems, the
/// calm, second-statement, full-AV and strong clips are passed over with their reasons; once
/// fixed the manifest binds every stimulus id to its clip, and sessions record those files.
#[test]
fn ravdess_named_clips_are_selected_by_their_names() {
    let protocol = example("ravdess-recognition.toml");
    let source = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/ravdess");
    let dir = std::env::temp_dir().join(format!("mien-ravdess-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    for actor in ["Actor_01", "Actor_02"] {
        std::fs::create_dir_all(dir.join(actor)).unwrap();
        for entry in std::fs::read_dir(source.join(actor)).unwrap() {
            let entry = entry.unwrap();
            std::fs::copy(entry.path(), dir.join(actor).join(entry.file_name())).unwrap();
        }
    }
    let missing = dir.join("Actor_02/02-01-05-01-01-02-02.mp4");
    let extra = dir.join("Actor_01/02-01-04-01-01-03-01.mp4");
    std::fs::rename(&missing, &extra).unwrap();
    let dir_arg = dir.to_str().unwrap();
    let refused = study_app(&["--protocol", &protocol, "stimuli", "--stimuli", dir_arg]);
    let out = String::from_utf8_lossy(&refused.stdout);
    assert_eq!(refused.status.code(), Some(1), "{out}");
    assert_eq!(out.matches("problem: ").count(), 2, "{out}");
    assert!(
        out.contains("problem: set `ravdess`, emotion=angry, actor=02: no file matching `Actor_{actor}/{modality}-{channel}-{emotion}-{intensity}-{statement}-{repetition}-{actor}.mp4` for angry_02_2 (it has only Actor_02/02-01-05-01-01-01-02.mp4)"),
        "{out}"
    );
    assert!(
        out.contains(
            "problem: set `ravdess`, emotion=sad, actor=01: 3 files where the set takes 2"
        ),
        "{out}"
    );
    for why in [
        "Actor_01/02-01-02-01-01-01-01.mp4 (`02` is not one of the codes of {emotion})",
        "Actor_01/02-01-03-01-02-01-01.mp4 (statement is `dogs`, not `kids`)",
        "Actor_01/01-01-03-01-01-01-01.mp4 (modality is `audio-video`, not `video-only`)",
        "Actor_01/02-01-05-02-01-01-01.mp4 (intensity is `strong`, not `normal`)",
    ] {
        assert!(out.contains(why), "{why} in {out}");
    }
    assert!(!dir.join("manifest.json").exists());
    std::fs::rename(&extra, &missing).unwrap();
    let written = study_app(&["--protocol", &protocol, "stimuli", "--stimuli", dir_arg]);
    let out = String::from_utf8_lossy(&written.stdout);
    assert!(written.status.success(), "{out}");
    assert!(
        out.contains(
            "28 file(s) the protocol names are ready (0 image(s), 28 clip(s)); 0 problem(s)"
        ),
        "{out}"
    );
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap();
    let entries = manifest["stimuli"].as_array().unwrap();
    assert_eq!(entries.len(), 28);
    let angry = entries
        .iter()
        .find(|e| e["stimulus_id"] == "angry_02_2")
        .unwrap();
    assert_eq!(angry["file"], "Actor_02/02-01-05-01-01-02-02.mp4");
    assert_eq!(angry["labels"]["repetition"], "02");
    assert_eq!(angry["labels"]["modality"], "video-only");
    let results = dir.join("results");
    let run = study_app(&[
        "--protocol",
        &protocol,
        "simulate",
        "--participants",
        "2",
        "--stimuli",
        dir_arg,
        "--out",
        results.to_str().unwrap(),
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let recorded = rows(&results.join("ravdess-recognition/sub-S02/sub-S02_ses-1_trials.csv"));
    assert_eq!(recorded.len(), 28);
    for row in &recorded {
        let entry = entries
            .iter()
            .find(|e| e["stimulus_id"] == row["stimulus_id"].as_str())
            .unwrap();
        assert_eq!(
            entry["file"],
            row["stim_file"].as_str(),
            "the bound file is recorded"
        );
        assert_eq!(entry["sha256"], row["stim_sha256"].as_str());
    }
    // The codes edited after the manifest was written (happy and sad swapped): the manifest
    // would show one as the other, so no session starts on it.
    let swapped = dir.join("swapped.toml");
    std::fs::write(
        &swapped,
        std::fs::read_to_string(&protocol).unwrap().replacen(
            "\"03\" = \"happy\", \"04\" = \"sad\"",
            "\"03\" = \"sad\", \"04\" = \"happy\"",
            1,
        ),
    )
    .unwrap();
    let stale = study_app(&[
        "--protocol",
        swapped.to_str().unwrap(),
        "simulate",
        "--participants",
        "1",
        "--stimuli",
        dir_arg,
        "--out",
        dir.join("stale").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&stale.stderr);
    assert_eq!(stale.status.code(), Some(1), "{err}");
    assert!(err.contains("the protocol changed after the manifest was written. Write it again with `study-app stimuli`"), "{err}");
    assert!(
        !dir.join("stale/ravdess-recognition").exists(),
        "no session written"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
