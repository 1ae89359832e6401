//! Online data through the lab's analysis: four participants take the reference protocol
//! through the study server's HTTP API (as the participant page does: each trial whole, its
//! answers timed from the onset), `study-app export` writes the database as the lab's results,
//! and `analysis report` reports them like lab sessions — every participant, every row, both
//! conditions.
#![allow(clippy::unwrap_used)] // Test code: a failed unwrap is a failed test.

use std::path::{Path, PathBuf};

use serde_json::{Value, json};

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mien-online-e2e-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Stand-in stimuli (16² PNGs, 8-frame clips) for the first `slots` schedules, with their
/// manifest.
fn stand_ins(dir: &Path, protocol: &protocols::Protocol, slots: u32) {
    let mut stimuli: Vec<protocols::manifest::StimulusEntry> = Vec::new();
    for slot in 0..slots {
        for trial in protocols::schedule(protocol, protocol.randomization.seed, slot)
            .unwrap()
            .trials
        {
            if stimuli.iter().any(|s| s.file == trial.stim_file) {
                continue;
            }
            let path = dir.join(&trial.stim_file);
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            let clip = trial.stim_file.ends_with(".mp4");
            if clip {
                let frames = vec![vec![90u8; 32 * 32 * 3]; 8];
                let mp4 = stimuli_gen::video::encode_mp4(&frames, 32, 24.0, None).unwrap();
                std::fs::write(&path, mp4).unwrap();
            } else {
                image::RgbaImage::from_pixel(16, 16, image::Rgba([200, 180, 160, 255]))
                    .save(&path)
                    .unwrap();
            }
            stimuli.push(protocols::manifest::StimulusEntry {
                stimulus_id: trial.stimulus_id.clone(),
                labels: trial.levels.clone(),
                file: trial.stim_file.clone(),
                sha256: protocols::hex_sha256(&std::fs::read(&path).unwrap()),
                frames: if clip { 8 } else { 1 },
                fps: clip.then_some(24.0),
                duration_s: clip.then_some(8.0 / 24.0),
                apex_frame: None,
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
        serde_json::to_string(&manifest).unwrap(),
    )
    .unwrap();
}

/// One participant's session through the API: every screen's button, each trial's questions
/// answered (varying with the participant and the trial) and Continue.
fn take_part(agent: &ureq::Agent, base: &str, study: &Value, participant: usize) {
    let post = |path: &str, body: Value| -> Value {
        let mut response = agent
            .post(format!("{base}{path}"))
            .send_json(&body)
            .unwrap();
        assert_eq!(response.status().as_u16(), 200);
        response.body_mut().read_json().unwrap()
    };
    let mut view = post(
        "/api/sessions",
        json!({ "link": { "PROLIFIC_PID": format!("p{participant}") } }),
    );
    let events = format!("/api/sessions/{}/events", view["token"].as_str().unwrap());
    let questions = study["questions"].as_array().unwrap();
    while view["screen"] != "end" {
        let event = if view["screen"] == "trial" {
            let k = view["index"].as_u64().unwrap() as usize + participant;
            let inputs: Vec<Value> = questions
                .iter()
                .enumerate()
                .map(|(i, q)| {
                    let value = match q["kind"].as_str().unwrap() {
                        "choice" => {
                            let options = q["options"].as_array().unwrap();
                            json!({ "option": options[k % options.len()]["name"] })
                        }
                        "scale" => {
                            let (min, max) = (q["min"].as_i64().unwrap(), q["max"].as_i64().unwrap());
                            json!({ "point": min + (3 * k as i64 + i as i64) % (max - min + 1) })
                        }
                        _ => json!({ "position": q["min"] }),
                    };
                    json!({ "kind": "answer", "question": i, "value": value, "at_ms": 500.0 + 37.0 * (k % 11) as f64 })
                })
                .collect();
            json!({ "event": "trial", "index": view["index"], "inputs": inputs, "end": { "kind": "continue", "at_ms": 2000.0 } })
        } else {
            json!({ "event": "continue" })
        };
        view = post(&events, event);
    }
    assert_eq!(view["stored"], view["trials"]);
}

#[test]
fn online_sessions_exported_are_reported_like_lab_sessions() {
    let protocol = protocols::miencap().unwrap();
    let dir = temp("report");
    stand_ins(&dir.join("stimuli"), &protocol, 4);
    let options = study_app::online::ServeOptions {
        seed: protocol.randomization.seed,
        stimuli: dir.join("stimuli"),
        database: dir.join("study.sqlite"),
        completion_url: None,
        completed_code: "DONE".into(),
        declined_code: "NO".into(),
        failed_code: "FAILED".into(),
        preload_code: "SLOW".into(),
        participant_parameter: Some("PROLIFIC_PID".into()),
        resume: study_app::online::ResumePolicy::Allow,
        slot_timeout_s: 1800.0,
        admin_token: "t".repeat(32),
    };
    let study = study_app::online::Study::open(protocol.clone(), options).unwrap();
    let (sender, receiver) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        study_app::online::serve(study, "127.0.0.1:0".parse().unwrap(), |bound| {
            sender.send(bound).unwrap();
        })
        .unwrap();
    });
    let base = format!("http://{}", receiver.recv().unwrap());
    let agent = ureq::Agent::new_with_defaults();
    let study: Value = agent
        .get(format!("{base}/api/study"))
        .call()
        .unwrap()
        .body_mut()
        .read_json()
        .unwrap();
    for participant in 0..4 {
        take_part(&agent, &base, &study, participant);
    }
    let db = study_app::online::db::Database::open(&dir.join("study.sqlite"), &protocol).unwrap();
    let results = dir.join("results");
    let exported = study_app::online::export::export(&db, &protocol, &results).unwrap();
    assert_eq!(exported.sessions, 4);
    let report = analysis::report::run(
        &protocol,
        std::slice::from_ref(&results),
        &analysis::report::ReportOptions::new(dir.join("report")),
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(report.participants, 4);
    // The reference schedule: one practice and 91 main trials.
    assert_eq!(report.main_rows, 4 * 91);
    assert_eq!(report.practice_rows_excluded, 4);
    let groups: Vec<usize> = report.participants_by_group.values().copied().collect();
    assert_eq!(
        groups,
        [2, 2],
        "both conditions, balanced: {:?}",
        report.participants_by_group
    );
    let _ = std::fs::remove_dir_all(&dir);
}
