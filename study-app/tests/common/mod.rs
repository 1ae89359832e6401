//! Helpers of the online tests: stand-in stimuli, a server on a free port.
#![allow(dead_code, clippy::unwrap_used)] // Each test file uses some; a failed unwrap fails the test.

use std::path::{Path, PathBuf};

use study_app::online::{ResumePolicy, ServeOptions, Study};

pub fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mien-online-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Stand-in stimuli for the first `slots` participants' schedules (every condition): 16²
/// PNGs and 8-frame 32² clips, with their manifest.
pub fn write_stimuli(dir: &Path, protocol: &protocols::Protocol, slots: u32) {
    let mut stimuli: Vec<protocols::manifest::StimulusEntry> = Vec::new();
    for slot in 0..slots {
        let schedule = protocols::schedule(protocol, protocol.randomization.seed, slot).unwrap();
        // Every member of a paired trial too (`files`), each listed once.
        for (trial, file) in schedule
            .trials
            .iter()
            .flat_map(|t| t.files().into_iter().map(move |f| (t, f.to_owned())))
        {
            if stimuli.iter().any(|s| s.file == file) {
                continue;
            }
            let path = dir.join(&file);
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            let clip = file.ends_with(".mp4");
            if clip {
                let frames: Vec<Vec<u8>> = (0..8)
                    .map(|k| vec![40 + 20 * k as u8; 32 * 32 * 3])
                    .collect();
                std::fs::write(
                    &path,
                    stimuli_gen::video::encode_mp4(&frames, 32, 24.0, None).unwrap(),
                )
                .unwrap();
            } else {
                image::RgbaImage::from_pixel(16, 16, image::Rgba([200, 180, 160, 255]))
                    .save(&path)
                    .unwrap();
            }
            stimuli.push(protocols::manifest::StimulusEntry {
                stimulus_id: stimulus_id_of(trial, &file),
                labels: trial.levels.clone(),
                file: file.clone(),
                sha256: study_app::hash::sha256_file(&path).unwrap(),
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
        serde_json::to_string_pretty(&manifest).unwrap(),
    )
    .unwrap();
}

/// A server of `protocol` on a free port, in its own thread; its address.
pub fn serve(
    protocol: protocols::Protocol,
    stimuli: &Path,
    db: &Path,
    completion_url: &str,
) -> String {
    let options = ServeOptions {
        seed: protocol.randomization.seed,
        stimuli: stimuli.to_path_buf(),
        database: db.to_path_buf(),
        completion_url: Some(completion_url.into()),
        completed_code: "C0MPLETE".into(),
        declined_code: "D3CLINED".into(),
        failed_code: "FA1LED".into(),
        preload_code: "N0TL0ADED".into(),
        participant_parameter: Some("PROLIFIC_PID".into()),
        resume: ResumePolicy::Allow,
        slot_timeout_s: 1800.0,
        admin_token: "experimenter-token".into(),
    };
    let study = Study::open(protocol, options).unwrap();
    let (sender, receiver) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        study_app::online::serve(study, "127.0.0.1:0".parse().unwrap(), |bound| {
            sender.send(bound).unwrap();
        })
        .unwrap();
    });
    format!("http://{}", receiver.recv().unwrap())
}

/// A temporary folder `name` with stand-in stimuli for `protocol`'s first two slots, and a
/// server of it: the folder and the server's address.
pub fn study(
    name: &str,
    protocol: &protocols::Protocol,
    completion_url: &str,
) -> (PathBuf, String) {
    let dir = temp(name);
    write_stimuli(&dir.join("stimuli"), protocol, 2);
    let base = serve(
        protocol.clone(),
        &dir.join("stimuli"),
        &dir.join("study.sqlite"),
        completion_url,
    );
    (dir, base)
}

/// The stimulus id of one of a trial's files: a pair member's own, else the trial's.
fn stimulus_id_of(trial: &protocols::schedule::ScheduledTrial, file: &str) -> String {
    match &trial.pair {
        Some(pair) if pair.a.stim_file == file => pair.a.stimulus_id.clone(),
        Some(pair) if pair.b.stim_file == file => pair.b.stimulus_id.clone(),
        _ => trial.stimulus_id.clone(),
    }
}

/// The text of `protocols/examples/ab-preference.toml` with its pairs shown one after the
/// other, 300 ms apart.
pub fn sequential_ab_preference() -> String {
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("../protocols/examples");
    let text = std::fs::read_to_string(examples.join("ab-preference.toml")).unwrap();
    text.lines()
        .map(|l| {
            match l
                .strip_prefix("pairs = {")
                .and_then(|r| r.strip_suffix(" }"))
            {
                Some(inner) => {
                    format!("pairs = {{{inner}, layout = \"sequential\", gap_ms = 300 }}\n")
                }
                None => format!("{l}\n"),
            }
        })
        .collect()
}
