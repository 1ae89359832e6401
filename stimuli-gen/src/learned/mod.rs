//! The learned capture methods (MienCap's NRT and RT) and the multi-character adaptation,
//! trained on data the generator itself produces:
//!
//! - databases: a human expression database (performer faces from many synthetic actors,
//!   emotions and intensities) and, per character, a character expression database
//!   (controller vectors sampled around the character's emotion prototypes), each entry with
//!   its landmarks' 13 geometric features;
//! - an emotion model (features → 7 probabilities) trained on the human database and
//!   fine-tuned on the character databases;
//! - NRT: human features → primary controllers, trained on two-step-retrieved human→primary
//!   pairs, evaluated at keyframes (~3.4 fps) and linearly interpolated to the render rate;
//! - RT: (52 blendshape weights, controllers of the last 3 frames) → controllers, trained on
//!   NRT output for normal-intensity performances, run autoregressively;
//! - adaptation: per secondary character, a two-hidden-layer ReLU MLP primary → secondary
//!   controllers trained with SGD (mini-batch 10, learning rate 0.01) on retrieved
//!   primary→secondary pairs.

pub mod mlp;
pub mod retrieval;

use std::collections::BTreeMap;
use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha20Rng;
use serde::Serialize;

use crate::arkit;
use crate::camera::{Camera, head_pose_matrix};
use crate::landmarks;
use crate::performance::{self, Actor, Intensity, Performance, is_upper_face, normal, prototype};
use crate::rig::{Rig, from_arkit};
use mlp::{Head, Mlp, Training};

/// Features are computed as if rendered at this size (they are size-free ratios anyway).
const FEATURE_SIZE: u32 = 512;
/// Retrieval's first step keeps this many entries.
pub const TOP_K: usize = 30;
/// NRT keyframe spacing at 24 fps: every 7th frame ≈ 3.4 fps.
pub const KEYFRAME_STEP: usize = 7;

/// Geometric features of a rig posed with blendshape weights and a head pose.
pub fn rig_features(rig: &LandmarkRig, weights: &[f32], head: [f32; 3]) -> Vec<f32> {
    let model = head_pose_matrix(head[0], head[1], head[2]);
    let marks = landmarks::project_points(
        &rig.positions(weights),
        &model,
        &Camera::default(),
        FEATURE_SIZE,
    );
    landmarks::features(&marks).to_vec()
}

/// A rig reduced to its 68 landmark vertices: evaluating it costs 68 × shapes, not the mesh.
#[derive(Debug, Clone)]
pub struct LandmarkRig {
    rest: [[f32; 3]; 68],
    deltas: Vec<[[f32; 3]; 68]>,
}

impl LandmarkRig {
    pub fn new(rig: &Rig) -> anyhow::Result<Self> {
        let landmarks = *rig.landmark_vertices().map_err(anyhow::Error::msg)?;
        let rest = landmarks.map(|v| rig.rest.positions[v as usize]);
        let deltas = rig
            .targets
            .iter()
            .map(|t| {
                landmarks.map(|v| match t.vertices.binary_search(&v) {
                    Ok(i) => t.deltas[i],
                    Err(_) => [0.0; 3],
                })
            })
            .collect();
        Ok(Self { rest, deltas })
    }

    pub fn positions(&self, weights: &[f32]) -> [[f32; 3]; 68] {
        let mut p = self.rest;
        for (d, &w) in self.deltas.iter().zip(weights) {
            if w != 0.0 {
                for k in 0..68 {
                    for c in 0..3 {
                        p[k][c] += w * d[k][c];
                    }
                }
            }
        }
        p
    }
}

/// One database entry.
#[derive(Debug, Clone)]
pub struct Entry {
    pub emotion: usize,
    /// ARKit weights (human) or controller values (character).
    pub values: Vec<f32>,
    pub features: Vec<f32>,
}

