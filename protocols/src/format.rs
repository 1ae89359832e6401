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
    /// Planted effects for `study-app simulate` (format 2).
    pub simulation: Option<Spanned<RawSimulation>>,
    /// Participant-facing texts and fonts (format 2; a consent text is required there).
    pub texts: Option<Spanned<RawTexts>>,
    /// The trial's time course (format 2).
    pub timeline: Option<Spanned<RawTimeline>>,
    /// What `analysis report` runs (format 2); defaults from the design when absent.
    pub analyses: Option<Spanned<Vec<Spanned<RawAnalysis>>>>,
    /// The report's confusion-matrix figures (format 2).
    pub confusions: Option<Spanned<Vec<Spanned<RawConfusion>>>>,
    /// Which participants and trials the report leaves out, and why (format 2).
    pub exclusions: Option<Spanned<RawExclusions>>,
    /// Raised limits for designs beyond the defaults (format 2).
    pub limits: Option<Spanned<RawLimits>>,
    /// Pages of fields before or after the trials (format 2).
    pub questionnaires: Option<Spanned<Vec<RawQuestionnaire>>>,
    /// Which factor is the character, the performance, the capture method (format 2).
    pub roles: Option<Spanned<RawRoles>>,
}

/// `[roles]` (format 2): each role's factor, and per role what its levels stand for where a
/// level's name is not itself the value.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawRoles {
    pub character: Option<Str>,
    pub performance: Option<Str>,
    pub method: Option<Str>,
    pub characters: Option<StrMap>,
    pub performances: Option<StrMap>,
    pub methods: Option<StrMap>,
}

/// `[limits]` (format 2).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLimits {
    pub trials_per_session: Option<Spanned<i64>>,
    pub levels_per_factor: Option<Spanned<i64>>,
    pub schedule_attempts: Option<Spanned<i64>>,
}

/// `[exclusions]` (format 2).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawExclusions {
    pub attention: Option<Spanned<RawAttention>>,
    pub response_time: Option<Spanned<RawResponseTime>>,
    pub min_answered_share: Option<Spanned<f64>>,
    pub straight_lining: Option<Spanned<RawStraightLining>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawAttention {
    pub sets: Spanned<Vec<Str>>,
    pub question: Option<Str>,
    pub min_accuracy: Spanned<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawResponseTime {
    pub min_s: Option<Spanned<f64>>,
    pub max_s: Option<Spanned<f64>>,
    pub max_share_outside: Option<Spanned<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawStraightLining {
    pub max_share: Spanned<f64>,
}

/// `[[analyses]]`: one repeated-measures design of the report (format 2).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawAnalysis {
    pub id: Option<Str>,
    pub sets: Option<Spanned<Vec<Str>>>,
    pub within: Option<Spanned<Vec<Str>>>,
    pub measures: Option<Spanned<Vec<Str>>>,
    /// `none`, `separate`, `mixed` or `both`.
    pub between: Option<Str>,
    /// `mauchly`, `greenhouse-geisser` or `huynh-feldt`.
    pub sphericity: Option<Str>,
    /// `bonferroni` or `holm`.
    pub adjust: Option<Str>,
    pub descriptives: Option<Spanned<Vec<Spanned<Vec<Str>>>>>,
    pub bars: Option<Spanned<RawBars>>,
    /// `never`, `always` or `when-not-normal`.
    pub nonparametric: Option<Str>,
    /// With `when-not-normal`: the share of cells with Shapiro-Wilk p < .05 above which the
    /// nonparametric tests run.
    pub non_normal_share: Option<Spanned<f64>>,
    /// Trial-level mixed models, lme4 formulas over the analysis's factors, the between
    /// factor, `participant`, `stimulus` and question ids.
    pub mixed_models: Option<Spanned<Vec<Str>>>,
    /// Ordinal models (cumulative link, as R `ordinal`) of scale questions, the same
    /// formulas with random intercepts only.
    pub ordinal_models: Option<Spanned<Vec<Str>>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawBars {
    pub groups: Option<Str>,
    pub bars: Str,
}

/// `[[confusions]]`: one confusion-matrix figure (format 2).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawConfusion {
    pub question: Option<Str>,
    pub rows: Option<Str>,
    pub columns: Option<Str>,
    pub per: Option<Str>,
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
    /// The results column of the factor's level (format 2); default: the factor's name.
    pub column: Option<Str>,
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
    /// The results column of the participant's level (format 2); default `condition`.
    pub column: Option<Str>,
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
    /// Files picked from the folder by name (format 2): the `files` are then patterns.
    pub select: Option<Spanned<RawSelect>>,
    /// Frames per second of the set's image sequences (format 2): file templates whose name
    /// holds a run of `#` (`frames/{stimulus_id}/f_####.png`), one image per frame.
    pub frame_rate: Option<Spanned<f64>>,
    /// The set's trials show two of its stimuli (format 2).
    pub pairs: Option<Spanned<RawPairs>>,
}

/// `[stimulus_sets.pairs]` (format 2).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawPairs {
    /// The crossed factor whose levels are compared.
    pub compare: Option<Str>,
    /// The compared levels (default: all of the factor's).
    pub levels: Option<Spanned<Vec<Str>>>,
    /// Each other level against this one (default: every pair).
    pub against: Option<Str>,
    /// The known-better level of catch pairs.
    pub better: Option<Str>,
    /// Each stimulus against itself (catch trials).
    pub identical: Option<Spanned<bool>>,
    /// `side_by_side` (default) or `sequential`.
    pub layout: Option<Str>,
    /// Blank between the members of a sequential pair (default 500 ms).
    pub gap_ms: Option<Spanned<f64>>,
    /// `random` (default) or `counterbalanced`.
    pub positions: Option<Str>,
}

