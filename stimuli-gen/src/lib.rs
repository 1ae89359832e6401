//! Stimulus generation for Mien (issues 5 and 6): characters and rigs, human performances, the
//! three capture methods, offscreen wgpu rendering, landmarks, PNG/MP4 encoding and the
//! SHA-256 manifest. Not built yet; this crate holds its place in the workspace.