/// The human expression database: `per_cell` faces per actor (1–24) × emotion, intensities
/// 0.3–1.1 of the prototype, ±15 % per-shape variation and a little unrelated activity.
pub fn human_database(performer: &LandmarkRig, seed: u64, per_cell: usize) -> Vec<Entry> {
    let mut rng = ChaCha20Rng::seed_from_u64(seed ^ 0x0068_756d_616e);
    let mut out = vec![];
    for number in 1..=24 {
        let actor = Actor::built_in(number, seed);
        for (e, emotion) in performance::EMOTIONS.iter().enumerate() {
            let base = prototype(emotion).unwrap_or([0.0; arkit::COUNT]);
            for _ in 0..per_cell {
                let intensity = rng.random_range(0.3f32..1.1);
                let mut w = [0.0f32; arkit::COUNT];
                for (i, name) in arkit::NAMES.iter().enumerate() {
                    let gain = if is_upper_face(name) {
                        actor.upper_gain
                    } else {
                        actor.lower_gain
                    };
                    w[i] = (base[i] * intensity * gain * (1.0 + 0.15 * normal(&mut rng)))
                        .clamp(0.0, 1.0);
                }
                for _ in 0..3 {
                    let i = rng.random_range(0..arkit::COUNT);
                    w[i] = (w[i] + rng.random_range(0.0..0.12)).min(1.0);
                }
                let features = rig_features(performer, &from_arkit(&w), [0.0; 3]);
                out.push(Entry {
                    emotion: e,
                    values: w.to_vec(),
                    features,
                });
            }
        }
    }
    out
}

/// A character's emotion prototypes in its own controllers (least squares through its rig).
pub fn controller_prototypes(rig: &Rig) -> Vec<Vec<f32>> {
    performance::EMOTIONS
        .iter()
        .map(|e| {
            rig.controllers_from_weights(&from_arkit(&prototype(e).unwrap_or([0.0; arkit::COUNT])))
        })
        .collect()
}

/// The character expression database: `per_emotion` controller vectors around each prototype.
pub fn character_database(
    rig: &Rig,
    landmarks: &LandmarkRig,
    seed: u64,
    per_emotion: usize,
) -> Vec<Entry> {
    let mut rng = ChaCha20Rng::seed_from_u64(seed ^ 0x6368_6172);
    let prototypes = controller_prototypes(rig);
    let mut out = vec![];
    for (e, proto) in prototypes.iter().enumerate() {
        for _ in 0..per_emotion {
            let intensity = rng.random_range(0.3f32..1.1);
            let mut c: Vec<f32> = proto
                .iter()
                .map(|v| (v * intensity * (1.0 + 0.2 * normal(&mut rng))).clamp(0.0, 1.0))
                .collect();
            for _ in 0..3 {
                let i = rng.random_range(0..c.len());
                c[i] = (c[i] + rng.random_range(0.0..0.12)).min(1.0);
            }
            let features = rig_features(landmarks, &rig.weights_from_controllers(&c), [0.0; 3]);
            out.push(Entry {
                emotion: e,
                values: c,
                features,
            });
        }
    }
    out
}

/// Feature standardisation (z-scores with the human database's mean and spread).
#[derive(Debug, Clone, Serialize)]
pub struct Standardise {
    pub mean: Vec<f32>,
    pub scale: Vec<f32>,
}

impl Standardise {
    pub fn fit(rows: &[Vec<f32>]) -> Self {
        let n = rows.len().max(1) as f32;
        let d = rows.first().map_or(0, Vec::len);
        let mean: Vec<f32> = (0..d)
            .map(|j| rows.iter().map(|r| r[j]).sum::<f32>() / n)
            .collect();
        let scale = (0..d)
            .map(|j| {
                (rows.iter().map(|r| (r[j] - mean[j]).powi(2)).sum::<f32>() / n)
                    .sqrt()
                    .max(1e-4)
            })
            .collect();
        Self { mean, scale }
    }

    pub fn apply(&self, row: &[f32]) -> Vec<f32> {
        row.iter()
            .zip(&self.mean)
            .zip(&self.scale)
            .map(|((v, m), s)| (v - m) / s)
            .collect()
    }
}