/// `[stimulus_sets.select]`: the set's `files` are patterns ([`crate::pattern`]) whose
/// `{fields}` are read from each file's name.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSelect {
    /// Field → (text in the name → level or value), e.g. `emotion = { "05" = "anger" }`.
    pub codes: Option<Spanned<BTreeMap<Str, StrMap>>>,
    /// Field → the only value kept (after its codes), e.g. `modality = "video-only"`.
    pub keep: Option<StrMap>,
    /// Files per cell of the crossed factors (default 1); above 1 each is its own stimulus,
    /// numbered by `{copy}` in the stimulus id.
    pub per_cell: Option<Spanned<i64>>,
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
    /// The results-CSV column this answer goes to; default: the question's id.
    pub column: Option<Str>,
    /// The column of the response time (format 2); default `rt_<id>_s`.
    pub rt_column: Option<Str>,
    /// Whether Continue waits for this answer (format 2); default true.
    pub required: Option<Spanned<bool>>,
    pub options: Option<Spanned<Vec<Str>>>,
    pub labels: Option<StrMap>,
    /// For a choice: `fixed` (declared order) or `shuffle` (per participant; format 2).
    pub order: Option<Str>,
    /// For a choice: the factor whose level is the correct answer.
    pub correct_factor: Option<Str>,
    /// The column of the 1/0 correctness (format 2); default `<id>_correct`.
    pub correct_column: Option<Str>,
    /// Scale and slider ends; integers for a scale, any numbers for a slider.
    pub min: Option<Spanned<f64>>,
    pub max: Option<Spanned<f64>>,
    pub min_label: Option<Str>,
    pub max_label: Option<Str>,
    /// Option name (choice) or point (scale) → the key that answers it (format 2).
    pub keys: Option<StrMap>,
    /// For a preference: whether "no preference" is offered (format 2).
    pub tie: Option<Spanned<bool>>,
    /// For a preference: the column of the chosen member's level (format 2).
    pub level_column: Option<Str>,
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

