//! The render pipeline: protocol → performances → capture method → frames → files + manifest.
//!
//! Layout of the output folder (the protocol's file templates decide the stimulus paths):
//! `images/*.png` (apex frame), `clips/*.mp4` (H.264), `tracks/<id>_landmarks.csv` and
//! `tracks/<id>_controllers.csv` (per frame), `performances/*.csv` (the human performances
//! used), `manifest.json`, `contact-sheet.png`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use protocols::manifest::{Generator, MANIFEST_VERSION, Manifest, StimulusEntry};
use protocols::model::StimulusKind;
use protocols::{Protocol, TrialSpec};

use crate::cast::{self, IMPLEMENTED_METHODS, PerformanceSource};
use crate::character;
use crate::contact_sheet;
use crate::landmarks::{self, FEATURE_NAMES};
use crate::learned::{self, LandmarkRig, Models, Scale};
use crate::performance::{self, Actor, Intensity, Performance};
use crate::render::{self, Renderer};
use crate::rig::{self, Rig};
use crate::video;

/// Methods that need the trained models.
const LEARNED_METHODS: [&str; 2] = ["nrt", "rt"];

#[derive(Debug, Clone)]
pub struct RenderOptions {
    pub out: PathBuf,
    pub size: u32,
    pub fps: f64,
    /// Frames per clip (84 = 3.5 s at 24 fps).
    pub frames: usize,
    pub seed: u64,
    /// `attribute=value[,value…]` filters, all of which a stimulus must pass.
    pub only: Vec<String>,
    pub character_dirs: Vec<PathBuf>,
    /// A folder of `<name>.csv` performances (Mien or Live Link Face CSV) for the built-in
    /// performance names, instead of the built-in synthetic actor.
    pub performances: Option<PathBuf>,
    /// Built-in actor for the main stimuli, and a different one for practice.
    pub actor: u32,
    pub practice_actor: u32,
    /// Render what this build can and list the rest, instead of refusing.
    pub skip_unavailable: bool,
    /// Training-set sizes for the learned methods.
    pub model_scale: Scale,
}

impl RenderOptions {
    /// The reference defaults (512 px, 24 fps, 3.5 s clips, the reference models), into `out`.
    pub fn new(out: PathBuf) -> Self {
        Self {
            out,
            size: 512,
            fps: 24.0,
            frames: 84,
            seed: 20240501,
            only: vec![],
            character_dirs: vec![],
            performances: None,
            actor: 2,
            practice_actor: 1,
            skip_unavailable: false,
            model_scale: Scale::REFERENCE,
        }
    }
}

/// What a render did.
#[derive(Debug, Clone)]
pub struct RenderSummary {
    pub stimuli: usize,
    pub files: usize,
    pub frames_rendered: usize,
    pub render_seconds: f64,
    pub total_seconds: f64,
    pub renderer: String,
    pub skipped: Vec<String>,
    /// Seconds spent training the learned methods' models (none when no learned method ran).
    pub training_seconds: Option<f64>,
}

/// What a render reports as it goes: the library calls these, the caller shows them (a
/// terminal bar in the CLI, a progress bar in study-app's window).
pub trait Progress {
    /// The number of frames the whole render will draw.
    fn set_length(&mut self, frames: u64);
    /// `frames` more are drawn.
    fn advance(&mut self, frames: u64);
    /// A line for the user (a stage begins, a note about a character).
    fn note(&mut self, text: &str);
}

/// Reports nothing (tests, scripts).
#[derive(Debug, Default, Clone, Copy)]
pub struct Silent;

impl Progress for Silent {
    fn set_length(&mut self, _: u64) {}
    fn advance(&mut self, _: u64) {}
    fn note(&mut self, _: &str) {}
}

/// One stimulus to make: its trial spec and the files the protocol wants for it.
#[derive(Debug, Clone)]
struct Job {
    trial: TrialSpec,
    /// (media condition, relative file)
    files: Vec<(String, String)>,
}