/// SHA-256 (hex) of a database's entries.
pub fn database_hash(entries: &[Entry]) -> String {
    use sha2::{Digest, Sha256};
    let mut hasher = Sha256::new();
    for e in entries {
        hasher.update((e.emotion as u32).to_le_bytes());
        for v in e.values.iter().chain(&e.features) {
            hasher.update(v.to_le_bytes());
        }
    }
    hasher
        .finalize()
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Emotion probabilities and standardised features of a database, for retrieval.
type RetrievalIndex = (Vec<Vec<f32>>, Vec<Vec<f32>>);

/// Training figures for the closing note and `models/metrics.json`.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Metrics {
    pub human_entries: usize,
    pub character_entries: BTreeMap<String, usize>,
    pub emotion_accuracy_human_heldout: f64,
    pub emotion_accuracy_character_heldout: f64,
    pub loss_curves: BTreeMap<String, (f32, f32)>,
    /// Wall time of the training; printed, not written, so that two runs with the same seed
    /// give byte-identical files.
    #[serde(skip)]
    pub training_seconds: f64,
    /// SHA-256 of each database's contents (labels, values, features as little-endian f32):
    /// the databases are regenerated from the seed on every run, and this says whether two
    /// runs trained on the same data.
    pub database_sha256: BTreeMap<String, String>,
}

/// Every trained model for one study's characters.
#[derive(Debug)]
pub struct Models {
    pub primary: String,
    pub standardise: Standardise,
    pub emotion: Mlp,
    pub nrt: Mlp,
    pub rt: Mlp,
    pub adapt: BTreeMap<String, Mlp>,
    pub metrics: Metrics,
    /// Number of the primary character's controllers (the NRT/RT output size).
    pub primary_controllers: usize,
}

fn err(e: candle_core::Error) -> anyhow::Error {
    anyhow::anyhow!("training: {e}")
}

fn split<T: Clone>(rows: &[T]) -> (Vec<T>, Vec<T>) {
    // Every fifth entry is held out (entries are interleaved by actor and emotion).
    let train = rows
        .iter()
        .enumerate()
        .filter(|(i, _)| i % 5 != 0)
        .map(|(_, r)| r.clone())
        .collect();
    let test = rows
        .iter()
        .enumerate()
        .filter(|(i, _)| i % 5 == 0)
        .map(|(_, r)| r.clone())
        .collect();
    (train, test)
}

fn accuracy(model: &Mlp, rows: &[Vec<f32>], labels: &[usize]) -> anyhow::Result<f64> {
    let p = model.predict(rows).map_err(err)?;
    let hits = p
        .iter()
        .zip(labels)
        .filter(|(p, l)| argmax(p) == **l)
        .count();
    Ok(hits as f64 / labels.len().max(1) as f64)
}

pub fn argmax(p: &[f32]) -> usize {
    p.iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map_or(0, |(i, _)| i)
}

/// Sizes of the training sets: the reference scale, or a quick one for tests.
#[derive(Debug, Clone, Copy)]
pub struct Scale {
    pub human_per_cell: usize,
    pub character_per_emotion: usize,
    pub epochs: usize,
}

impl Scale {
    pub const REFERENCE: Scale = Scale {
        human_per_cell: 12,
        character_per_emotion: 200,
        epochs: 60,
    };
    pub const QUICK: Scale = Scale {
        human_per_cell: 3,
        character_per_emotion: 40,
        epochs: 12,
    };
}

