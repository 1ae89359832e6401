//! The validated study protocol: plain data, every reference checked.

use std::collections::BTreeMap;

use serde::Serialize;

pub use crate::level::Level;

/// Attribute names a trial has besides its factors; usable in randomization constraints and
/// templates.
pub const STIMULUS_ID_ATTRIBUTE: &str = "stimulus_id";
pub const STIMULUS_SET_ATTRIBUTE: &str = "stimulus_set";
/// The 1-based number of a stimulus among its cell's files, in the stimulus id of a set that
/// selects several files per cell.
pub const COPY_ATTRIBUTE: &str = "copy";

/// A study design, loaded from a protocol file and validated.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Protocol {
    pub study: Study,
    pub factors: Vec<Factor>,
    pub between: Option<Between>,
    pub stimulus_sets: Vec<StimulusSet>,
    /// Practice trials, always presented first in their declared order.
    pub practice: Phase,
    pub main: Phase,
    pub questions: Vec<Question>,
    /// Questionnaires before and after the trials, in declared order.
    pub questionnaires: Vec<crate::questionnaire::Questionnaire>,
    /// Offer a break after every this many main trials; `None` for no breaks.
    pub breaks: Option<Breaks>,
    pub randomization: Randomization,
    /// Every participant-facing text, and the fonts that draw them.
    pub texts: crate::texts::Texts,
    /// The time course of a trial.
    pub timeline: crate::texts::Timeline,
    /// What simulated participants answer: the protocol's `[simulation]` table, or neutral
    /// defaults (no planted effects) when it has none.
    pub simulation: crate::simulation::spec::SimulationSpec,
    /// What `analysis report` runs: `[[analyses]]`/`[[confusions]]`, or the defaults.
    pub report: crate::analyses::ReportPlan,
    /// Which factor is the character, the performance and the capture method, for a
    /// generator: the `[roles]` table, or `None` when the protocol has none.
    pub roles: Option<crate::roles::Roles>,
    /// The protocol file's `format_version` (1 or 2; both are read).
    pub format_version: i64,
    /// SHA-256 (hex) of the protocol file's bytes, recorded with every session.
    pub sha256: String,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Study {
    pub id: String,
    pub version: String,
    pub title: String,
    pub description: String,
}

/// The role a character level plays in the design.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CharacterRole {
    Primary,
    Secondary,
}

impl CharacterRole {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Primary => "primary",
            Self::Secondary => "secondary",
        }
    }
}

/// A within-participants factor with its levels in declared order.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Factor {
    pub name: String,
    /// The results column holding the trial's level.
    pub column: String,
    pub description: String,
    pub levels: Vec<Level>,
    /// Present only for a character factor; one role per level, same order as `levels`.
    pub roles: Option<Vec<CharacterRole>>,
}

impl Factor {
    pub fn level_names(&self) -> impl Iterator<Item = &str> {
        self.levels.iter().map(|l| l.name.as_str())
    }

    pub fn role_of(&self, level: &str) -> Option<CharacterRole> {
        let roles = self.roles.as_ref()?;
        let index = self.levels.iter().position(|l| l.name == level)?;
        roles.get(index).copied()
    }
}

/// How participants are assigned to the between-participants conditions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case", tag = "scheme")]
pub enum Assignment {
    /// Permuted blocks of `block_size` (a multiple of the number of levels): each block holds
    /// every level equally often, in a seeded random order.
    PermutedBlocks { block_size: usize },
    /// Participant i gets level i mod L.
    Alternating,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Between {
    pub name: String,
    /// The results column holding the participant's level.
    pub column: String,
    pub description: String,
    pub levels: Vec<Level>,
    pub assignment: Assignment,
}

/// What a stimulus set's stimuli show.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StimulusKind {
    /// The human performance itself.
    Human,
    /// A rendered character driven by a capture method.
    Character,
}

impl StimulusKind {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Human => "human",
            Self::Character => "character",
        }
    }
}

/// A family of stimuli: the crossing of some factors, with others held fixed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StimulusSet {
    pub id: String,
    pub kind: StimulusKind,
    pub description: String,
    /// Crossed factor names, in declared order (the first varies slowest).
    pub cross: Vec<String>,
    /// Factor name → level, for every trial of the set.
    pub fixed: BTreeMap<String, String>,
    pub stimulus_id: Template,
    /// Between level (or `default`) → file template (with `select`: the pattern its files'
    /// names match).
    pub files: BTreeMap<String, Template>,
    /// Files picked from the stimulus folder by name, instead of named by the template.
    pub select: Option<Selection>,
    /// Frames per second of the set's image sequences (templates with a `#` run).
    pub frame_rate: Option<f64>,
    /// Its trials show two of its stimuli, compared by a preference question.
    pub pairs: Option<crate::pairs::Pairs>,
}

