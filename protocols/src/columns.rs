//! The results columns Mien writes on every row whatever the protocol, in their places around
//! the protocol's own (the between factor's, the factors', the answers'), and the name of a
//! factor's role column. No factor or question may use these names (checked at load).

/// Metadata columns before the between factor's column.
pub const HEAD: &[&str] = &[
    "study_id",
    "app_version",
    "protocol_sha256",
    "participant_id",
    "session_id",
];
/// Metadata columns between the between factor's column and the factors.
pub const TRIAL: &[&str] = &[
    "seed",
    "is_practice",
    "trial_index",
    "trial_number",
    "stimulus_set",
    "stimulus_kind",
    "stimulus_id",
    "stim_file",
    "stim_sha256",
];
/// The columns of a paired trial's members, after [`TRIAL`] in a protocol with paired sets:
/// place `a` (left, or first) and place `b` (right, or second), each member's stimulus, file,
/// hash and level of the compared factor. No factor or question may use these names.
pub const PAIR: &[&str] = &[
    "pair_layout",
    "a_stimulus_id",
    "a_stim_file",
    "a_stim_sha256",
    "a_level",
    "b_stimulus_id",
    "b_stim_file",
    "b_stim_sha256",
    "b_level",
];
/// The timing column of a paired trial, after [`TAIL`]'s frame counts: how much later the
/// second member's first frame was presented than the first's (side by side: both at once,
/// ideally 0), in milliseconds.
pub const PAIR_TIMING: &str = "pair_onset_difference_ms";

/// Metadata columns after the answers.
pub const TAIL: &[&str] = &[
    "stim_onset_s",
    "frames_expected",
    "frames_presented",
    "trial_start_utc",
    "status",
];

/// The columns Mien writes on every row whatever the protocol; no factor or question may use
/// their names.
pub fn metadata_columns() -> impl Iterator<Item = &'static str> {
    HEAD.iter().chain(TRIAL).chain(TAIL).copied()
}

/// The column holding the role of a factor with roles, next to the factor's own column.
pub fn role_column(factor_column: &str) -> String {
    format!("{factor_column}_role")
}