/// Builds the databases and trains every model.
pub fn train(
    performer: &Rig,
    primary: (&str, &Rig),
    secondaries: &[(&str, &Rig)],
    seed: u64,
    scale: Scale,
) -> anyhow::Result<Models> {
    let started = std::time::Instant::now();
    let performer_lm = LandmarkRig::new(performer)?;
    let human = human_database(&performer_lm, seed, scale.human_per_cell);
    let standardise =
        Standardise::fit(&human.iter().map(|e| e.features.clone()).collect::<Vec<_>>());
    let z = |e: &Entry| standardise.apply(&e.features);
    let mut metrics = Metrics {
        human_entries: human.len(),
        ..Default::default()
    };
    metrics
        .database_sha256
        .insert("human".into(), database_hash(&human));

    // Emotion model: human database, then fine-tuned on the character databases.
    let (train_h, test_h) = split(&human);
    let mut emotion = Mlp::new(&[13, 32, 7], Head::Classes, seed).map_err(err)?;
    let fit = Training {
        epochs: scale.epochs * 2,
        batch: 32,
        learning_rate: 0.01,
        sgd: false,
    };
    let curve = emotion
        .train(
            &train_h.iter().map(z).collect::<Vec<_>>(),
            &train_h
                .iter()
                .map(|e| vec![e.emotion as f32])
                .collect::<Vec<_>>(),
            fit,
            seed + 1,
        )
        .map_err(err)?;
    metrics
        .loss_curves
        .insert("emotion".into(), (curve[0], curve[curve.len() - 1]));
    let mut characters: Vec<(&str, &Rig, Vec<Entry>)> = vec![];
    for (k, (name, rig)) in std::iter::once(&primary).chain(secondaries).enumerate() {
        let lm = LandmarkRig::new(rig)?;
        let db = character_database(rig, &lm, seed + 100 + k as u64, scale.character_per_emotion);
        metrics.character_entries.insert(name.to_string(), db.len());
        metrics
            .database_sha256
            .insert(name.to_string(), database_hash(&db));
        characters.push((name, rig, db));
    }
    let all_characters: Vec<Entry> = characters
        .iter()
        .flat_map(|(_, _, db)| db.clone())
        .collect();
    let (train_c, test_c) = split(&all_characters);
    let tune = Training {
        epochs: scale.epochs,
        batch: 32,
        learning_rate: 0.003,
        sgd: false,
    };
    emotion
        .train(
            &train_c.iter().chain(&train_h).map(z).collect::<Vec<_>>(),
            &train_c
                .iter()
                .chain(&train_h)
                .map(|e| vec![e.emotion as f32])
                .collect::<Vec<_>>(),
            tune,
            seed + 2,
        )
        .map_err(err)?;
    metrics.emotion_accuracy_human_heldout = accuracy(
        &emotion,
        &test_h.iter().map(z).collect::<Vec<_>>(),
        &test_h.iter().map(|e| e.emotion).collect::<Vec<_>>(),
    )?;
    metrics.emotion_accuracy_character_heldout = accuracy(
        &emotion,
        &test_c.iter().map(z).collect::<Vec<_>>(),
        &test_c.iter().map(|e| e.emotion).collect::<Vec<_>>(),
    )?;

    // Retrieval indices per character database.
    let index = |db: &[Entry]| -> anyhow::Result<RetrievalIndex> {
        let feats: Vec<Vec<f32>> = db.iter().map(z).collect();
        let probs = emotion.predict(&feats).map_err(err)?;
        Ok((probs, feats))
    };
    let (primary_name, primary_rig, primary_db) = &characters[0];
    let (primary_probs, primary_feats) = index(primary_db)?;

    // NRT: human features → retrieved primary controllers.
    let human_feats: Vec<Vec<f32>> = train_h.iter().map(z).collect();
    let human_probs = emotion.predict(&human_feats).map_err(err)?;
    let mut nrt_y = vec![];
    for (p, f) in human_probs.iter().zip(&human_feats) {
        let j = retrieval::two_step(p, f, &primary_probs, &primary_feats, TOP_K).unwrap_or(0);
        nrt_y.push(primary_db[j].values.clone());
    }
    let n_primary = primary_rig.controllers.len();
    let mut nrt = Mlp::new(&[13, 64, n_primary], Head::Unit, seed + 3).map_err(err)?;
    let curve = nrt
        .train(
            &human_feats,
            &nrt_y,
            Training {
                epochs: scale.epochs * 2,
                batch: 32,
                learning_rate: 0.005,
                sgd: false,
            },
            seed + 4,
        )
        .map_err(err)?;
    metrics
        .loss_curves
        .insert("nrt".into(), (curve[0], curve[curve.len() - 1]));

    // Retrieval indices of the secondaries, while the emotion model is still at hand.
    let mut secondary_indices = vec![];
    for (_, _, db) in characters.iter().skip(1) {
        secondary_indices.push(index(db)?);
    }
    let mut models = Models {
        primary: primary_name.to_string(),
        standardise: standardise.clone(),
        emotion,
        nrt,
        rt: Mlp::new(&[52 + 3 * n_primary, 64, n_primary], Head::Unit, seed + 5).map_err(err)?,
        adapt: BTreeMap::new(),
        metrics,
        primary_controllers: n_primary,
    };

    // RT: NRT output on normal-intensity performances is the ground truth.
    let mut rt_x = vec![];
    let mut rt_y = vec![];
    let mut noise = ChaCha20Rng::seed_from_u64(seed ^ 0x7274);
    for number in 1..=24 {
        let actor = Actor::built_in(number, seed);
        for emotion in performance::EMOTIONS {
            let Some(p) =
                performance::synthesize(&actor, emotion, Intensity::Normal, seed + 7, 24.0, 84)
            else {
                continue;
            };
            let truth = models.nrt_controls(&performer_lm, &p, true)?;
            for f in (0..truth.len()).step_by(2) {
                // The fed-back controllers are perturbed, so the network learns to pull its
                // own slightly-off outputs back rather than drift (exposure bias).
                let mut x = rt_input(&p.frames[f].weights, &truth, f, n_primary);
                for v in &mut x[arkit::COUNT..] {
                    *v = (*v + 0.04 * normal(&mut noise)).clamp(0.0, 1.0);
                }
                rt_x.push(x);
                rt_y.push(truth[f].clone());
            }
        }
    }
    let curve = models
        .rt
        .train(
            &rt_x,
            &rt_y,
            Training {
                epochs: scale.epochs / 2 + 2,
                batch: 64,
                learning_rate: 0.003,
                sgd: false,
            },
            seed + 6,
        )
        .map_err(err)?;
    models
        .metrics
        .loss_curves
        .insert("rt".into(), (curve[0], curve[curve.len() - 1]));

    // Adaptation: primary controllers → each secondary's, on retrieved pairs.
    for (k, ((name, rig, db), (probs, feats))) in characters
        .iter()
        .skip(1)
        .zip(&secondary_indices)
        .enumerate()
    {
        let k = k + 1;
        let mut x = vec![];
        let mut y = vec![];
        for (i, entry) in primary_db.iter().enumerate() {
            let j = retrieval::two_step(&primary_probs[i], &primary_feats[i], probs, feats, TOP_K)
                .unwrap_or(0);
            x.push(entry.values.clone());
            y.push(db[j].values.clone());
        }
        let mut net = Mlp::new(
            &[n_primary, 64, 64, rig.controllers.len()],
            Head::Unit,
            seed + 10 + k as u64,
        )
        .map_err(err)?;
        let curve = net
            .train(
                &x,
                &y,
                Training {
                    epochs: scale.epochs / 2 + 2,
                    batch: 10,
                    learning_rate: 0.01,
                    sgd: true,
                },
                seed + 20 + k as u64,
            )
            .map_err(err)?;
        models
            .metrics
            .loss_curves
            .insert(format!("adapt_{name}"), (curve[0], curve[curve.len() - 1]));
        models.adapt.insert(name.to_string(), net);
    }
    models.metrics.training_seconds = started.elapsed().as_secs_f64();
    Ok(models)
}

