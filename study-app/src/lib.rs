//! The study app's core: the session state machine, write-through storage with resume, and
//! simulated participants. The GUI is a thin egui shell over these; [`clip`] decodes video
//! stimuli.

pub mod clip;
pub mod first_start;
pub mod gui;
pub mod inventory;
pub mod launch;
pub mod media;
pub mod sequence;
pub mod session;
pub mod simulate;
pub mod stimuli;
pub mod storage;
pub mod withdraw;

/// Recorded in every row and session file.
pub const APP_VERSION: &str = env!("CARGO_PKG_VERSION");
