//! `analysis`: statistics on long-format trial CSVs.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

use analysis::{Adjustment, AnalysisOptions, Spec, analyze, load_csv, table};
use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(
    name = "analysis",
    version,
    about = "Repeated-measures ANOVA, post-hoc tests and assumption checks for Mien (or any long-format) CSVs",
    after_help = "Example (a 3 × 2 design of the style-uncanny example protocol's sessions):\n  \
        analysis anova results.csv --subject participant_id --within style,animation_source \\\n    \
        --dv naturalness --where is_practice=false\n\
        Add --between condition for a mixed design, --json for one JSON object.\n\
        The whole study report from a results folder:\n  \
        analysis report results/miencap --out report/\n\
        How many participants the design needs (the protocol's [simulation] effects):\n  \
        analysis power --n 12,24,36,48 --out power/"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Repeated-measures (or mixed) ANOVA with Mauchly's test, GG/HF/LB corrections,
    /// pairwise comparisons, Shapiro-Wilk and boxplot outliers.
    Anova(AnovaArgs),
    /// The study report from session CSVs, as the protocol's plan declares: exclusions, an
    /// ANOVA per analysis, between level and measure, mixed ANOVAs, post-hoc and
    /// nonparametric tests, confusion matrices and heatmaps, bar charts, APA text; Markdown,
    /// HTML, JSON and CSV tables.
    Report(ReportArgs),
    /// Power by simulation of the protocol's exact design: simulated studies at each sample
    /// size, effects from the protocol's [simulation] table or a pilot, each analysed as the
    /// report would; power ± Monte-Carlo SE per effect as a table, JSON and power curves.
    Power(PowerArgs),
}

#[derive(Debug, clap::Args)]
struct PowerArgs {
    /// The protocol whose design is simulated; defaults to the built-in reference study.
    #[arg(long)]
    protocol: Option<PathBuf>,
    /// Sample sizes: participants per simulated study, all between groups together.
    #[arg(long = "n", value_delimiter = ',', default_value = "12,24,36,48")]
    sample_sizes: Vec<u32>,
    /// Simulated studies per sample size.
    #[arg(long, default_value_t = 1000)]
    simulations: u32,
    /// Seed of the simulated studies (default: the protocol's randomization seed).
    #[arg(long)]
    seed: Option<u64>,
    /// Significance level of each effect.
    #[arg(long, default_value_t = 0.05)]
    alpha: f64,
    /// A pilot's results (folders or trial CSVs): effects, SDs and covariances from its cell
    /// means instead of the protocol's [simulation] table. Its participants are read as the
    /// report reads them (sessions started with `study-app run --pilot` are left out: collect
    /// a pilot study under ordinary participant ids).
    #[arg(long, value_name = "RESULTS")]
    pilot: Vec<PathBuf>,
    /// Output folder (created; its power.* files are replaced).
    #[arg(long, default_value = "power")]
    out: PathBuf,
    /// Worker threads (default: one per core); the result is the same for any number.
    #[arg(long)]
    threads: Option<usize>,
    /// No progress line on stderr.
    #[arg(long)]
    quiet: bool,
}

#[derive(Debug, clap::Args)]
struct ReportArgs {
    /// Results folders (searched for *_trials.csv) or trial CSV files.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// The protocol the data were collected with; defaults to the built-in reference study.
    #[arg(long)]
    protocol: Option<PathBuf>,
    /// Output folder (created; files in it are replaced).
    #[arg(long, default_value = "report")]
    out: PathBuf,
    /// Column mapping for other tools' files: OURS=THEIRS, e.g. participant_id=subject_nr.
    #[arg(long = "map", value_name = "OURS=THEIRS", value_parser = parse_pair)]
    map: Vec<(String, String)>,
    /// Level mapping applied to every design column: THEIRS=OURS, e.g. happy=happiness.
    #[arg(long = "recode", value_name = "THEIRS=OURS", value_parser = parse_pair)]
    recode: Vec<(String, String)>,
    /// Keep only rows where the file's COLUMN equals VALUE (e.g. jsPsych trial_type); repeatable.
    #[arg(long = "where", value_name = "COLUMN=VALUE", value_parser = parse_pair)]
    filters: Vec<(String, String)>,
    /// Also a confusion-matrix figure per level of this factor (e.g. `character`), besides
    /// the protocol's `[[confusions]] per`.
    #[arg(long, value_name = "FACTOR")]
    confusion_per: Option<String>,
    /// Also a confusion-matrix figure per level of the protocol's character factor (the
    /// factor with roles): `--confusion-per` with that factor.
    #[arg(long)]
    per_character: bool,
    /// Analyse despite participants with missing design cells (a session ended early):
    /// they are excluded listwise from each ANOVA and listed in the report. Without it such
    /// data are refused.
    #[arg(long)]
    allow_incomplete: bool,
    /// Keep every participant and trial: list who the protocol's `[exclusions]` rules would
    /// leave out, and why, without leaving them out.
    #[arg(long)]
    no_exclusions: bool,
    /// Also write report.R: R afex reproducing every ANOVA from the report's data/ and
    /// checking F and p against its tables/.
    #[arg(long)]
    emit_r: bool,
    /// No progress line on stderr.
    #[arg(long)]
    quiet: bool,
}

