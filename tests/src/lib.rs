//! Support for Mien's end-to-end tests: a simulated study with planted effects, written in
//! the results layout with the `protocols` record type. (Simulated participants that go
//! through the real session code are `study-app simulate`, issue 7; this writer stands in for
//! them at the file level.)

use std::path::Path;

use protocols::record::{TrialRecord, TrialStatus, csv_header};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha20Rng;

/// One main trial as the simulation answered it: (media, source, target, response), where
/// source is `human` or the method.
pub type Answer = (String, String, String, String);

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
/// Writes 24 participants' sessions under `root/miencap/sub-*/`; returns every main trial's
/// answer so tests can count them independently of the report.
///
/// # Panics
/// On a write failure (test support code).
pub fn write_sessions(root: &Path) -> Vec<Answer> {
    let protocol = protocols::miencap().expect("simulated study");
    let character_factor = protocol.character_factor().expect("simulated study");
    let mut log = Vec::new();
    for participant in 0..24u32 {
        let schedule = protocols::schedule(&protocol, 7, participant).expect("simulated study");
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
            text += &record.to_csv_line().expect("simulated study");
            text.push('\n');
            if !t.is_practice {
                let source = method.unwrap_or_else(|| "human".into());
                log.push((schedule.condition.clone(), source, target, response));
            }
        }
        let dir = root.join(format!("miencap/sub-{id}"));
        std::fs::create_dir_all(&dir).expect("simulated study");
        std::fs::write(dir.join(format!("sub-{id}_ses-1_trials.csv")), text)
            .expect("simulated study");
    }
    log
}
