use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use stimuli_gen::generate::{self, RenderOptions};
use stimuli_gen::learned::Scale;
use stimuli_gen::performance::{self, Actor, Intensity};
use stimuli_gen::{arkit, character, render};

#[derive(Parser)]
#[command(
    name = "stimuli-gen",
    version,
    about = "Renders the stimuli of a Mien protocol"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Renders every stimulus of a protocol: images, clips, tracks, manifest, contact sheet.
    ///
    /// Example: stimuli-gen render --protocol protocols/miencap/protocol.toml --out stimuli/miencap --only method=blendshape
    Render {
        /// The protocol file (default: the built-in MienCap reference study).
        #[arg(long)]
        protocol: Option<PathBuf>,
        /// Output folder (default: stimuli/<study id>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Image side in pixels (even).
        #[arg(long, default_value_t = 512)]
        size: u32,
        #[arg(long, default_value_t = 24.0)]
        fps: f64,
        /// Clip length in seconds.
        #[arg(long, default_value_t = 3.5)]
        duration: f64,
        /// Seed of the synthetic performances (default: the protocol's seed).
        #[arg(long)]
        seed: Option<u64>,
        /// Render only stimuli with ATTRIBUTE=VALUE[,VALUE…] (factor levels, stimulus_id, stimulus_set); repeatable.
        #[arg(long)]
        only: Vec<String>,
        /// Folders with character files, searched before the built-ins.
        #[arg(long)]
        characters: Vec<PathBuf>,
        /// A folder of <performance>.csv takes (Mien or Live Link Face CSV), one per built-in performance name the roles use (practice_<performance>.csv for practice), instead of the built-in actor.
        #[arg(long)]
        performances: Option<PathBuf>,
        /// Built-in actor (1–24; odd male, even female) for the main stimuli.
        #[arg(long, default_value_t = 2)]
        actor: u32,
        /// Render what this build can and list the stimuli of unimplemented methods instead of refusing.
        #[arg(long)]
        skip_unavailable: bool,
        /// Train the learned methods on small databases (for previews and tests; not for a study).
        #[arg(long, hide = true)]
        quick_models: bool,
    },
    /// Trains the learned methods and reports, per method and character, the emotion model's
    /// recognition of apex frames, the geometric distance to the performance and the flicker.
    ///
    /// Example: stimuli-gen evaluate --out stimuli/miencap
    Evaluate {
        #[arg(long)]
        protocol: Option<PathBuf>,
        /// Where the models and evaluation.json go (default: stimuli/<study id>).
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long)]
        characters: Vec<PathBuf>,
        #[arg(long)]
        seed: Option<u64>,
        /// Built-in actors whose performances are evaluated.
        #[arg(long, value_delimiter = ',', default_value = "1,2,3,4")]
        actors: Vec<u32>,
        #[arg(long, hide = true)]
        quick_models: bool,
    },
    /// Writes a built-in synthetic performance as CSV (Mien format or Live Link Face).
    Performance {
        #[arg(long)]
        emotion: String,
        #[arg(long, default_value_t = 2)]
        actor: u32,
        #[arg(long, default_value_t = 20240501)]
        seed: u64,
        /// normal | strong
        #[arg(long, default_value = "strong")]
        intensity: String,
        #[arg(long, default_value_t = false)]
        live_link: bool,
        #[arg(long)]
        out: PathBuf,
    },
    /// Lists the built-in characters; with --check NAME, reports which of the 52 ARKit
    /// blendshapes a character's rig has (a glTF head's morph targets matched by name,
    /// exporters' conventions and the file's [aliases]) and which morph targets are not
    /// blendshapes.
    Characters {
        /// The character to check (a built-in, or a file in --characters).
        #[arg(long)]
        check: Option<String>,
        /// Folders with character files, searched before the built-ins.
        #[arg(long)]
        characters: Vec<PathBuf>,
    },
    /// Writes a character's rig as binary glTF (morph targets named after ARKit blendshapes),
    /// to edit in a modelling tool and bring back with a `[gltf]` section in a character file.
    ExportGltf {
        #[arg(long)]
        character: String,
        #[arg(long)]
        characters: Vec<PathBuf>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Finds a character's 68 landmark vertices from its blendshapes and writes them for
    /// review: `<name>.landmarks.toml` (the line to copy into its [gltf] section) and
    /// `<name>.landmarks.png` (the points drawn and numbered on its face). The character file
    /// is never rewritten.
    ///
    /// Example: stimuli-gen landmarks --character my_avatar --characters my-characters
    Landmarks {
        #[arg(long)]
        character: String,
        /// Folders with character files, searched before the built-ins.
        #[arg(long)]
        characters: Vec<PathBuf>,
        /// Where the two files go (default: the character file's folder; for a built-in,
        /// the current folder).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Side of the review image in pixels.
        #[arg(long, default_value_t = 768)]
        size: u32,
    },
    /// Renders one character in one pose, e.g. `stimuli-gen pose --character mira --set jawOpen=0.6 --out pose.png`.
    Pose {
        #[arg(long, default_value = "mira")]
        character: String,
        /// Folders with character files, searched before the built-ins.
        #[arg(long)]
        characters: Vec<PathBuf>,
        /// ARKit blendshape weights, NAME=VALUE.
        #[arg(long = "set")]
        set: Vec<String>,
        /// Head rotation in degrees: yaw (to the subject's left), pitch (up), roll, as a
        /// performance turns it (an imported avatar's head joint, else the whole head).
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "0,0,0",
            allow_negative_numbers = true
        )]
        head: Vec<f32>,
        #[arg(long, default_value_t = 512)]
        size: u32,
        #[arg(long)]
        out: PathBuf,
    },
}

