//! A whole study, end to end at the file level: 24 simulated participants' session CSVs
//! (written with the `protocols` record type, in the results layout), with planted effects,
//! through `analysis report`; the report must find what was planted.
#![allow(clippy::unwrap_used)] // Test helpers: a failed unwrap is a failed test.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use analysis::report::{Measure, ReportOptions, run, trials::Mapping};
use protocols::record::{TrialRecord, TrialStatus, csv_header};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha20Rng;

/// Planted: the blendshape method is recognised far less often, and wrong answers to fear
/// are surprise (and vice versa).
fn p_correct(method: Option<&str>) -> f64 {
    match method {
        Some("blendshape") => 0.3,
        _ => 0.8,
    }
}

fn wrong_answer(target: &str, rng: &mut ChaCha20Rng) -> String {
    match target {
        "fear" => "surprise".into(),
        "surprise" => "fear".into(),
        _ => {
            let options = [
                "neutral",
                "anger",
                "sadness",
                "disgust",
                "happiness",
                "other",
            ];
            let others: Vec<&str> = options.iter().copied().filter(|o| *o != target).collect();
            others[rng.random_range(0..others.len())].to_owned()
        }
    }
}

/// Writes the sessions; returns (media, source, target, response) for every main trial.
fn write_sessions(root: &Path) -> Vec<(String, String, String, String)> {
    let protocol = protocols::miencap().unwrap();
    let character_factor = protocol.character_factor().unwrap();
    let mut log = Vec::new();
    for participant in 0..24u32 {
        let schedule = protocols::schedule(&protocol, 7, participant).unwrap();
        let id = format!("P{:02}", participant + 1);
        let mut rng = ChaCha20Rng::seed_from_u64(u64::from(participant));
        let skill: f64 = rng.random_range(-0.1..0.1);
        let mut text = csv_header() + "\n";
        for t in &schedule.trials {
            let method = t.levels.get("method").cloned();
            let target = t.levels["emotion"].clone();
            let correct = rng.random::<f64>() < p_correct(method.as_deref()) + skill;
            let response = if correct {
                target.clone()
            } else {
                wrong_answer(&target, &mut rng)
            };
            let intensity_shift = if method.as_deref() == Some("blendshape") {
                -2
            } else {
                0
            };
            let record = TrialRecord {
                study_id: schedule.study_id.clone(),
                app_version: "test".into(),
                protocol_sha256: schedule.protocol_sha256.clone(),
                participant_id: id.clone(),
                session_id: "1".into(),
                condition: schedule.condition.clone(),
                seed: schedule.study_seed,
                is_practice: t.is_practice,
                trial_index: t.trial_index,
                trial_number: t.trial_number,
                stimulus_set: t.stimulus_set.clone(),
                stimulus_kind: t.kind.clone(),
                stimulus_id: t.stimulus_id.clone(),
                stim_file: t.stim_file.clone(),
                stim_sha256: "0".repeat(64),
                character: t.levels.get("character").cloned(),
                character_role: t
                    .levels
                    .get("character")
                    .and_then(|c| character_factor.role_of(c))
                    .map(|r| r.as_str().to_owned()),
                method: method.clone(),
                target_emotion: Some(target.clone()),
                response_emotion: Some(response.clone()),
                correct: Some(u8::from(response == target)),
                rating_intensity: Some(
                    (5 + intensity_shift + rng.random_range(-1..=1)).clamp(1, 7),
                ),
                rating_appeal: Some(rng.random_range(2..=6)),
                rt_choice_s: Some(1.5),
                rt_intensity_s: Some(2.5),
                rt_appeal_s: Some(3.5),
                stim_onset_s: Some(0.1),
                frames_expected: 1,
                frames_presented: Some(1),
                trial_start_utc: "2026-12-14T10:00:00Z".into(),
                status: TrialStatus::Completed,
            };
            text += &record.to_csv_line().unwrap();
            text.push('\n');
            if !t.is_practice {
                let source = method.unwrap_or_else(|| "human".into());
                log.push((schedule.condition.clone(), source, target, response));
            }
        }
        let dir = root.join(format!("miencap/sub-{id}"));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(format!("sub-{id}_ses-1_trials.csv")), text).unwrap();
    }
    log
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mien-e2e-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn the_report_finds_the_planted_effects_and_writes_every_file() {
    let results = temp("results");
    let out = temp("report");
    let log = write_sessions(&results);
    let options = ReportOptions {
        out: out.clone(),
        mapping: Mapping::default(),
        per_character: true,
        progress: false,
    };
    let report = run(
        &protocols::miencap().unwrap(),
        std::slice::from_ref(&results),
        &options,
    )
    .unwrap();

    assert_eq!(report.participants, 24);
    assert_eq!(report.practice_rows_excluded, 24);
    assert_eq!(
        report.participants_by_media,
        BTreeMap::from([("image".to_owned(), 12), ("video".to_owned(), 12)])
    );

    // The planted method effect on recognition, in each media group and in the mixed ANOVA.
    for media in ["image", "video", "all"] {
        let a = report
            .analyses
            .iter()
            .find(|a| a.measure == Measure::Recognition && a.media == media)
            .unwrap();
        assert_eq!(a.n, if media == "all" { 24 } else { 12 });
        let method = a.effects.iter().find(|e| e.effect == "method").unwrap();
        assert!(method.p < 0.001, "{media}: method p = {}", method.p);
        let pair = a
            .pairwise
            .iter()
            .find(|p| {
                p.factor == "method"
                    && p.a == "blendshape"
                    && p.b == "nrt"
                    && p.within_level_of.is_none()
            })
            .unwrap();
        assert!(pair.mean_diff < -0.3 && pair.p_bonf < 0.001, "{pair:?}");
        let by_method: BTreeMap<&str, f64> = a
            .by_method
            .iter()
            .map(|d| (d.levels["method"].as_str(), d.mean))
            .collect();
        assert!(
            by_method["blendshape"] < 0.45 && by_method["nrt"] > 0.65,
            "{by_method:?}"
        );
        assert!(
            a.sentences
                .iter()
                .any(|s| s.starts_with("The main effect of method was significant, F(")),
            "{:?}",
            a.sentences
        );
    }

    // Confusion cells carry exactly the planted responses, counted here independently.
    for m in report.confusion.iter().filter(|m| m.character.is_none()) {
        for (r, target) in m.rows.iter().enumerate() {
            let trials: Vec<_> = log
                .iter()
                .filter(|(media, source, t, _)| {
                    media == &m.media && source == &m.source && t == target
                })
                .collect();
            for (c, response) in m.columns.iter().enumerate() {
                let expected = 100.0 * trials.iter().filter(|x| &x.3 == response).count() as f64
                    / trials.len() as f64;
                assert!(
                    (m.percent[r][c] - expected).abs() < 1e-12,
                    "{} {} {target}->{response}",
                    m.media,
                    m.source
                );
            }
        }
        let fear = m.rows.iter().position(|r| r == "fear").unwrap();
        let surprise = m.columns.iter().position(|c| c == "surprise").unwrap();
        let correct = m.columns.iter().position(|c| c == "fear").unwrap();
        assert!(
            (m.percent[fear][surprise] + m.percent[fear][correct] - 100.0).abs() < 1e-9,
            "fear is either right or surprise"
        );
    }

    // Every file exists and parses.
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(json["participants"], 24);
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("The main effect of method was significant"));
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.starts_with("<!DOCTYPE html>") && html.contains("data:image/png;base64,"));
    let mut tables = 0;
    for entry in std::fs::read_dir(out.join("tables")).unwrap() {
        let path = entry.unwrap().path();
        let mut reader = csv::Reader::from_path(&path).unwrap();
        let width = reader.headers().unwrap().len();
        for record in reader.records() {
            assert_eq!(record.unwrap().len(), width, "{}", path.display());
        }
        tables += 1;
    }
    // 9 analyses × 4 tables + 8 overall and 24 per-character confusion tables.
    assert_eq!(tables, 9 * 4 + 8 + 24);
    let figures: Vec<PathBuf> = std::fs::read_dir(out.join("figures"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    for stem in [
        "confusion",
        "confusion_mira",
        "bars_recognition_image",
        "bars_intensity_video",
        "bars_appeal_image",
    ] {
        let png = std::fs::read(out.join(format!("figures/{stem}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{stem}.png");
        let svg = std::fs::read_to_string(out.join(format!("figures/{stem}.svg"))).unwrap();
        assert!(svg.contains("<svg"), "{stem}.svg");
    }
    assert_eq!(figures.len(), 2 * (1 + 4 + 6));
    assert!(
        !figures
            .iter()
            .any(|f| f.to_string_lossy().ends_with(".partial"))
    );

    std::fs::remove_dir_all(&results).unwrap();
    std::fs::remove_dir_all(&out).unwrap();
}