fn jobs(protocol: &Protocol, only: &[String]) -> anyhow::Result<Vec<Job>> {
    let mut filters = vec![];
    for f in only {
        let (key, values) = f.split_once('=').with_context(|| {
            format!("--only {f}: expected ATTRIBUTE=VALUE[,VALUE…], e.g. method=blendshape")
        })?;
        filters.push((
            key.to_string(),
            values.split(',').map(str::to_string).collect::<Vec<_>>(),
        ));
    }
    let conditions: Vec<String> = match &protocol.between {
        Some(b) => b.levels.iter().map(|l| l.name.clone()).collect(),
        None => vec!["default".into()],
    };
    let mut seen = BTreeMap::new();
    let mut out = vec![];
    if let Some(set) = protocol.stimulus_sets.iter().find(|s| s.select.is_some()) {
        bail!(
            "stimulus set `{}` picks its files from a folder by name ([stimulus_sets.select]); stimuli-gen renders only sets whose file templates it fills.\n  help: put those files in the stimulus folder and write its manifest with `study-app stimuli`",
            set.id
        );
    }
    if let Some(set) = protocol.stimulus_sets.iter().find(|s| {
        s.files
            .values()
            .any(|t| protocols::model::is_image_sequence(&t.0))
    }) {
        bail!(
            "stimulus set `{}` names image sequences (`#` in a file template); stimuli-gen writes clips as H.264 MP4.\n  help: name `.mp4` files for the render, or bring the sequences and write their manifest with `study-app stimuli`",
            set.id
        );
    }
    for set in &protocol.stimulus_sets {
        // A paired set's stimuli are its pairs' members, each rendered once.
        let stimuli = protocols::design::set_trials(protocol, set)
            .into_iter()
            .flat_map(|trial| match &trial.pair {
                Some(pair) => pair
                    .members
                    .iter()
                    .map(|m| TrialSpec {
                        levels: m.levels.clone(),
                        stimulus_id: m.stimulus_id.clone(),
                        pair: None,
                        ..trial.clone()
                    })
                    .collect(),
                None => vec![trial],
            });
        for trial in stimuli {
            let pass = filters.iter().all(|(key, values)| {
                trial
                    .attribute(key)
                    .is_some_and(|v| values.iter().any(|w| w == v))
            });
            if !pass || seen.insert(trial.stimulus_id.clone(), ()).is_some() {
                continue;
            }
            let files = conditions
                .iter()
                .filter_map(|c| trial.stimulus_file(protocol, c).map(|f| (c.clone(), f)))
                .collect();
            out.push(Job { trial, files });
        }
    }
    if out.is_empty() {
        bail!(
            "no stimulus of the protocol passes --only {}",
            only.join(" --only ")
        );
    }
    Ok(out)
}

/// The performance behind each (source, practice?) pair.
fn performance_for(
    options: &RenderOptions,
    source: &PerformanceSource,
    practice: bool,
    cache: &mut BTreeMap<(PerformanceSource, bool), Performance>,
) -> anyhow::Result<Performance> {
    let key = (source.clone(), practice);
    if let Some(p) = cache.get(&key) {
        return Ok(p.clone());
    }
    let file = match (source, &options.performances) {
        (PerformanceSource::File(path), _) => Some(path.clone()),
        (PerformanceSource::BuiltIn(name), Some(dir)) => {
            let practice_file = dir.join(format!("practice_{name}.csv"));
            Some(if practice && practice_file.exists() {
                practice_file
            } else {
                dir.join(format!("{name}.csv"))
            })
        }
        (PerformanceSource::BuiltIn(_), None) => None,
    };
    let performance = match (file, source) {
        (Some(path), _) => {
            let mut p = performance::load(&path, options.fps)?;
            p.frames.truncate(options.frames.max(1));
            p.apex_frame = p.apex_frame.min(p.frames.len() - 1);
            p.voice = crate::audio::voice_of(&path, p.frames.len() as f64 / options.fps)?;
            p
        }
        (None, source) => {
            let name = source.name();
            let actor = Actor::built_in(
                if practice {
                    options.practice_actor
                } else {
                    options.actor
                },
                options.seed,
            );
            performance::synthesize(
                &actor,
                &name,
                Intensity::Strong,
                options.seed,
                options.fps,
                options.frames,
            )
            .with_context(|| {
                format!(
                    "no built-in performance `{name}`; known: {}",
                    performance::EMOTIONS.join(", ")
                )
            })?
        }
    };
    cache.insert(key, performance.clone());
    Ok(performance)
}

