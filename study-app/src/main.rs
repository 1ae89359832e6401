//! `study-app`: runs a Mien protocol with participants — checks and plans it, opens the
//! session window, simulates participants, writes manifests for outside stimuli.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use protocols::{Protocol, load, schedule};

#[derive(Debug, Parser)]
#[command(
    name = "study-app",
    version,
    about = "Run a Mien perceptual study protocol",
    after_help = "Examples:\n  \
        study-app                                   # check and plan the reference study, then open its session window\n  \
        study-app check --protocol protocols/miencap/protocol.toml\n  \
        study-app plan --participants 24 --seed 7   # conditions and trial orders, one line each\n  \
        study-app plan --participants 2 --json      # full schedules as JSON\n  \
        study-app simulate --participants 24 --seed 7 --out results   # simulated sessions\n  \
        study-app serve --stimuli stimuli/miencap --db miencap.sqlite   # the study online\n  \
        study-app export --db miencap.sqlite --out results              # its sessions as lab results"
)]
struct Cli {
    /// Protocol file; defaults to the built-in reference study (MienCap).
    #[arg(long, global = true)]
    protocol: Option<PathBuf>,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Validate a protocol and summarise its design.
    Check,
    /// Print each participant's condition and trial order.
    Plan {
        /// Number of participants to plan.
        #[arg(long, default_value_t = 24)]
        participants: u32,
        /// Study seed; defaults to the protocol's `randomization.seed`.
        #[arg(long)]
        seed: Option<u64>,
        /// Print the full schedules as a JSON array.
        #[arg(long, conflicts_with = "csv")]
        json: bool,
        /// Print the assignment sheet as CSV, to hand out when several computers run the study:
        /// participant number, condition, and blank columns for the id, computer and date.
        #[arg(long)]
        csv: bool,
    },
    /// Open the session window (full screen): experimenter setup, consent, trials, ratings.
    Run {
        /// Study seed; defaults to the protocol's `randomization.seed`.
        #[arg(long)]
        seed: Option<u64>,
        /// Where sessions are written.
        #[arg(long, default_value = "results")]
        results: PathBuf,
        /// The stimulus folder (stim_file paths are relative to it).
        #[arg(long)]
        stimuli: Option<PathBuf>,
        /// A window instead of full screen.
        #[arg(long)]
        windowed: bool,
        /// A pilot run: windowed, participant id `pilot`, the session marked as pilot (and
        /// left out of `analysis report`).
        #[arg(long)]
        pilot: bool,
        /// Log every presented clip frame (trial, stimulus, frame, due and presented ms from
        /// the onset) to this CSV, appending: for checking a lab machine's playback timing.
        #[arg(long)]
        frame_log: Option<PathBuf>,
    },
    /// Simulated participants answering as the protocol's [simulation] table plants (without
    /// one: at random), through the real session code and storage.
    Simulate {
        #[arg(long, default_value_t = 24)]
        participants: u32,
        /// Study seed; defaults to the protocol's `randomization.seed`.
        #[arg(long)]
        seed: Option<u64>,
        /// Results folder (sessions go to <out>/<study>/sub-<id>/).
        #[arg(long, default_value = "results")]
        out: PathBuf,
        /// Check each schedule against this stimulus folder's manifest, as a lab session does,
        /// and record the stimuli's SHA-256 in the rows.
        #[arg(long)]
        stimuli: Option<PathBuf>,
        /// Milliseconds to wait after each stored trial (for crash tests).
        #[arg(long, default_value_t = 0, hide = true)]
        trial_pause_ms: u64,
    },
    /// Check a folder of stimuli made elsewhere (Maya, Blender, a camera) against the
    /// protocol — every file its templates name present, of a kind the app shows, readable —
    /// and write the manifest.json a session verifies. Lists missing files, files of the
    /// wrong kind and files the protocol never uses; writes nothing while a named file has a
    /// problem.
    Stimuli {
        /// The stimulus folder (the templates' paths are relative to it).
        #[arg(long)]
        stimuli: PathBuf,
        /// Only report; write no manifest.
        #[arg(long)]
        check: bool,
    },
    /// Run the study online: an HTTP server whose participant page runs the protocol in
    /// participants' browsers, every trial stored in SQLite before the page hears back.
    Serve(study_app::online::cli::ServeArgs),
    /// Write an online study's database as the lab's results layout (sub-*/…_trials.csv,
    /// sidecars, participants.tsv), so `analysis report` reads it as lab data.
    Export {
        /// The study database `serve` wrote.
        #[arg(long)]
        db: PathBuf,
        /// Results folder (sessions go to <out>/<study>/sub-<id>/).
        #[arg(long, default_value = "results")]
        out: PathBuf,
    },
    /// Rebuild <results>/<study>/participants.tsv from every session's questionnaire answers
    /// (after merging folders from several computers).
    Participants {
        /// The results folder.
        #[arg(long, default_value = "results")]
        results: PathBuf,
    },
    /// Withdraw a participant: their folder is moved to <results>/<study>/withdrawn/ with a
    /// log line, and `analysis report` leaves them out and counts them. With --delete, the
    /// files of a participant already withdrawn are deleted (logged too).
    Withdraw {
        /// The participant id.
        #[arg(long)]
        participant: String,
        /// Why (logged), e.g. "participant asked to withdraw".
        #[arg(long)]
        reason: String,
        /// The experimenter (logged); default: the login name.
        #[arg(long)]
        by: Option<String>,
        /// The results folder.
        #[arg(long, default_value = "results")]
        results: PathBuf,
        /// Delete the withdrawn files (a second, explicit step after the withdrawal).
        #[arg(long)]
        delete: bool,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if !matches!(cli.command, Some(Command::Run { .. })) {
        // Text tools end quietly when the reader goes away (`study-app plan | head`), as Unix
        // tools do, instead of panicking on the closed pipe. Not for the session window.
        sigpipe::reset();
    }
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<(), String> {
    let protocol = match &cli.protocol {
        Some(path) => load(path),
        None => protocols::miencap(),
    }
    .map_err(|e| e.to_string())?;
    match cli.command {
        Some(Command::Check) => {
            print!("{}", summary(&protocol));
            Ok(())
        }
        Some(Command::Plan {
            participants,
            seed,
            json,
            csv,
        }) => plan(&protocol, participants, seed, json, csv),
        Some(Command::Stimuli { stimuli, check }) => stimuli_command(&protocol, &stimuli, check),
        Some(Command::Serve(args)) => study_app::online::cli::serve(protocol, args),
        Some(Command::Export { db, out }) => study_app::online::cli::export(&protocol, &db, &out),
        Some(Command::Participants { results }) => {
            let written = study_app::storage::questionnaires::write_participants_tsv(
                &results.join(&protocol.study.id),
                &protocol,
            )
            .map_err(|e| e.to_string())?;
            println!("wrote {}", written.display());
            Ok(())
        }
        Some(Command::Withdraw {
            participant,
            reason,
            by,
            results,
            delete,
        }) => {
            let by = by
                .or_else(|| std::env::var("USER").ok())
                .or_else(|| std::env::var("USERNAME").ok())
                .unwrap_or_else(|| "unknown".to_owned());
            let request = study_app::withdraw::WithdrawRequest {
                participant_id: participant.clone(),
                reason,
                by,
                now_utc: study_app::storage::utc_now(),
                delete,
            };
            let outcome = study_app::withdraw::withdraw(
                &results.join(&protocol.study.id),
                &protocol,
                &request,
            )
            .map_err(|e| e.to_string())?;
            println!(
                "{} {participant}: {} file(s) {} {} (logged in {})",
                if delete { "deleted" } else { "withdrew" },
                outcome.files,
                if delete { "deleted from" } else { "moved to" },
                outcome.folder.display(),
                outcome.log.display()
            );
            Ok(())
        }
        Some(Command::Run {
            seed,
            results,
            stimuli,
            windowed,
            pilot,
            frame_log,
        }) => {
            let seed = seed.unwrap_or(protocol.randomization.seed);
            let stimuli =
                stimuli.unwrap_or_else(|| PathBuf::from("stimuli").join(&protocol.study.id));
            let mut app = study_app::gui::StudyApp::new(protocol, seed, results, stimuli);
            if pilot {
                app = app.pilot();
            }
            if let Some(log) = frame_log {
                app = app.with_frame_log(log);
            }
            let viewport = egui::ViewportBuilder::default()
                .with_title(if pilot {
                    "Mien study — PILOT"
                } else {
                    "Mien study"
                })
                .with_fullscreen(!windowed && !pilot)
                .with_inner_size([1024.0, 768.0]);
            let options = eframe::NativeOptions {
                viewport,
                renderer: eframe::Renderer::Wgpu,
                ..Default::default()
            };
            eframe::run_native("Mien study", options, Box::new(|_| Ok(Box::new(app))))
                .map_err(|e| format!("cannot open the window: {e}"))
        }
        Some(Command::Simulate {
            participants,
            seed,
            out,
            stimuli,
            trial_pause_ms,
        }) => {
            let seed = seed.unwrap_or(protocol.randomization.seed);
            if !protocol.simulation.declared {
                eprintln!(
                    "note: the protocol has no [simulation] table, so every answer is drawn uniformly at random (no planted effects)"
                );
            }
            let ids = study_app::simulate::simulate(
                &protocol,
                &out,
                participants,
                seed,
                std::time::Duration::from_millis(trial_pause_ms),
                stimuli.as_deref(),
            )
            .map_err(|e| e.to_string())?;
            println!(
                "simulated {} participants into {}",
                ids.len(),
                out.join(&protocol.study.id).display()
            );
            Ok(())
        }
        None => {
            print!("{}", summary(&protocol));
            println!();
            plan(&protocol, 24, None, false, false)?;
            first_start(protocol, cli.protocol.is_none())
        }
    }
}

/// `study-app` with no command, after the check and plan: the session window, windowed, with
/// the stimuli rendered first when the built-in study has none yet. Without a display it says
/// so and ends (CI runs this).
fn first_start(protocol: Protocol, built_in: bool) -> Result<(), String> {
    use study_app::first_start::{FirstStart, has_stimuli, no_display_reason, reduced_render};
    let stimuli = PathBuf::from("stimuli").join(&protocol.study.id);
    if let Some(reason) = no_display_reason() {
        println!(
            "\n{reason}, so the session window does not open. On a computer with a display this command opens it, rendering the stimuli into {} first when they are missing. Simulated participants: `study-app simulate`.",
            stimuli.display()
        );
        return Ok(());
    }
    let render = (built_in && !has_stimuli(&stimuli))
        .then(|| reduced_render(stimuli.clone(), protocol.randomization.seed));
    if render.is_some() {
        println!(
            "\nno stimuli in {} yet: rendering them (reduced size, a few minutes) before the session opens",
            stimuli.display()
        );
    }
    let seed = protocol.randomization.seed;
    let app = study_app::gui::StudyApp::new(protocol, seed, PathBuf::from("results"), stimuli);
    let viewport = egui::ViewportBuilder::default()
        .with_title("Mien study")
        .with_inner_size([1024.0, 768.0]);
    let options = eframe::NativeOptions {
        viewport,
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    let first = FirstStart::new(app, render);
    eframe::run_native("Mien study", options, Box::new(|_| Ok(Box::new(first))))
        .map_err(|e| format!("cannot open the window: {e}"))
}

fn summary(protocol: &Protocol) -> String {
    let main = protocols::design::phase_trials(protocol, &protocol.main);
    let practice = protocols::design::phase_trials(protocol, &protocol.practice);
    let mut out = format!(
        "{} v{} — {}\nprotocol sha256 {}\n",
        protocol.study.id, protocol.study.version, protocol.study.title, protocol.sha256
    );
    for factor in &protocol.factors {
        let levels: Vec<String> = factor
            .levels
            .iter()
            .map(|l| match factor.role_of(&l.name) {
                Some(role) => format!("{} ({})", l.name, role.as_str()),
                None => l.name.clone(),
            })
            .collect();
        out += &format!("within  {:<10} {}\n", factor.name, levels.join(", "));
    }
    if let Some(between) = &protocol.between {
        let levels: Vec<&str> = between.levels.iter().map(|l| l.name.as_str()).collect();
        let scheme = match between.assignment {
            protocols::model::Assignment::PermutedBlocks { block_size } => {
                format!("permuted blocks of {block_size}")
            }
            protocols::model::Assignment::Alternating => "alternating".to_owned(),
        };
        out += &format!(
            "between {:<10} {} ({scheme})\n",
            between.name,
            levels.join(", ")
        );
    }
    out += &format!(
        "trials  {} practice + {} main per participant\n",
        practice.len(),
        main.len()
    );
    for set in &protocol.stimulus_sets {
        use protocols::pairs::{Comparison, Positions};
        let Some(pairs) = &set.pairs else { continue };
        let what = match &pairs.comparison {
            Comparison::Identical => "each stimulus against itself (catch)".to_owned(),
            Comparison::Levels {
                factor,
                against,
                better,
                ..
            } => format!(
                "{} pair(s) of {factor} per cell{}{}",
                pairs.level_pairs().len(),
                against
                    .as_ref()
                    .map_or_else(String::new, |a| format!(", each against {a}")),
                better
                    .as_ref()
                    .map_or_else(String::new, |b| format!(", {b} known better (catch)"))
            ),
        };
        let positions = match pairs.positions {
            Positions::Random => "positions at random",
            Positions::Counterbalanced => "positions counterbalanced",
        };
        out += &format!(
            "pairs   {:<10} {what}; {}, {positions}\n",
            set.id,
            pairs.layout.as_str().replace('_', " ")
        );
    }
    for q in &protocol.questions {
        use protocols::model::{OptionOrder, QuestionKind};
        let what = match &q.kind {
            QuestionKind::Choice { options, .. } if q.preference.is_some() => format!(
                "preference: {}",
                options
                    .iter()
                    .map(|o| o.label.as_str())
                    .collect::<Vec<_>>()
                    .join(" / ")
            ),
            QuestionKind::Choice {
                options,
                order,
                correct_factor,
                ..
            } => format!(
                "choice of {}{}{}",
                options.len(),
                if *order == OptionOrder::Shuffle {
                    ", shuffled per participant"
                } else {
                    ""
                },
                correct_factor
                    .as_ref()
                    .map_or_else(String::new, |f| format!(", scored against {f}"))
            ),
            QuestionKind::Scale { min, max, .. } => format!("scale {min}–{max}"),
            QuestionKind::Slider { min, max, .. } => format!("slider {min}–{max}"),
        };
        let optional = if q.required { "" } else { ", optional" };
        out += &format!("question {:<10} {what}{optional} → {}\n", q.id, q.column);
    }
    let timeline = &protocol.timeline;
    let mut steps = Vec::new();
    if timeline.iti_s > 0.0 {
        steps.push(format!("interval {} ms", (timeline.iti_s * 1000.0).round()));
    }
    if timeline.fixation_s > 0.0 {
        steps.push(format!(
            "fixation {} ms",
            (timeline.fixation_s * 1000.0).round()
        ));
    }
    steps.push(match timeline.stimulus_s {
        Some(s) => format!("image {} ms then blank", (s * 1000.0).round()),
        None => "stimulus until answered".to_owned(),
    });
    steps.push(format!("clips {:?}", timeline.clip).to_lowercase());
    if let Some(t) = timeline.timeout_s {
        steps.push(format!("timeout {} ms", (t * 1000.0).round()));
    }
    out += &format!("trial   {}\n", steps.join(", "));
    let texts = &protocol.texts;
    let fonts: Vec<&str> = texts.fonts.iter().map(|f| f.name.as_str()).collect();
    out += &format!(
        "texts   {} instruction page(s){}{}\n",
        texts.instructions.len(),
        if texts.after_practice.is_some() {
            ", a screen after the practice"
        } else {
            ""
        },
        if fonts.is_empty() {
            String::new()
        } else {
            format!(", fonts {}", fonts.join(", "))
        }
    );
    let columns = protocols::RecordLayout::new(protocol).columns().len();
    out += &format!("results {columns} columns per trial row\n");
    out += &if protocol.simulation.declared {
        format!(
            "simulate planted effects on {} of {} questions, {} inattentive group(s)\n",
            protocol.simulation.measures.len(),
            protocol.questions.len(),
            protocol.simulation.inattentive.len()
        )
    } else {
        "simulate no [simulation] table: answers drawn at random\n".to_owned()
    };
    out
}

fn plan(
    protocol: &Protocol,
    participants: u32,
    seed: Option<u64>,
    json: bool,
    csv: bool,
) -> Result<(), String> {
    let seed = seed.unwrap_or(protocol.randomization.seed);
    if csv {
        return assignment_sheet(protocol, participants, seed);
    }
    let schedules = (0..participants)
        .map(|i| schedule(protocol, seed, i))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| e.to_string())?;
    if json {
        let text = serde_json::to_string_pretty(&schedules).map_err(|e| e.to_string())?;
        println!("{text}");
        return Ok(());
    }
    println!(
        "seed {seed} ({} v{})",
        protocols::rng::GENERATOR,
        protocols::rng::ALGORITHM_VERSION
    );
    for s in &schedules {
        let first: Vec<&str> = s
            .trials
            .iter()
            .take(4)
            .map(|t| t.stimulus_id.as_str())
            .collect();
        println!(
            "participant {:>3}  {:<6} {} trials: {} …",
            s.participant_index + 1,
            s.condition,
            s.trials.len(),
            first.join(", ")
        );
    }
    Ok(())
}

/// The assignment sheet: each participant number's condition (as the setup screen shows it
/// beside the number), with blank columns the experimenters fill in as they run sessions.
fn assignment_sheet(protocol: &Protocol, participants: u32, seed: u64) -> Result<(), String> {
    let mut out = csv::Writer::from_writer(std::io::stdout().lock());
    let write = |e: csv::Error| e.to_string();
    out.write_record([
        "participant_number",
        "condition",
        "condition_label",
        "participant_id",
        "computer",
        "date",
    ])
    .map_err(write)?;
    for index in 0..participants {
        let (condition, _) = protocols::assign_condition(protocol, seed, index);
        let label = protocol
            .between
            .as_ref()
            .and_then(|b| b.levels.iter().find(|l| l.name == condition))
            .map_or_else(String::new, |l| l.label.clone());
        out.write_record([
            (index + 1).to_string(),
            condition,
            label,
            String::new(),
            String::new(),
            String::new(),
        ])
        .map_err(write)?;
    }
    out.flush().map_err(|e| e.to_string())
}

/// `study-app stimuli`: the folder as the protocol sees it, then the manifest.
fn stimuli_command(protocol: &Protocol, dir: &std::path::Path, check: bool) -> Result<(), String> {
    if !dir.is_dir() {
        return Err(format!("{}: not a folder", dir.display()));
    }
    let inventory = study_app::inventory::take(protocol, dir, &mut |_| {});
    let clips = inventory.entries.iter().filter(|e| e.fps.is_some()).count();
    println!(
        "{}: {} file(s) the protocol names are ready ({} image(s), {clips} clip(s)); {} problem(s)",
        dir.display(),
        inventory.entries.len(),
        inventory.entries.len() - clips,
        inventory.problems.len()
    );
    for problem in &inventory.problems {
        println!("  problem: {problem}");
    }
    if !inventory.with_audio.is_empty() {
        println!(
            "  note: {} clip(s) have an audio track, which the session does not play (silent studies): {}",
            inventory.with_audio.len(),
            protocols::diagnostic::short_list(&inventory.with_audio)
        );
    }
    if !inventory.passed_over.is_empty() {
        println!(
            "  matched a set's pattern but not used: {}",
            protocols::diagnostic::short_list(&inventory.passed_over)
        );
    }
    if !inventory.unused.is_empty() {
        println!(
            "  not named by the protocol (left alone): {}",
            protocols::diagnostic::short_list(&inventory.unused)
        );
    }
    if check {
        return if inventory.problems.is_empty() {
            Ok(())
        } else {
            Err(format!(
                "{} of the protocol's stimulus files have problems",
                inventory.problems.len()
            ))
        };
    }
    let path = study_app::inventory::write(protocol, dir, &inventory)?;
    println!("wrote {}", path.display());
    Ok(())
}
