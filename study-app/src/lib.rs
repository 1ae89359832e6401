//! The study app's core: the session state machine (`session`), the runner every front end
//! drives (`runner`: the session with its storage, clock and media), write-through storage
//! with resume, and simulated participants. The window (`gui`) is a thin egui view over the
//! runner; ARCHITECTURE.md maps the modules and their layers.

pub mod clip;
pub mod decode;
pub mod first_start;
pub mod frames;
pub mod gui;
pub mod hash;
pub mod inventory;
pub mod launch;
pub mod media;
pub mod online;
pub mod runner;
pub mod sequence;
pub mod session;
pub mod setup;
pub mod simulate;
pub mod stimuli;
pub mod storage;
pub mod stream;
pub mod withdraw;

/// Recorded in every row and session file.
pub const APP_VERSION: &str = env!("CARGO_PKG_VERSION");
