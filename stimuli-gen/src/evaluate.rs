//! `stimuli-gen evaluate`: what each capture method does, per character — the emotion model's
//! recognition of the apex frames, the geometric distance of the character's face to the
//! performer's, and the flicker of the controller track.

use protocols::Protocol;

use crate::generate::{MethodOutput, RenderOptions, run_method, train_models};
use crate::learned::{self, LandmarkRig, argmax, flicker, rig_features};
use crate::performance::{self, Actor, Intensity};
use crate::rig::{Rig, from_arkit};

/// One method × character.
#[derive(Debug, Clone, serde::Serialize)]
pub struct EvaluationRow {
    pub method: String,
    pub character: String,
    /// Share of apex frames the emotion model labels with the performed emotion.
    pub recognition: f64,
    pub apex_frames: usize,
    /// Mean over frames of the L2 distance between the character's and the performer's
    /// standardised geometric features.
    pub geometric_distance: f64,
    /// Mean absolute frame-to-frame controller change.
    pub flicker: f64,
    /// Mean square of the controllers' second difference (high-frequency energy).
    pub high_frequency_energy: f64,
}

/// Methods evaluated: the three of the study, and NRT run on every frame without keyframes
/// (the reference RT's temporal smoothing is compared with).
pub const EVALUATED: [&str; 4] = ["blendshape", "nrt", "nrt_every_frame", "rt"];

/// Trains the models as `render` does and evaluates every method on every character, over the
/// strong performances of `actors` × the 7 emotions.
pub fn evaluate(
    protocol: &Protocol,
    options: &RenderOptions,
    actors: &[u32],
) -> anyhow::Result<(Vec<EvaluationRow>, learned::Metrics)> {
    let (models, performer) = train_models(protocol, options)?;
    let characters = crate::cast::study_characters(protocol, &options.character_dirs)?;
    let mut rows = vec![];
    let mut performances = vec![];
    for &a in actors {
        let actor = Actor::built_in(a, options.seed);
        for (e, emotion) in performance::EMOTIONS.iter().enumerate() {
            if let Some(p) = performance::synthesize(
                &actor,
                emotion,
                Intensity::Strong,
                options.seed,
                options.fps,
                options.frames,
            ) {
                let human: Vec<Vec<f32>> = p
                    .frames
                    .iter()
                    .map(|f| {
                        models.standardise.apply(&rig_features(
                            &performer,
                            &from_arkit(&f.weights),
                            f.head,
                        ))
                    })
                    .collect();
                performances.push((e, p, human));
            }
        }
    }
    for cast in &characters {
        let character_name = cast.key.as_str();
        let rig: Rig = crate::rigs::load(&cast.file)?.0;
        let landmarks = LandmarkRig::new(&rig)?;
        for method in EVALUATED {
            let (mut hits, mut distance, mut frames) = (0usize, 0.0f64, 0usize);
            let (mut flick, mut hf) = (0.0, 0.0);
            for (emotion, p, human) in &performances {
                let output = if method == "nrt_every_frame" {
                    let primary = models.nrt_controls(&performer, p, false)?;
                    MethodOutput::from_controllers(
                        &rig,
                        models.adapt_controls(character_name, primary)?,
                    )
                } else {
                    run_method(method, character_name, &rig, p, Some((&models, &performer)))?
                };
                for (f, w) in output.weights.iter().enumerate() {
                    let feats = rig_features(&landmarks, w, p.frames[f].head);
                    let z = models.standardise.apply(&feats);
                    distance += learned::retrieval::l2_squared(&z, &human[f]).sqrt();
                    frames += 1;
                    if f == p.apex_frame && argmax(&models.emotion_of(&feats)?) == *emotion {
                        hits += 1;
                    }
                }
                let (a, b) = flicker(&output.controllers);
                flick += a;
                hf += b;
            }
            let n = performances.len().max(1) as f64;
            rows.push(EvaluationRow {
                method: method.to_string(),
                character: character_name.to_string(),
                recognition: hits as f64 / n,
                apex_frames: performances.len(),
                geometric_distance: distance / frames.max(1) as f64,
                flicker: flick / n,
                high_frequency_energy: hf / n,
            });
        }
    }
    Ok((rows, models.metrics.clone()))
}
