//! The protocol file as written (TOML, format version 1), before validation.
//!
//! Every value that validation may complain about is kept [`Spanned`] so the complaint can name
//! its line and column. `deny_unknown_fields` everywhere: a misspelt key is an error with a
//! did-you-mean, never silently ignored.

use std::collections::BTreeMap;

use serde::Deserialize;
use toml::Spanned;

pub type Str = Spanned<String>;
pub type StrMap = Spanned<BTreeMap<Str, Str>>;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawProtocol {
    pub format_version: Spanned<i64>,
    pub study: RawStudy,
    pub factors: Spanned<Vec<RawFactor>>,
    pub between: Option<RawBetween>,
    pub stimulus_sets: Spanned<Vec<RawStimulusSet>>,
    pub practice: Option<RawPhase>,
    pub main: RawPhase,
    pub questions: Spanned<Vec<RawQuestion>>,
    pub breaks: Option<RawBreaks>,
    pub randomization: Option<RawRandomization>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawStudy {
    pub id: Str,
    pub version: Str,
    #[serde(default)]
    pub title: String,
    #[serde(default)]
    pub description: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawFactor {
    pub name: Str,
    #[serde(default)]
    pub description: String,
    pub levels: Spanned<Vec<Str>>,
    /// Display labels per level; levels without one are shown by name.
    pub labels: Option<StrMap>,
    /// Only for a character factor: `primary` or `secondary` for every level.
    pub roles: Option<StrMap>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawBetween {
    pub name: Str,
    #[serde(default)]
    pub description: String,
    pub levels: Spanned<Vec<Str>>,
    pub labels: Option<StrMap>,
    pub assignment: Str,
    pub block_size: Option<Spanned<i64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawStimulusSet {
    pub id: Str,
    pub kind: Str,
    #[serde(default)]
    pub description: String,
    /// Factors crossed: one trial per combination of their levels.
    pub cross: Option<Spanned<Vec<Str>>>,
    /// Factors held at one level for every trial of the set.
    pub fixed: Option<StrMap>,
    /// Template of the stimulus id, e.g. `"{character}_{emotion}_{method}"`.
    pub stimulus_id: Str,
    /// Stimulus file template per level of the between factor (or `default`), relative to the
    /// stimulus folder, e.g. `image = "images/{stimulus_id}.png"`.
    pub files: StrMap,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawPhase {
    pub sets: Spanned<Vec<Str>>,
    pub repeat: Option<Spanned<i64>>,
    /// The number of trials the design is meant to yield; checked against the sets.
    pub expected_trials: Option<Spanned<i64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawQuestion {
    pub id: Str,
    pub kind: Str,
    pub prompt: Str,
    /// The results-CSV column this answer goes to.
    pub column: Str,
    pub options: Option<Spanned<Vec<Str>>>,
    pub labels: Option<StrMap>,
    /// For a choice: the factor whose level is the correct answer.
    pub correct_factor: Option<Str>,
    pub min: Option<Spanned<i64>>,
    pub max: Option<Spanned<i64>>,
    pub min_label: Option<Str>,
    pub max_label: Option<Str>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawBreaks {
    pub every: Spanned<i64>,
    #[serde(default)]
    pub message: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawRandomization {
    pub seed: Option<Spanned<i64>>,
    pub order: Option<Str>,
    /// Attributes that two consecutive trials may not share.
    pub no_repeat: Option<Spanned<Vec<Str>>>,
    /// Longest allowed run of consecutive trials sharing an attribute's value.
    pub max_run: Option<Spanned<BTreeMap<Str, Spanned<i64>>>>,
    pub max_attempts: Option<Spanned<i64>>,
}