/// Writes a file, creating its folder; returns its SHA-256.
fn write(out: &Path, relative: &str, bytes: &[u8]) -> anyhow::Result<String> {
    let path = out.join(relative);
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    std::fs::write(&path, bytes).with_context(|| format!("writing {}", path.display()))?;
    Ok(protocols::hex_sha256(bytes))
}

fn png(rgb: &[u8], size: u32) -> anyhow::Result<Vec<u8>> {
    use image::ImageEncoder;
    let mut bytes = Vec::new();
    image::codecs::png::PngEncoder::new(&mut bytes).write_image(
        rgb,
        size,
        size,
        image::ExtendedColorType::Rgb8,
    )?;
    Ok(bytes)
}

/// What a capture method makes of a performance for one character: per frame, the rig's
/// blendshape weights and controller values.
#[derive(Debug, Clone)]
pub struct MethodOutput {
    pub weights: Vec<Vec<f32>>,
    pub controllers: Vec<Vec<f32>>,
}

/// Runs a capture method. `blendshape` (and the human stimuli) copy the tracker weights onto
/// like-named blendshapes, 1:1, and show the controllers by least squares; `nrt` and `rt`
/// produce the primary character's controllers, which the adaptation network maps to a
/// secondary character's.
pub fn run_method(
    method: &str,
    character: &str,
    rig: &Rig,
    performance: &Performance,
    learned: Option<(&Models, &LandmarkRig)>,
) -> anyhow::Result<MethodOutput> {
    let controllers = match method {
        "blendshape" | "human" => {
            let weights: Vec<Vec<f32>> = performance
                .frames
                .iter()
                .map(|f| rig::from_arkit(&f.weights))
                .collect();
            let controllers = weights
                .iter()
                .map(|w| rig.controllers_from_weights(w))
                .collect();
            return Ok(MethodOutput {
                weights,
                controllers,
            });
        }
        "nrt" | "rt" => {
            let (models, performer) = learned.context("the learned methods need trained models")?;
            let primary = if method == "nrt" {
                models.nrt_controls(performer, performance, true)?
            } else {
                models.rt_controls(performance)?
            };
            models.adapt_controls(character, primary)?
        }
        other => bail!(
            "capture method `{other}` is not implemented (known: {}); change the protocol's method levels",
            IMPLEMENTED_METHODS.join(", ")
        ),
    };
    Ok(MethodOutput::from_controllers(rig, controllers))
}

impl MethodOutput {
    /// The blendshape weights a rig's controller track produces.
    pub fn from_controllers(rig: &Rig, controllers: Vec<Vec<f32>>) -> Self {
        let weights = controllers
            .iter()
            .map(|c| rig.weights_from_controllers(c))
            .collect();
        Self {
            weights,
            controllers,
        }
    }
}