/// `[simulation]`: what simulated participants answer (format 2).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSimulation {
    /// Seconds from stimulus onset to the first answer: `[low, high]`, uniform.
    pub rt_s: Option<Spanned<Vec<Spanned<f64>>>>,
    /// Seconds from the first answer to Continue.
    pub continue_s: Option<Spanned<f64>>,
    /// Seconds before each stimulus onset.
    pub iti_s: Option<Spanned<f64>>,
    /// Seconds a break lasts.
    pub break_s: Option<Spanned<f64>>,
    pub measures: Option<Spanned<Vec<Spanned<RawMeasure>>>>,
    pub inattentive: Option<Spanned<Vec<Spanned<RawInattentive>>>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawMeasure {
    pub question: Str,
    /// Choice scored against a factor: probability of the correct option. Scale or slider:
    /// the mean answer.
    pub mean: Option<Spanned<f64>>,
    pub participant_noise: Option<Spanned<RawNoise>>,
    pub trial_noise: Option<Spanned<RawNoise>>,
    /// A scale or slider: the SD of one answer around its mean (normal), instead of the two
    /// noises.
    pub sd: Option<Spanned<f64>>,
    /// With `sd`: the correlation of two answers of one participant.
    pub correlation: Option<Spanned<f64>>,
    pub effects: Option<Spanned<Vec<Spanned<RawEffect>>>>,
    /// Target level → the option wrong answers to it go to.
    pub confusions: Option<StrMap>,
    /// Seconds after the first answer that this question is answered.
    pub answer_s: Option<Spanned<f64>>,
    /// A preference: each compared level's worth (its Bradley–Terry scale value, log-odds).
    pub worth: Option<Spanned<BTreeMap<Str, Spanned<f64>>>>,
    /// A preference: log-odds added for the member in place `a` (left, or first).
    pub position_bias: Option<Spanned<f64>>,
    /// A preference offering no preference: the probability of that answer.
    pub tie_share: Option<Spanned<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawNoise {
    /// Uniform on `[-w, w)`.
    pub uniform: Option<Spanned<f64>>,
    /// Normal with this standard deviation.
    pub normal: Option<Spanned<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawEffect {
    /// Factor (or `stimulus_set`, `stimulus_id`) → level; all must match.
    #[serde(rename = "where")]
    pub cell: StrMap,
    pub shift: Spanned<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawInattentive {
    /// 1-based participant numbers.
    pub participants: Spanned<Vec<Spanned<i64>>>,
    /// `random` (any option) or `attentive` (as the measures say).
    pub choices: Option<Str>,
    /// `constant` (one value per participant and question), `random` or `attentive`.
    pub ratings: Option<Str>,
    /// Response times replacing `[simulation] rt_s` (too-fast responders).
    pub rt_s: Option<Spanned<Vec<Spanned<f64>>>>,
}

/// `[texts]`: every participant-facing text (format 2).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawTexts {
    pub consent_title: Option<Str>,
    pub consent: Option<Str>,
    pub agree: Option<Str>,
    pub decline: Option<Str>,
    pub instructions_title: Option<Str>,
    pub instructions: Option<Spanned<Vec<Str>>>,
    pub next: Option<Str>,
    pub begin: Option<Str>,
    pub after_practice: Option<Str>,
    #[serde(rename = "continue")]
    pub continue_label: Option<Str>,
    pub practice: Option<Str>,
    pub optional: Option<Str>,
    pub break_title: Option<Str>,
    pub pause_title: Option<Str>,
    pub pause: Option<Str>,
    pub resume: Option<Str>,
    pub end: Option<Str>,
    pub enter_hint: Option<Str>,
    pub progress: Option<Str>,
    pub write_error: Option<Str>,
    pub answer_required: Option<Str>,
    pub not_a_number: Option<Str>,
    pub whole_number: Option<Str>,
    pub number_range: Option<Str>,
    pub too_long: Option<Str>,
    pub preloading: Option<Str>,
    pub slow_preload: Option<Str>,
    /// Font files relative to the protocol, drawing these texts.
    pub fonts: Option<Spanned<Vec<Str>>>,
}

/// `[timeline]`: the time course of every trial (format 2).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawTimeline {
    pub iti_ms: Option<Spanned<i64>>,
    pub fixation_ms: Option<Spanned<i64>>,
    pub stimulus_ms: Option<Spanned<i64>>,
    /// `once` or `loop`.
    pub clip: Option<Str>,
    pub timeout_ms: Option<Spanned<i64>>,
    /// `none`, `text` or `bar`.
    pub progress: Option<Str>,
    /// The stimulus area's side in screen pixels.
    pub stimulus_px: Option<Spanned<i64>>,
    /// The stimulus area's side in degrees of visual angle (the lab machine's display profile
    /// converts it to pixels).
    pub stimulus_degrees: Option<Spanned<f64>>,
    /// Online: how long the page may take to load the session's stimuli before the trials.
    pub preload_budget_ms: Option<Spanned<i64>>,
    /// Online, past that budget: `wait` (and say so) or `end` (the session, with its code).
    pub slow_preload: Option<Str>,
}

/// `[[questionnaires]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawQuestionnaire {
    pub id: Str,
    pub when: Str,
    pub title: Option<Str>,
    pub fields: Spanned<Vec<RawField>>,
}

/// One field of a questionnaire.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawField {
    pub id: Str,
    pub kind: Str,
    pub prompt: Str,
    pub required: Option<Spanned<bool>>,
    pub options: Option<Spanned<Vec<Str>>>,
    pub labels: Option<StrMap>,
    pub min: Option<Spanned<f64>>,
    pub max: Option<Spanned<f64>>,
    pub integer: Option<Spanned<bool>>,
    pub max_chars: Option<Spanned<i64>>,
}
