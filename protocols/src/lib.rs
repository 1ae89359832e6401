//! Mien's study designs as data.
//!
//! A protocol file (TOML) declares the factors and levels, the between-participants condition
//! and how participants are assigned to it, the stimulus sets and how each trial picks its
//! stimulus, practice and main phases, the questions, breaks and the randomization policy.
//! [`load`] reads and validates one, reporting every problem with `file:line:column`.
//! [`schedule`] turns a protocol, a study seed and a participant index into that
//! participant's condition and trial order, reproducibly on any machine.
//! [`record`] defines the results-CSV row that sessions write and analyses read.
//!
//! The modules stand in floors (ARCHITECTURE.md, checked by `tests/floors.rs`): foundations
//! (diagnostics, names, random streams, patterns, formulas), the validated protocol as plain
//! data (`model` and its sections), the raw TOML (`format`), the design's expansion
//! (`design`), validation (`validate`, one file per section), loading (`load`), and the run
//! time over the data (`schedule`, `record`, `simulation`).
//!
//! This crate does no I/O beyond reading the files it is given, and knows nothing of windows,
//! GPUs or data frames.

pub mod analyses;
pub mod columns;
pub mod design;
pub mod diagnostic;
pub mod display;
mod format;
pub mod formula;
pub mod level;
pub mod load;
pub mod manifest;
pub mod model;
pub mod names;
pub mod pairs;
pub mod pattern;
pub mod questionnaire;
pub mod record;
pub mod rng;
pub mod roles;
pub mod schedule;
pub mod simulation;
pub mod texts;
mod validate;

pub use design::TrialSpec;
pub use diagnostic::Diagnostic;
pub use load::{LoadError, hex_sha256, hex_sha256_reader, load, parse_bytes};
pub use model::Protocol;
pub use record::{RecordLayout, TrialRecord};
pub use schedule::{Schedule, ScheduleError, ScheduledTrial, assign_condition, schedule};

/// The reference study's protocol, as shipped in `protocols/miencap/protocol.toml`.
pub const MIENCAP_PROTOCOL_TOML: &str = include_str!("../miencap/protocol.toml");
/// Where the reference protocol lives, relative to the workspace root.
pub const MIENCAP_PROTOCOL_PATH: &str = "protocols/miencap/protocol.toml";

/// The built-in reference study (MienCap), parsed from the copy compiled into this crate.
pub fn miencap() -> Result<Protocol, LoadError> {
    parse_bytes(
        std::path::Path::new(MIENCAP_PROTOCOL_PATH),
        MIENCAP_PROTOCOL_TOML.as_bytes(),
    )
}