#[derive(Debug, clap::Args)]
struct AnovaArgs {
    /// Long-format CSV: one row per trial (rows of a cell are averaged per participant).
    file: PathBuf,
    /// Column identifying the participant.
    #[arg(long)]
    subject: String,
    /// Within-participants factor columns, comma-separated, in the order effects are named.
    #[arg(long, value_delimiter = ',', required = true)]
    within: Vec<String>,
    /// The dependent-variable column (numeric; NA, n/a, . or empty are missing).
    #[arg(long)]
    dv: String,
    /// Between-participants factor column (mixed design).
    #[arg(long)]
    between: Option<String>,
    /// Keep only rows where COLUMN equals VALUE; repeatable.
    #[arg(long = "where", value_name = "COLUMN=VALUE", value_parser = parse_pair)]
    filters: Vec<(String, String)>,
    /// Level order of a factor, e.g. `method=blendshape,nrt,rt`; repeatable.
    #[arg(long = "levels", value_name = "FACTOR=L1,L2,…", value_parser = parse_pair)]
    levels: Vec<(String, String)>,
    /// Simple-effects comparisons of FACTOR within each level of BY, e.g. `method:character`.
    #[arg(long, value_name = "FACTOR:BY", value_parser = parse_simple)]
    simple: Vec<(String, String)>,
    /// Wide file (SPSS style): one row per participant, one column per cell named by its
    /// levels joined with SEP (default `_`), e.g. `mira_anger_nrt`.
    #[arg(long, value_name = "SEP", num_args = 0..=1, default_missing_value = "_")]
    wide: Option<String>,
    /// Which adjusted p-value the table shows (both are in --json).
    #[arg(long, value_enum, default_value_t = Adjustment::Bonferroni)]
    padjust: Adjustment,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    json: bool,
}

fn parse_pair(text: &str) -> Result<(String, String), String> {
    text.split_once('=')
        .map(|(k, v)| (k.trim().to_owned(), v.trim().to_owned()))
        .filter(|(k, _)| !k.is_empty())
        .ok_or_else(|| format!("expected NAME=VALUE, got `{text}`"))
}

fn parse_simple(text: &str) -> Result<(String, String), String> {
    text.split_once(':')
        .map(|(k, v)| (k.trim().to_owned(), v.trim().to_owned()))
        .ok_or_else(|| format!("expected FACTOR:BY, got `{text}`"))
}

fn main() -> ExitCode {
    // Tables end quietly when the reader goes away (`analysis anova … | head`).
    sigpipe::reset();
    let result = match Cli::parse().command {
        Command::Anova(args) => anova(args),
        Command::Report(args) => report(args),
        Command::Power(args) => power(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::FAILURE
        }
    }
}

fn anova(args: AnovaArgs) -> Result<(), String> {
    let level_order: BTreeMap<String, Vec<String>> = args
        .levels
        .iter()
        .map(|(factor, levels)| {
            (
                factor.clone(),
                levels.split(',').map(|l| l.trim().to_owned()).collect(),
            )
        })
        .collect();
    let spec = Spec {
        subject: args.subject,
        within: args.within,
        dv: args.dv,
        between: args.between,
        filters: args.filters,
        level_order,
        wide_separator: args.wide,
    };
    let loaded = load_csv(&args.file, &spec).map_err(|e| e.to_string())?;
    let options = AnalysisOptions {
        simple: args.simple,
    };
    let report =
        analyze(&loaded, &spec, &options).map_err(|e| format!("{}: {e}", args.file.display()))?;
    if args.json {
        let text = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
        println!("{text}");
    } else {
        print!("{}", table::render(&report, args.padjust));
    }
    Ok(())
}