/// Trains the learned methods' models for the protocol's characters and saves them (with
/// their metrics) under `out/models/`.
pub fn train_models(
    protocol: &Protocol,
    options: &RenderOptions,
) -> anyhow::Result<(Models, LandmarkRig)> {
    let mut rigs = vec![];
    for c in cast::study_characters(protocol, &options.character_dirs)? {
        rigs.push((c.key, crate::rigs::load(&c.file)?.0));
    }
    let performer =
        crate::rigs::load(&character::find(cast::PERFORMER, &options.character_dirs)?)?.0;
    let (primary, secondaries) = rigs.split_first().context("no characters")?;
    let secondaries: Vec<(&str, &Rig)> = secondaries.iter().map(|(n, r)| (n.as_str(), r)).collect();
    let models = learned::train(
        &performer,
        (&primary.0, &primary.1),
        &secondaries,
        options.seed,
        options.model_scale,
    )?;
    models.save(&options.out.join("models"))?;
    let performer_landmarks = LandmarkRig::new(&performer)?;
    Ok((models, performer_landmarks))
}

/// Renders every stimulus of `protocol` that passes the filters into `options.out`.
pub fn render_protocol(
    protocol: &Protocol,
    options: &RenderOptions,
    progress: &mut dyn Progress,
) -> anyhow::Result<RenderSummary> {
    let started = Instant::now();
    if options.fps <= 0.0 || options.frames == 0 {
        bail!("--fps and the clip length must be positive");
    }
    // Every stimulus's recipe is read from the roles before anything is written: a role's
    // value that names nothing usable stops the render with the folder untouched.
    let mut all = vec![];
    for job in jobs(protocol, &options.only)? {
        let recipe = cast::recipe(protocol, &job.trial)?;
        all.push((job, recipe));
    }
    let (jobs, unavailable): (Vec<_>, Vec<_>) = all
        .into_iter()
        .partition(|(_, recipe)| cast::implemented(&recipe.method));
    let skipped: Vec<String> = unavailable
        .iter()
        .map(|(j, _)| j.trial.stimulus_id.clone())
        .collect();
    if let Some((first, recipe)) = unavailable.first()
        && !options.skip_unavailable
    {
        let methods: std::collections::BTreeSet<&str> =
            unavailable.iter().map(|(_, r)| r.method.as_str()).collect();
        let place = cast::method_place(protocol, &first.trial)
            .map_or_else(String::new, |p| format!("{p}: "));
        bail!(
            "{place}{} stimuli use capture methods this build does not implement ({}; implemented: {}), the first `{}`.\n  help: \
             map the method levels to implemented ones ([roles] methods), render the rest with --only, or pass --skip-unavailable to render what can be and list the rest",
            skipped.len(),
            methods.into_iter().collect::<Vec<_>>().join(", "),
            IMPLEMENTED_METHODS.join(", "),
            recipe.method
        );
    }
    // Every character's rig is loaded before anything is written: a character file or glTF
    // head that cannot be used stops the render with the folder untouched.
    let mut rigs: BTreeMap<String, (Rig, Vec<u32>)> = BTreeMap::new();
    for (job, recipe) in &jobs {
        if rigs.contains_key(&recipe.character) {
            continue;
        }
        let file = match &recipe.character_binding {
            None => character::find(cast::PERFORMER, &options.character_dirs)?,
            Some(binding) => cast::character_of(binding, &options.character_dirs)?.1,
        };
        let (rig, notes) = crate::rigs::load(&file)?;
        let ignored = notes.not_blendshapes;
        // Every stimulus has landmark tracks; a head without landmarks stops the render here,
        // before anything is written.
        if let Err(why) = rig.landmark_vertices() {
            return Err(protocols::Diagnostic {
                path: file.path.clone(),
                line: 1,
                column: 1,
                message: format!(
                    "{why} (the character of stimulus `{}`)",
                    job.trial.stimulus_id
                ),
                help: None,
            }
            .into());
        }
        if !ignored.is_empty() {
            progress.note(&format!(
                "note: {}: morph targets that are not ARKit blendshapes are not driven: {}",
                file.path.display(),
                ignored.join(", ")
            ));
        }
        let weld = render::weld_map(&rig.rest.positions);
        rigs.insert(recipe.character.clone(), (rig, weld));
    }
    std::fs::create_dir_all(&options.out)
        .with_context(|| format!("creating {}", options.out.display()))?;
    // A manifest vouches for the files beside it. The old one goes before any file is
    // rewritten, and the new one appears (atomically) only when every file is written, so a
    // render killed midway leaves no manifest claiming files it did not finish.
    let manifest_path = options.out.join("manifest.json");
    if manifest_path.exists() {
        std::fs::remove_file(&manifest_path)
            .with_context(|| format!("removing the previous {}", manifest_path.display()))?;
    }

    let mut renderer = Renderer::new(options.size)?;
    let camera = renderer.camera;
    let needs_models = jobs
        .iter()
        .any(|(_, r)| LEARNED_METHODS.contains(&r.method.as_str()));
    let learned = if needs_models {
        progress.note(
            "training the learned methods' models (databases, emotion model, NRT, RT, adaptation)…",
        );
        Some(train_models(protocol, options)?)
    } else {
        None
    };
    let mut performances = BTreeMap::new();
    let mut entries = vec![];
    let mut sheet = vec![];
    let mut frames_rendered = 0usize;
    let mut render_seconds = 0.0;
    let needs_clip = |job: &Job| job.files.iter().any(|(_, f)| f.ends_with(".mp4"));
    let total_frames: usize = jobs
        .iter()
        .map(|(j, _)| if needs_clip(j) { options.frames } else { 1 })
        .sum();
    progress.set_length(total_frames as u64);

    for (job, recipe) in &jobs {
        let t = &job.trial;
        let practice = protocol.practice.sets.contains(&t.stimulus_set);
        let performance =
            performance_for(options, &recipe.performance, practice, &mut performances)?;
        let (character_name, method) = (&recipe.character, &recipe.method);
        let (rig, weld) = rigs
            .get(character_name)
            .context("a character's rig was not loaded")?;
        renderer.set_mesh(&rig.rest)?;
        let landmark_vertices = rig.landmark_vertices().map_err(anyhow::Error::msg)?;
        let output = run_method(
            method,
            character_name,
            rig,
            &performance,
            learned.as_ref().map(|(m, p)| (m, p)),
        )?;
        let weights = &output.weights;
        let clip = needs_clip(job);
        let frame_range: Vec<usize> = if clip {
            (0..weights.len()).collect()
        } else {
            vec![performance.apex_frame]
        };

        let mut rgb_frames = Vec::with_capacity(frame_range.len());
        // The tracks, as CSV (the csv crate quotes a controller name with a comma in it).
        let mut landmark_rows = csv::Writer::from_writer(Vec::new());
        let mut header = vec!["frame".to_owned(), "time_s".to_owned()];
        for k in 0..68 {
            header.push(format!("x{k}"));
            header.push(format!("y{k}"));
        }
        header.extend(FEATURE_NAMES.iter().map(|n| (*n).to_owned()));
        landmark_rows.write_record(&header)?;
        let mut controller_rows = csv::Writer::from_writer(Vec::new());
        let mut header = vec!["frame".to_owned(), "time_s".to_owned()];
        header.extend(rig.controllers.iter().map(|c| c.name.clone()));
        controller_rows.write_record(&header)?;
        let mut apex_rgb = None;
        for &f in &frame_range {
            let frame = &performance.frames[f];
            let crate::rig::Posed {
                positions,
                normals,
                model,
            } = rig.posed(&weights[f], frame.head);
            let normals = normals
                .unwrap_or_else(|| render::vertex_normals(&positions, &rig.rest.indices, weld));
            let begun = Instant::now();
            let rgb = renderer.render(&positions, &normals, &rig.rest.colors, &model)?;
            render_seconds += begun.elapsed().as_secs_f64();
            frames_rendered += 1;
            progress.advance(1);
            let marks =
                landmarks::project(&positions, landmark_vertices, &model, &camera, options.size);
            let time = f as f64 / options.fps;
            let mut row = vec![f.to_string(), format!("{time:.6}")];
            for p in &marks {
                row.push(format!("{:.3}", p[0]));
                row.push(format!("{:.3}", p[1]));
            }
            row.extend(
                landmarks::features(&marks)
                    .iter()
                    .map(|v| format!("{v:.5}")),
            );
            landmark_rows.write_record(&row)?;
            let mut row = vec![f.to_string(), format!("{time:.6}")];
            row.extend(output.controllers[f].iter().map(|v| format!("{v:.5}")));
            controller_rows.write_record(&row)?;
            if f == performance.apex_frame {
                apex_rgb = Some(rgb.clone());
            }
            if clip {
                rgb_frames.push(rgb);
            }
        }
        let apex_rgb = apex_rgb.context("the apex frame was not rendered")?;
        let id = &t.stimulus_id;
        write(
            &options.out,
            &format!("tracks/{id}_landmarks.csv"),
            &landmark_rows.into_inner().map_err(|e| e.into_error())?,
        )?;
        write(
            &options.out,
            &format!("tracks/{id}_controllers.csv"),
            &controller_rows.into_inner().map_err(|e| e.into_error())?,
        )?;
        let mut labels: BTreeMap<String, String> = t.levels.clone();
        labels.insert("stimulus_set".into(), t.stimulus_set.clone());
        labels.insert("kind".into(), t.kind.as_str().into());
        for (condition, file) in &job.files {
            let mut labels = labels.clone();
            if let Some(between) = &protocol.between {
                labels.insert(between.name.clone(), condition.clone());
            }
            let (bytes, frames, fps, duration) = if file.ends_with(".png") {
                (png(&apex_rgb, options.size)?, 1, None, None)
            } else if file.ends_with(".mp4") {
                let n = rgb_frames.len();
                let duration = n as f64 / options.fps;
                let sound = match &performance.voice {
                    Some(voice) => Some(voice.clip_track(duration)?),
                    None => None,
                };
                (
                    video::encode_mp4(&rgb_frames, options.size, options.fps, sound.as_ref())?,
                    n as u32,
                    Some(options.fps),
                    Some(duration),
                )
            } else {
                bail!("stimulus file `{file}`: stimuli-gen writes .png images and .mp4 clips");
            };
            let sha256 = write(&options.out, file, &bytes)?;
            entries.push(StimulusEntry {
                stimulus_id: id.clone(),
                labels,
                file: file.clone(),
                sha256,
                frames,
                fps,
                duration_s: duration,
                apex_frame: Some(performance.apex_frame as u32),
                audio: (performance.voice.as_ref())
                    .filter(|_| file.ends_with(".mp4"))
                    .map(|voice| voice.clip_audio(frames as f64 / options.fps)),
            });
        }
        sheet.push(contact_sheet::Tile {
            row: match (t.kind, practice) {
                (StimulusKind::Human, _) => "human".into(),
                (_, true) => "practice".into(),
                _ => recipe.row.clone(),
            },
            column: recipe.performance_level.clone(),
            rgb: apex_rgb,
        });
    }
    for ((source, practice), p) in &performances {
        let name = if *practice {
            format!("practice_{}", source.name())
        } else {
            source.name()
        };
        write(
            &options.out,
            &format!("performances/{name}.csv"),
            performance::to_csv(p).as_bytes(),
        )?;
    }
    let manifest = Manifest {
        format_version: MANIFEST_VERSION,
        study_id: protocol.study.id.clone(),
        protocol_sha256: protocol.sha256.clone(),
        generator: Some(Generator {
            name: "stimuli-gen".into(),
            version: env!("CARGO_PKG_VERSION").into(),
            seed: options.seed,
            size: options.size,
            fps: options.fps,
            renderer: renderer.adapter().to_string(),
        }),
        stimuli: entries,
    };
    let files = manifest.stimuli.len();
    write(
        &options.out,
        "manifest.json.partial",
        format!("{}\n", serde_json::to_string_pretty(&manifest)?).as_bytes(),
    )?;
    std::fs::rename(options.out.join("manifest.json.partial"), &manifest_path)
        .with_context(|| format!("writing {}", manifest_path.display()))?;
    // The sheet's columns: the performance factor's levels.
    let columns: Vec<String> = protocol
        .roles
        .as_ref()
        .and_then(|r| r.performance.as_ref())
        .and_then(|role| protocol.factor(&role.factor))
        .map(|f| f.levels.iter().map(|l| l.name.clone()).collect())
        .unwrap_or_default();
    let sheet_png = contact_sheet::compose(&sheet, &columns, options.size)?;
    write(&options.out, "contact-sheet.png", &sheet_png)?;
    Ok(RenderSummary {
        stimuli: jobs.len(),
        files,
        frames_rendered,
        render_seconds,
        total_seconds: started.elapsed().as_secs_f64(),
        renderer: renderer.adapter().to_string(),
        skipped,
        training_seconds: learned
            .as_ref()
            .map(|(models, _)| models.metrics.training_seconds),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::character;

    #[test]
    fn the_baseline_applies_tracker_weights_exactly() {
        let actor = Actor::built_in(2, 1);
        let p = performance::synthesize(&actor, "disgust", Intensity::Strong, 1, 24.0, 30).unwrap();
        let rig = Rig::procedural(&character::built_in("milo").unwrap().spec);
        let weights = run_method("blendshape", "milo", &rig, &p, None)
            .unwrap()
            .weights;
        for (f, frame) in p.frames.iter().enumerate() {
            assert_eq!(&weights[f][..52], &frame.weights[..]);
            assert_eq!(&weights[f][52..], &[0.0, 0.0]);
            // The mesh is exactly rest + Σ w·delta, shape by shape.
            if f == p.apex_frame {
                let positions = rig.evaluate(&weights[f]);
                let mut expected = rig.rest.positions.clone();
                for (target, w) in rig.targets.iter().zip(&weights[f]) {
                    for (v, d) in target.vertices.iter().zip(&target.deltas) {
                        for k in 0..3 {
                            expected[*v as usize][k] += w * d[k];
                        }
                    }
                }
                assert_eq!(positions, expected);
            }
        }
        assert!(
            run_method("faceware2", "milo", &rig, &p, None)
                .unwrap_err()
                .to_string()
                .contains("not implemented")
        );
        assert!(
            run_method("nrt", "milo", &rig, &p, None)
                .unwrap_err()
                .to_string()
                .contains("trained models")
        );
    }

    #[test]
    fn a_paired_set_renders_each_member_once() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../study-app/benches/pair-clips.toml");
        let protocol = protocols::load(&path).unwrap();
        let all = jobs(&protocol, &[]).unwrap();
        // 7 emotions × 3 methods, though the 14 pairs show NRT's clips twice.
        assert_eq!(all.len(), 21);
        assert!(all.iter().all(|j| j.trial.pair.is_none()));
        assert!(all.iter().any(|j| j.trial.stimulus_id == "mira_fear_rt"));
        assert_eq!(
            all[0].files[0].1,
            format!("clips/{}.mp4", all[0].trial.stimulus_id)
        );
    }

    #[test]
    fn filters_select_stimuli_and_bad_filters_are_explained() {
        let protocol = protocols::miencap().unwrap();
        let all = jobs(&protocol, &[]).unwrap();
        assert_eq!(all.len(), 7 + 84 + 1);
        let some = jobs(
            &protocol,
            &["character=mira".into(), "method=rt,nrt".into()],
        )
        .unwrap();
        assert_eq!(some.len(), 14);
        assert!(
            jobs(&protocol, &["character".into()])
                .unwrap_err()
                .to_string()
                .contains("expected ATTRIBUTE=VALUE")
        );
        assert!(
            jobs(&protocol, &["character=nobody".into()])
                .unwrap_err()
                .to_string()
                .contains("no stimulus")
        );
    }
}