impl StimulusSet {
    /// The gap between the members of this set's sequential pairs; `None` for single stimuli
    /// and side-by-side pairs.
    pub fn sequential_gap_s(&self) -> Option<f64> {
        self.pairs.as_ref()?.layout.gap_s()
    }
}

/// Whether a stimulus path names an image sequence: an image whose file name (not a folder)
/// holds a run of `#`, one digit each (`f_####.png` is `f_0001.png`, `f_0002.png`, …), as Blender, Maya and
/// Nuke write frame numbers.
pub fn is_image_sequence(file: &str) -> bool {
    let name = file.rsplit(['/', '\\']).next().unwrap_or(file);
    let image = [".png", ".jpg", ".jpeg", ".webp"]
        .iter()
        .any(|ext| name.to_ascii_lowercase().ends_with(ext));
    image && name.contains('#')
}

/// Whether a stimulus path is presented as a clip: a video file or an image sequence.
pub fn is_clip_path(file: &str) -> bool {
    let lower = file.to_ascii_lowercase();
    lower.ends_with(".mp4") || lower.ends_with(".mov") || is_image_sequence(file)
}

/// How a set picks its files by name (`[stimulus_sets.select]`): each file whose name matches
/// the set's pattern, whose fields pass `keep`, gives the levels of the crossed factors its
/// fields name (through `codes`); every cell of the crossing needs exactly `per_cell` files.
/// The files are bound to stimulus ids in the folder's manifest (`study-app stimuli`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Selection {
    /// Field → text in a file's name → the level or value it stands for.
    pub codes: BTreeMap<String, BTreeMap<String, String>>,
    /// Field → the only value (after `codes`) a file may have to be used.
    pub keep: BTreeMap<String, String>,
    pub per_cell: usize,
}

impl Selection {
    /// A field's value as read from a name: its code's meaning, or the text itself when the
    /// field has no codes; `None` when the field has codes and this text is not one of them.
    pub fn decode<'a>(&'a self, field: &str, text: &'a str) -> Option<&'a str> {
        match self.codes.get(field) {
            Some(codes) => codes.get(text).map(String::as_str),
            None => Some(text),
        }
    }

    /// The text a value is written as in names, when exactly one code means it (for showing a
    /// cell's pattern before the folder is read).
    pub fn encode(&self, field: &str, value: &str) -> Option<String> {
        match self.codes.get(field) {
            None => Some(value.to_owned()),
            Some(codes) => {
                let mut texts = codes.iter().filter(|(_, v)| *v == value).map(|(t, _)| t);
                match (texts.next(), texts.next()) {
                    (Some(text), None) => Some(text.clone()),
                    _ => None,
                }
            }
        }
    }
}

/// A string with `{name}` placeholders, checked at load time to name only known attributes.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(transparent)]
pub struct Template(pub String);

impl Template {
    /// The placeholders in order of appearance; `Err` with the byte offset of an unclosed `{`.
    pub fn placeholders(&self) -> Result<Vec<&str>, usize> {
        let mut names = Vec::new();
        let mut rest = self.0.as_str();
        let mut consumed = 0;
        while let Some(open) = rest.find('{') {
            let after = &rest[open + 1..];
            let close = after.find('}').ok_or(consumed + open)?;
            names.push(&after[..close]);
            consumed += open + 1 + close + 1;
            rest = &after[close + 1..];
        }
        Ok(names)
    }

    /// Fills every placeholder from `values`; unknown placeholders were refused at load time,
    /// so a missing value renders as `n/a` rather than failing.
    pub fn render(&self, values: &BTreeMap<String, String>) -> String {
        let mut out = String::with_capacity(self.0.len());
        let mut rest = self.0.as_str();
        while let Some(open) = rest.find('{') {
            out.push_str(&rest[..open]);
            let after = &rest[open + 1..];
            match after.find('}') {
                Some(close) => {
                    let key = &after[..close];
                    out.push_str(values.get(key).map_or("n/a", String::as_str));
                    rest = &after[close + 1..];
                }
                None => {
                    out.push_str(&rest[open..]);
                    rest = "";
                }
            }
        }
        out.push_str(rest);
        out
    }
}

/// The sets a phase draws its trials from; each set contributes each of its stimuli `repeat`
/// times.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Phase {
    pub sets: Vec<String>,
    pub repeat: usize,
}