/// `rig` posed by blendshape weights and a head rotation (radians), rendered at `size`:
/// the RGB8 frame, the posed mesh and the camera it was seen with.
fn render_pose(
    rig: &stimuli_gen::rig::Rig,
    weights: &[f32],
    head: [f32; 3],
    size: u32,
) -> anyhow::Result<(
    Vec<u8>,
    stimuli_gen::rig::Posed,
    stimuli_gen::camera::Camera,
)> {
    let mut renderer = render::Renderer::new(size)?;
    renderer.set_mesh(&rig.rest)?;
    let posed = rig.posed(weights, head);
    let normals = match &posed.normals {
        Some(normals) => normals.clone(),
        None => {
            let weld = render::weld_map(&rig.rest.positions);
            render::vertex_normals(&posed.positions, &rig.rest.indices, &weld)
        }
    };
    let rgb = renderer.render(&posed.positions, &normals, &rig.rest.colors, &posed.model)?;
    eprintln!("rendered with {}", renderer.adapter());
    Ok((rgb, posed, renderer.camera))
}

/// The render's progress as a terminal bar.
struct TerminalBar(indicatif::ProgressBar);

impl generate::Progress for TerminalBar {
    fn set_length(&mut self, frames: u64) {
        self.0.set_length(frames);
    }
    fn advance(&mut self, frames: u64) {
        self.0.inc(frames);
    }
    fn note(&mut self, text: &str) {
        self.0.println(text);
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// The protocol file given, or the built-in reference study.
fn load_protocol(path: Option<&std::path::Path>) -> anyhow::Result<protocols::Protocol> {
    Ok(match path {
        Some(path) => protocols::load(path)?,
        None => protocols::miencap()?,
    })
}

/// `stimuli/<study id>`, where `study-app run` looks by default.
fn default_out(protocol: &protocols::Protocol) -> PathBuf {
    PathBuf::from("stimuli").join(&protocol.study.id)
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Render {
            protocol,
            out,
            size,
            fps,
            duration,
            seed,
            only,
            characters,
            performances,
            actor,
            skip_unavailable,
            quick_models,
        } => {
            let protocol = load_protocol(protocol.as_deref())?;
            let options = RenderOptions {
                out: out.unwrap_or_else(|| default_out(&protocol)),
                size,
                fps,
                frames: (duration * fps).round().max(1.0) as usize,
                seed: seed.unwrap_or(protocol.randomization.seed),
                only,
                character_dirs: characters,
                performances,
                actor,
                practice_actor: if actor == 1 { 3 } else { 1 },
                skip_unavailable,
                model_scale: if quick_models {
                    Scale::QUICK
                } else {
                    Scale::REFERENCE
                },
            };
            let mut bar = TerminalBar(
                indicatif::ProgressBar::new(0).with_style(
                    indicatif::ProgressStyle::with_template(
                        "{bar:40} {pos}/{len} frames {per_sec} eta {eta}",
                    )
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
                ),
            );
            let summary = generate::render_protocol(&protocol, &options, &mut bar)?;
            bar.0.finish_and_clear();
            println!(
                "rendered {} stimuli ({} files) into {}: {} frames in {:.1} s total, {:.1} s on the GPU path ({:.1} frames/s) on {}{}",
                summary.stimuli,
                summary.files,
                options.out.display(),
                summary.frames_rendered,
                summary.total_seconds,
                summary.render_seconds,
                summary.frames_rendered as f64 / summary.render_seconds.max(1e-9),
                summary.renderer,
                summary
                    .training_seconds
                    .map_or(String::new(), |s| format!("; models trained in {s:.1} s"))
            );
            if !summary.skipped.is_empty() {
                println!(
                    "NOT rendered ({} stimuli, capture method not implemented in this build): {}",
                    summary.skipped.len(),
                    summary.skipped.join(", ")
                );
            }
            Ok(())
        }
        Command::Evaluate {
            protocol,
            out,
            characters,
            seed,
            actors,
            quick_models,
        } => {
            let protocol = load_protocol(protocol.as_deref())?;
            let options = RenderOptions {
                seed: seed.unwrap_or(protocol.randomization.seed),
                character_dirs: characters,
                model_scale: if quick_models {
                    Scale::QUICK
                } else {
                    Scale::REFERENCE
                },
                ..RenderOptions::new(out.unwrap_or_else(|| default_out(&protocol)))
            };
            let (rows, metrics) = stimuli_gen::evaluate::evaluate(&protocol, &options, &actors)?;
            println!(
                "models: {} human and {} character database entries; emotion model held-out accuracy {:.1}% (human), {:.1}% (characters); trained in {:.1} s",
                metrics.human_entries,
                metrics.character_entries.values().sum::<usize>(),
                100.0 * metrics.emotion_accuracy_human_heldout,
                100.0 * metrics.emotion_accuracy_character_heldout,
                metrics.training_seconds
            );
            println!(
                "{:<16} {:<10} {:>12} {:>10} {:>10} {:>12}",
                "method", "character", "recognition", "geometric", "flicker", "hf energy"
            );
            for r in &rows {
                println!(
                    "{:<16} {:<10} {:>9.1}% {:>3} {:>10.3} {:>10.4} {:>12.6}",
                    r.method,
                    r.character,
                    100.0 * r.recognition,
                    r.apex_frames,
                    r.geometric_distance,
                    r.flicker,
                    r.high_frequency_energy
                );
            }
            std::fs::create_dir_all(&options.out)?;
            let path = options.out.join("models/evaluation.json");
            std::fs::write(&path, format!("{}\n", serde_json::to_string_pretty(&rows)?))?;
            println!("wrote {}", path.display());
            Ok(())
        }
        Command::Performance {
            emotion,
            actor,
            seed,
            intensity,
            live_link,
            out,
        } => {
            let intensity = match intensity.as_str() {
                "normal" => Intensity::Normal,
                "strong" => Intensity::Strong,
                other => anyhow::bail!("--intensity {other}: expected normal or strong"),
            };
            let p = performance::synthesize(
                &Actor::built_in(actor, seed),
                &emotion,
                intensity,
                seed,
                24.0,
                84,
            )
            .ok_or_else(|| {
                anyhow::anyhow!(
                    "unknown emotion `{emotion}`; known: {}",
                    performance::EMOTIONS.join(", ")
                )
            })?;
            let text = if live_link {
                performance::to_live_link_csv(&p)
            } else {
                performance::to_csv(&p)
            };
            std::fs::write(&out, text)?;
            eprintln!(
                "wrote {} ({} frames, apex at frame {})",
                out.display(),
                p.frames.len(),
                p.apex_frame
            );
            Ok(())
        }
        Command::Landmarks {
            character,
            characters,
            out,
            size,
        } => {
            let file = character::find(&character, &characters)?;
            let (rig, _) = stimuli_gen::rigs::load(&file)?;
            // Always the automatic method, even where the file gives ids: this is its review.
            let marks = stimuli_gen::auto_landmarks::find(&rig.rest, &rig.targets)
                .map_err(|e| anyhow::anyhow!("{}: {e}", file.path.display()))?;
            let dir = match out {
                Some(dir) => dir,
                None if file.path.is_file() => file
                    .path
                    .parent()
                    .map(std::path::Path::to_path_buf)
                    .unwrap_or_default(),
                None => PathBuf::from("."),
            };
            std::fs::create_dir_all(&dir)?;
            let ids = dir.join(format!("{}.landmarks.toml", rig.name));
            std::fs::write(
                &ids,
                format!(
                    "# The automatic landmarks of `{name}` (stimuli-gen landmarks), found from its blendshapes.\n# Review {name}.landmarks.png; to change them, copy this line into the [gltf] section of\n# {file} and edit the ids that are off (given ids replace the automatic ones).\nlandmark_vertices = {marks:?}\n",
                    name = rig.name,
                    file = file.path.display(),
                    marks = marks.to_vec()
                ),
            )?;
            let rest = vec![0.0f32; arkit::SHAPE_NAMES.len()];
            let (rgb, posed, camera) = render_pose(&rig, &rest, [0.0; 3], size)?;
            let points = stimuli_gen::landmarks::project(
                &posed.positions,
                &marks,
                &posed.model,
                &camera,
                size,
            );
            let mut image = image::RgbImage::from_raw(size, size, rgb)
                .ok_or_else(|| anyhow::anyhow!("the render is not {size} × {size}"))?;
            stimuli_gen::contact_sheet::numbered_landmarks(&mut image, &points)?;
            let picture = dir.join(format!("{}.landmarks.png", rig.name));
            image.save(&picture)?;
            eprintln!("wrote {} and {}", ids.display(), picture.display());
            Ok(())
        }
        Command::ExportGltf {
            character,
            characters,
            out,
        } => {
            let file = character::find(&character, &characters)?;
            let (rig, _) = stimuli_gen::rigs::load(&file)?;
            let glb = stimuli_gen::gltf_write::export_glb(&rig.name, &rig.rest, &rig.targets)
                .map_err(|e| anyhow::anyhow!("writing glTF: {e}"))?;
            std::fs::write(&out, glb)?;
            eprintln!(
                "wrote {} ({} vertices, {} morph targets); landmark_vertices = {:?}",
                out.display(),
                rig.rest.positions.len(),
                rig.targets.len(),
                rig.landmarks
                    .as_ref()
                    .map(|l| l.to_vec())
                    .unwrap_or_default()
            );
            Ok(())
        }
        Command::Characters {
            check: Some(name),
            characters,
        } => {
            let file = character::find(&name, &characters)?;
            let (rig, notes) = stimuli_gen::rigs::load(&file)?;
            let ignored = &notes.not_blendshapes;
            let (mut present, mut missing) = (Vec::new(), Vec::new());
            for (i, shape) in arkit::NAMES.iter().enumerate() {
                let moves = rig.targets.get(i).is_some_and(|t| !t.vertices.is_empty());
                if moves {
                    present.push(*shape);
                } else {
                    missing.push(*shape);
                }
            }
            println!(
                "{name} ({}): {} of the {} ARKit blendshapes",
                file.path.display(),
                present.len(),
                arkit::COUNT
            );
            if !missing.is_empty() {
                println!(
                    "  missing: {} (they stay at rest; a controller driving one moves nothing)",
                    missing.join(", ")
                );
            }
            if !ignored.is_empty() {
                println!(
                    "  morph targets that are not blendshapes (not driven; name them in [aliases] if they are): {}",
                    ignored.join(", ")
                );
            }
            if !notes.choices.is_empty() {
                println!("  targets chosen where a shape had a choice:");
                for choice in &notes.choices {
                    println!("    {}", describe_choice(choice));
                }
            }
            Ok(())
        }
        Command::Characters { check: None, .. } => {
            for (name, _) in character::BUILT_IN {
                if let Some(file) = character::built_in(name) {
                    println!(
                        "{name:<10} {:<12} {}",
                        format!("{:?}", file.spec.sex).to_lowercase(),
                        file.spec.description
                    );
                }
            }
            Ok(())
        }
        Command::Pose {
            character,
            characters,
            set,
            head,
            size,
            out,
        } => {
            let file = character::find(&character, &characters)?;
            let (rig, _) = stimuli_gen::rigs::load(&file)?;
            let mut weights = vec![0.0f32; arkit::SHAPE_NAMES.len()];
            for item in &set {
                let (name, value) = item
                    .split_once('=')
                    .ok_or_else(|| anyhow::anyhow!("--set {item}: expected NAME=VALUE"))?;
                let index = arkit::shape_index(name).ok_or_else(|| {
                    anyhow::anyhow!(
                        "--set {item}: unknown blendshape `{name}`{}",
                        arkit::closest(name)
                            .map(|n| format!("; did you mean `{n}`?"))
                            .unwrap_or_default()
                    )
                })?;
                weights[index] = value.parse()?;
            }
            let [yaw, pitch, roll] = head[..] else {
                anyhow::bail!("--head takes three angles in degrees, YAW,PITCH,ROLL (e.g. 20,0,0)");
            };
            let radians = [yaw, pitch, roll].map(f32::to_radians);
            let (rgb, _, _) = render_pose(&rig, &weights, radians, size)?;
            image::save_buffer(&out, &rgb, size, size, image::ExtendedColorType::Rgb8)?;
            eprintln!("wrote {}", out.display());
            Ok(())
        }
    }
}

/// One line of `characters --check` on how a shape's target was chosen.
fn describe_choice(choice: &stimuli_gen::gltf_head::TargetChoice) -> String {
    use stimuli_gen::arkit::{Match, Part};
    use stimuli_gen::gltf_head::PassedOver;
    let chosen = match &choice.chosen {
        None => "nothing (no target of it moves a vertex)".to_owned(),
        Some((name, matched, part)) => {
            let part = match part {
                Part::Whole => "",
                Part::LeftHalf => "the left half of ",
                Part::RightHalf => "the right half of ",
            };
            let how = match matched {
                Match::CharacterAlias => " (the character file's [aliases])",
                Match::Approximation => {
                    " (VRoid's shape, an approximation; [aliases] overrides it)"
                }
                _ => "",
            };
            format!("{part}`{name}`{how}")
        }
    };
    let others: Vec<String> = choice
        .passed_over
        .iter()
        .map(|(name, why)| match why {
            PassedOver::MovesNothing => format!("`{name}` moves no vertex"),
            PassedOver::AnotherVersion => format!("`{name}` is another version, not added"),
        })
        .collect();
    let others = if others.is_empty() {
        String::new()
    } else {
        format!("; {}", others.join(", "))
    };
    format!("{} ({}): {chosen}{others}", choice.shape, choice.mesh)
}