fn report(args: ReportArgs) -> Result<(), String> {
    let protocol = match &args.protocol {
        Some(path) => protocols::load(path),
        None => protocols::miencap(),
    }
    .map_err(|e| e.to_string())?;
    let mut confusion_per = args.confusion_per;
    if let Some(name) = &confusion_per
        && protocol.factor(name).is_none()
    {
        let names: Vec<&str> = protocol.factors.iter().map(|f| f.name.as_str()).collect();
        return Err(format!(
            "--confusion-per {name}: the protocol has no factor `{name}`\n  help: its factors are {}",
            names.join(", ")
        ));
    }
    if args.per_character {
        match protocol.character_factor() {
            Some(f) => confusion_per = Some(f.name.clone()),
            None => {
                return Err("--per-character: the protocol has no character factor (a factor with `roles`)\n  help: name the factor with --confusion-per FACTOR".to_owned());
            }
        }
    }
    let options = analysis::report::ReportOptions {
        out: args.out.clone(),
        mapping: analysis::report::trials::Mapping {
            columns: args.map.into_iter().collect(),
            levels: args.recode.into_iter().collect(),
            filters: args.filters,
        },
        confusion_per,
        allow_incomplete: args.allow_incomplete,
        no_exclusions: args.no_exclusions,
        emit_r: args.emit_r,
    };
    let started = std::time::Instant::now();
    // The progress line lives here, in the shell; the library only reports each step.
    let bar = (!args.quiet).then(|| {
        let bar = indicatif::ProgressBar::new_spinner();
        bar.set_style(
            indicatif::ProgressStyle::with_template("{spinner} {elapsed_precise} {msg}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
        );
        bar
    });
    let mut progress = |message: &str| {
        if let Some(bar) = &bar {
            bar.set_message(message.to_owned());
            bar.tick();
        }
    };
    let result = analysis::report::run(&protocol, &args.inputs, &options, &mut progress);
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    let report = result.map_err(|e| e.to_string())?;
    eprintln!(
        "report: {} participants, {} analyses, {} confusion matrices → {} ({:.2} s)",
        report.participants,
        report.analyses.len(),
        report.confusion.len(),
        args.out.join("report.html").display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

fn power(args: PowerArgs) -> Result<(), String> {
    let protocol = match &args.protocol {
        Some(path) => protocols::load(path),
        None => protocols::miencap(),
    }
    .map_err(|e| e.to_string())?;
    let options = analysis::power::PowerOptions {
        sample_sizes: args.sample_sizes,
        simulations: args.simulations,
        seed: args.seed.unwrap_or(protocol.randomization.seed),
        alpha: args.alpha,
    };
    let started = std::time::Instant::now();
    let mut progress = |message: &str| {
        if !args.quiet {
            eprintln!("power: {message}");
        }
    };
    let pilot = if args.pilot.is_empty() {
        None
    } else {
        let report_options = analysis::report::ReportOptions::new(args.out.clone());
        Some(
            analysis::power::pilot::read(&protocol, &args.pilot, &report_options, &mut progress)
                .map_err(|e| e.to_string())?,
        )
    };
    let effects = match &pilot {
        Some(model) => analysis::power::Effects::Pilot(model),
        None => analysis::power::Effects::Protocol,
    };
    let mut builder = rayon::ThreadPoolBuilder::new();
    match args.threads {
        Some(0) => return Err("--threads 0: at least one thread".to_owned()),
        Some(threads) => builder = builder.num_threads(threads),
        None => {}
    }
    let pool = builder.build().map_err(|e| e.to_string())?;
    let result = pool
        .install(|| analysis::power::power(&protocol, effects, &options, &mut progress))
        .map_err(|e| e.to_string())?;
    let written =
        analysis::power::write_outputs(&protocol, &result, &args.out).map_err(|e| e.to_string())?;
    print!("{}", analysis::power::tables(&protocol, &result));
    eprintln!(
        "power: {} sample sizes × {} simulated studies → {} ({:.2} s)",
        result.sample_sizes.len(),
        result.simulations,
        written
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
