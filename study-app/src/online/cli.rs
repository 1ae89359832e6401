//! The command line of `study-app serve` and `study-app export`.

use std::path::{Path, PathBuf};

use protocols::Protocol;

use super::study::{ResumePolicy, ServeOptions, Study};

#[derive(Debug, clap::Args)]
pub struct ServeArgs {
    /// The stimulus folder (with its manifest.json).
    #[arg(long)]
    pub stimuli: PathBuf,
    /// The study database (SQLite; created if missing).
    #[arg(long, default_value = "study.sqlite")]
    pub db: PathBuf,
    /// Address to listen on (behind a TLS reverse proxy for a real study).
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub listen: std::net::SocketAddr,
    /// Study seed; defaults to the protocol's `randomization.seed`.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Where a participant goes when done, with `{code}` and any `{PARAMETER}` of the study
    /// link, e.g. `https://app.prolific.com/submissions/complete?cc={code}`.
    #[arg(long)]
    pub completion_url: Option<String>,
    /// The completion code `{code}` stands for.
    #[arg(long, default_value = "COMPLETED")]
    pub completed_code: String,
    /// The code `{code}` stands for when a participant does not agree to the consent (the
    /// page offers that where the protocol's `[texts] decline` is given).
    #[arg(long, default_value = "DECLINED")]
    pub declined_code: String,
    /// The code when a finished session fails the protocol's attention checks
    /// (`[exclusions] attention`).
    #[arg(long, default_value = "FAILED_CHECKS")]
    pub failed_code: String,
    /// The code when the stimuli do not load within the protocol's budget and it says
    /// `slow_preload = "end"`.
    #[arg(long, default_value = "NOT_LOADED")]
    pub preload_code: String,
    /// The link parameter that names a participant (a second start resumes their session);
    /// `none`: every visit starts a new session.
    #[arg(long, default_value = "PROLIFIC_PID")]
    pub participant_parameter: String,
    /// Whether a reloaded page continues: `allow`, `forbid`, or a maximum age in minutes.
    #[arg(long, default_value = "allow")]
    pub resume: String,
    /// Minutes without a heartbeat after which an unfinished session's slot goes back.
    #[arg(long, default_value_t = 30.0)]
    pub slot_timeout_min: f64,
    /// The experimenter's token for `/api/progress` (default: a random one, printed).
    #[arg(long)]
    pub admin_token: Option<String>,
}

pub fn serve(protocol: Protocol, args: ServeArgs) -> Result<(), String> {
    let resume = match args.resume.as_str() {
        "allow" => ResumePolicy::Allow,
        "forbid" => ResumePolicy::Forbid,
        minutes => ResumePolicy::MaxAge(
            minutes.parse::<f64>().map_err(|_| {
                format!("--resume {minutes}: give allow, forbid or a number of minutes")
            })? * 60.0,
        ),
    };
    let admin_token = match args.admin_token {
        Some(t) => t,
        None => super::study::new_token()?,
    };
    let options = ServeOptions {
        seed: args.seed.unwrap_or(protocol.randomization.seed),
        stimuli: args.stimuli,
        database: args.db,
        completion_url: args.completion_url,
        completed_code: args.completed_code,
        declined_code: args.declined_code,
        failed_code: args.failed_code,
        preload_code: args.preload_code,
        participant_parameter: (args.participant_parameter != "none")
            .then_some(args.participant_parameter),
        resume,
        slot_timeout_s: args.slot_timeout_min * 60.0,
        admin_token: admin_token.clone(),
    };
    let study = Study::open(protocol, options)?;
    super::serve(study, args.listen, |bound| {
        println!("serving on http://{bound}/ (progress: Authorization: Bearer {admin_token})");
    })
}

pub fn export(protocol: &Protocol, db: &Path, out: &Path) -> Result<(), String> {
    if !db.is_file() {
        return Err(format!("{}: no such study database", db.display()));
    }
    let db = super::db::Database::open(db, protocol).map_err(|e| e.to_string())?;
    let exported = super::export::export(&db, protocol, out)?;
    println!(
        "exported {} sessions ({} rows) into {}; {} without consent; {} still on their last questionnaires (export again later); online sessions: {}",
        exported.sessions,
        exported.rows,
        out.join(&protocol.study.id).display(),
        exported.empty,
        exported.waiting,
        exported.table.display()
    );
    Ok(())
}