fn rt_input(weights: &arkit::Weights, previous: &[Vec<f32>], f: usize, n: usize) -> Vec<f32> {
    let mut x = weights.to_vec();
    for lag in 1..=3 {
        match f.checked_sub(lag) {
            Some(g) => x.extend_from_slice(&previous[g]),
            None => x.extend(std::iter::repeat_n(0.0, n)),
        }
    }
    x
}

impl Models {
    /// NRT on a performance: the performer's features per keyframe → primary controllers,
    /// linearly interpolated between keyframes (`keyframes = false`: every frame, the
    /// reference for flicker).
    pub fn nrt_controls(
        &self,
        performer: &LandmarkRig,
        p: &Performance,
        keyframes: bool,
    ) -> anyhow::Result<Vec<Vec<f32>>> {
        let n = p.frames.len();
        let step = if keyframes { KEYFRAME_STEP } else { 1 };
        let mut keys: Vec<usize> = (0..n).step_by(step).collect();
        if keys.last() != Some(&(n - 1)) {
            keys.push(n - 1);
        }
        let feats: Vec<Vec<f32>> = keys
            .iter()
            .map(|&f| {
                self.standardise.apply(&rig_features(
                    performer,
                    &from_arkit(&p.frames[f].weights),
                    p.frames[f].head,
                ))
            })
            .collect();
        let at_keys = self.nrt.predict(&feats).map_err(err)?;
        let mut out = Vec::with_capacity(n);
        for f in 0..n {
            let k = keys.iter().rposition(|&key| key <= f).unwrap_or(0);
            let (a, b) = (keys[k], keys[(k + 1).min(keys.len() - 1)]);
            let t = if b > a {
                (f - a) as f32 / (b - a) as f32
            } else {
                0.0
            };
            let (ca, cb) = (&at_keys[k], &at_keys[(k + 1).min(keys.len() - 1)]);
            out.push(ca.iter().zip(cb).map(|(x, y)| x + (y - x) * t).collect());
        }
        Ok(out)
    }