/// How a choice's options are ordered on screen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OptionOrder {
    /// As declared.
    Fixed,
    /// Shuffled once per participant (seeded; recorded in the schedule).
    Shuffle,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum QuestionKind {
    /// One answer among options; `correct_factor` names the factor whose level is correct.
    Choice {
        options: Vec<Level>,
        order: OptionOrder,
        correct_factor: Option<String>,
        /// The 1/0 correctness column, when `correct_factor` is set.
        correct_column: Option<String>,
        /// Option name → key name (see [`KEY_NAMES`]).
        keys: BTreeMap<String, String>,
    },
    /// An integer rating scale with labelled ends.
    Scale {
        min: i64,
        max: i64,
        min_label: String,
        max_label: String,
        /// Point → key name.
        keys: BTreeMap<i64, String>,
    },
    /// A visual analogue scale: any value in `[min, max]`, answered by mouse; no default
    /// position is shown.
    Slider {
        min: f64,
        max: f64,
        min_label: String,
        max_label: String,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Question {
    pub id: String,
    pub prompt: String,
    /// The results-CSV column the answer is written to.
    pub column: String,
    /// The results-CSV column of the response time (seconds from stimulus onset).
    pub rt_column: String,
    /// Continue waits for a required question's answer.
    pub required: bool,
    /// A preference question (a choice among the pair's places `a`, `b`, `tie`), asked on
    /// paired trials.
    pub preference: Option<crate::pairs::Preference>,
    #[serde(flatten)]
    pub kind: QuestionKind,
}

impl Question {
    /// The option names of a choice in declared order (empty for other kinds).
    pub fn option_names(&self) -> Vec<String> {
        match &self.kind {
            QuestionKind::Choice { options, .. } => {
                options.iter().map(|o| o.name.clone()).collect()
            }
            _ => Vec::new(),
        }
    }

    /// Whether digits 1–9 answer this question by default: a choice, or a scale starting at 1
    /// with at most 9 points, that binds no keys of its own.
    pub fn takes_default_digits(&self) -> bool {
        match &self.kind {
            // A preference's places also take 1, 2 (and 3 for no preference) beside its arrows.
            QuestionKind::Choice { keys, .. } => keys.is_empty() || self.preference.is_some(),
            QuestionKind::Scale { min, max, keys, .. } => keys.is_empty() && *min == 1 && *max <= 9,
            QuestionKind::Slider { .. } => false,
        }
    }

    /// The factor a choice is scored against, if any.
    pub fn correct_factor(&self) -> Option<&str> {
        match &self.kind {
            QuestionKind::Choice { correct_factor, .. } => correct_factor.as_deref(),
            _ => None,
        }
    }
}

/// Key names a protocol may bind to an option or scale point: letters, digits, `space` and
/// function keys (case-insensitive in the file, stored lower-case). Enter and Escape are the
/// session's own (continue, pause).
pub const KEY_NAMES: &[&str] = &[
    "a", "b", "c", "d", "e", "f", "g", "h", "i", "j", "k", "l", "m", "n", "o", "p", "q", "r", "s",
    "t", "u", "v", "w", "x", "y", "z", "0", "1", "2", "3", "4", "5", "6", "7", "8", "9", "space",
    "f1", "f2", "f3", "f4", "f5", "f6", "f7", "f8", "f9", "f10", "f11", "f12", "left", "right",
    "up", "down",
];

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Breaks {
    pub every: usize,
    pub message: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Order {
    /// Seeded shuffle of the main trials, subject to the constraints.
    Shuffle,
    /// The main trials in design order (sets in order, factors crossed in order).
    Fixed,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Randomization {
    /// The study seed used when none is given on the command line.
    pub seed: u64,
    pub order: Order,
    /// Attribute → longest allowed run of consecutive main trials sharing its value.
    /// `no_repeat` entries in the file become runs of 1.
    pub max_run: BTreeMap<String, usize>,
    /// Search budget (backtracking steps) before a constrained order is declared unsatisfiable.
    pub max_attempts: usize,
}

impl Protocol {
    pub fn factor(&self, name: &str) -> Option<&Factor> {
        self.factors.iter().find(|f| f.name == name)
    }

    pub fn stimulus_set(&self, id: &str) -> Option<&StimulusSet> {
        self.stimulus_sets.iter().find(|s| s.id == id)
    }

    /// The character factor: `[roles] character`, else the factor that declares primary and
    /// secondary characters, if any.
    pub fn character_factor(&self) -> Option<&Factor> {
        match self.roles.as_ref().and_then(|r| r.character.as_ref()) {
            Some(role) => self.factor(&role.factor),
            None => self.factors.iter().find(|f| f.roles.is_some()),
        }
    }

    /// The question with this id.
    pub fn question(&self, id: &str) -> Option<&Question> {
        self.questions.iter().find(|q| q.id == id)
    }
}