    /// RT, autoregressively: each frame from its blendshape weights and the last 3 outputs.
    pub fn rt_controls(&self, p: &Performance) -> anyhow::Result<Vec<Vec<f32>>> {
        let mut out: Vec<Vec<f32>> = vec![];
        for (f, frame) in p.frames.iter().enumerate() {
            let x = rt_input(&frame.weights, &out, f, self.primary_controllers);
            let y = self.rt.predict(&[x]).map_err(err)?;
            out.push(y.into_iter().next().unwrap_or_default());
        }
        Ok(out)
    }

    /// Primary controllers → `character`'s controllers: unchanged for the primary, through the
    /// character's adaptation network for a secondary.
    pub fn adapt_controls(
        &self,
        character: &str,
        primary: Vec<Vec<f32>>,
    ) -> anyhow::Result<Vec<Vec<f32>>> {
        if character == self.primary {
            return Ok(primary);
        }
        let net = self
            .adapt
            .get(character)
            .ok_or_else(|| anyhow::anyhow!("no adaptation network for `{character}`"))?;
        net.predict(&primary).map_err(err)
    }

    /// Emotion probabilities of raw (unstandardised) features.
    pub fn emotion_of(&self, features: &[f32]) -> anyhow::Result<Vec<f32>> {
        let p = self
            .emotion
            .predict(&[self.standardise.apply(features)])
            .map_err(err)?;
        Ok(p.into_iter().next().unwrap_or_default())
    }

    /// Writes every model as safetensors and the metrics as JSON into `dir`.
    pub fn save(&self, dir: &Path) -> anyhow::Result<()> {
        std::fs::create_dir_all(dir)?;
        self.emotion
            .save(&dir.join("emotion.safetensors"))
            .map_err(err)?;
        self.nrt.save(&dir.join("nrt.safetensors")).map_err(err)?;
        self.rt.save(&dir.join("rt.safetensors")).map_err(err)?;
        for (name, net) in &self.adapt {
            net.save(&dir.join(format!("adapt_{name}.safetensors")))
                .map_err(err)?;
        }
        let json = serde_json::json!({
            "primary": self.primary,
            "standardise": self.standardise,
            "metrics": self.metrics,
        });
        std::fs::write(
            dir.join("metrics.json"),
            format!("{}\n", serde_json::to_string_pretty(&json)?),
        )?;
        Ok(())
    }
}

/// Flicker of a controller track: mean absolute frame-to-frame change, and high-frequency
/// energy (mean square of the second difference, a discrete high-pass).
pub fn flicker(track: &[Vec<f32>]) -> (f64, f64) {
    let mut first = 0.0;
    let mut count1 = 0usize;
    for w in track.windows(2) {
        for (a, b) in w[0].iter().zip(&w[1]) {
            first += (b - a).abs() as f64;
            count1 += 1;
        }
    }
    let mut second = 0.0;
    let mut count2 = 0usize;
    for w in track.windows(3) {
        for ((a, b), c) in w[0].iter().zip(&w[1]).zip(&w[2]) {
            second += ((a - 2.0 * b + c) as f64).powi(2);
            count2 += 1;
        }
    }
    (first / count1.max(1) as f64, second / count2.max(1) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::character;

    #[test]
    fn flicker_of_a_constant_track_is_zero_and_of_noise_is_not() {
        let still = vec![vec![0.5, 0.2]; 10];
        assert_eq!(flicker(&still), (0.0, 0.0));
        let noisy: Vec<Vec<f32>> = (0..10).map(|i| vec![(i % 2) as f32, 0.0]).collect();
        let (a, b) = flicker(&noisy);
        assert!(a > 0.4 && b > 1.0);
    }

    #[test]
    fn the_landmark_rig_matches_the_full_rig() {
        let rig = Rig::procedural(&character::built_in("mira").unwrap().spec);
        let lm = LandmarkRig::new(&rig).unwrap();
        let w = from_arkit(&prototype("surprise").unwrap());
        let full = rig.evaluate(&w);
        let fast = lm.positions(&w);
        for k in 0..68 {
            for c in 0..3 {
                assert!(
                    (full[rig.landmarks.as_ref().unwrap()[k] as usize][c] - fast[k][c]).abs()
                        < 1e-6
                );
            }
        }
    }
}
