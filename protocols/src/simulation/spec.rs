//! The `[simulation]` table as data: per question a measure (mean, shifts by cell, noises,
//! confusions, answer delay) and the inattentive participants.

use std::collections::{BTreeMap, BTreeSet};

use serde::Serialize;

use crate::rng::Stream;

/// Random variation added to a measure.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Noise {
    None,
    /// Uniform on `[-w, w)`.
    Uniform(f64),
    /// Normal with this standard deviation.
    Normal(f64),
}

impl Noise {
    pub(crate) fn draw(self, stream: &mut Stream) -> f64 {
        match self {
            Self::None => 0.0,
            Self::Uniform(w) => stream.uniform(-w, w),
            Self::Normal(sd) => stream.normal(sd),
        }
    }
}

/// A shift of a measure on the trials of one cell.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Effect {
    /// Attribute (a factor, `stimulus_set` or `stimulus_id`) → value; every one must match.
    pub cell: BTreeMap<String, String>,
    pub shift: f64,
}

/// What simulated participants answer to one question.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Measure {
    /// Index of the question in the protocol.
    pub question: usize,
    /// Probability of the correct option (scored choice) or mean answer (scale, slider);
    /// `None`: uniformly random answers.
    pub mean: Option<f64>,
    pub effects: Vec<Effect>,
    pub participant_noise: Noise,
    pub trial_noise: Noise,
    /// Target level → the option wrong answers to it go to.
    pub confusions: BTreeMap<String, String>,
    /// Seconds after the first answer of the trial that this question is answered.
    pub answer_s: f64,
    /// A preference question's model, instead of `mean`.
    pub preference: Option<PreferenceModel>,
}

/// How simulated participants choose between a pair's members: Davidson's (1970, J. Am. Stat.
/// Assoc. 65:317) extension of the Bradley–Terry model (Bradley & Terry 1952) with a position
/// bias. With π = exp(worth), π_a also × exp(`position_bias`), and ν the tie parameter:
/// P(a) = π_a / D, P(b) = π_b / D, P(tie) = ν √(π_a π_b) / D, D = π_a + π_b + ν √(π_a π_b). Among
/// the answers that are not ties, P(a) = 1 / (1 + exp(−(worth_a − worth_b + bias))), the
/// Bradley–Terry probability; ties are likeliest between members of equal worth (a stimulus
/// against itself), where P(tie) = `tie_share` (so ν = 2 s / (1 − s)), and rarer the more the
/// worths differ. Without a tie option ν = 0.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PreferenceModel {
    /// Level of the compared factor → worth (log-odds scale); levels not named have 0.
    pub worth: BTreeMap<String, f64>,
    pub position_bias: f64,
    /// P(tie) between members of equal worth, without position bias.
    pub tie_share: f64,
}

impl PreferenceModel {
    /// P(the member in place `a` is chosen | not a tie), for members of these levels.
    pub fn p_a(&self, a: &str, b: &str) -> f64 {
        1.0 / (1.0 + (-(self.worth(a) - self.worth(b) + self.position_bias)).exp())
    }

    /// P(tie) for members of these levels (Davidson's model; 0 when `tie_share` is 0).
    pub fn p_tie(&self, a: &str, b: &str) -> f64 {
        let nu = 2.0 * self.tie_share / (1.0 - self.tie_share);
        // Divided through by √(π_a π_b): P(tie) = ν / (√(π_a/π_b) + √(π_b/π_a) + ν).
        let half = (self.worth(a) + self.position_bias - self.worth(b)) / 2.0;
        nu / (half.exp() + (-half).exp() + nu)
    }

    fn worth(&self, level: &str) -> f64 {
        self.worth.get(level).copied().unwrap_or(0.0)
    }
}

/// How an inattentive participant answers choices.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum InattentiveChoices {
    Random,
    Attentive,
}

/// How an inattentive participant answers scales and sliders.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum InattentiveRatings {
    /// One value per participant and question, drawn once, given on every trial.
    Constant,
    Random,
    Attentive,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Inattentive {
    /// 1-based participant numbers.
    pub participants: BTreeSet<u32>,
    pub choices: InattentiveChoices,
    pub ratings: InattentiveRatings,
    /// Replaces [`SimulationSpec::rt_s`] for these participants.
    pub rt_s: Option<(f64, f64)>,
}

/// The protocol's `[simulation]` table, validated.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimulationSpec {
    /// Whether the protocol declares one (otherwise these are the neutral defaults).
    pub declared: bool,
    /// Seconds from onset to the first answer, uniform on `[low, high)`.
    pub rt_s: (f64, f64),
    /// Seconds from the first answer to Continue.
    pub continue_s: f64,
    /// Seconds before each stimulus onset.
    pub iti_s: f64,
    pub break_s: f64,
    /// In question order; questions without a measure are answered at random.
    pub measures: Vec<Measure>,
    pub inattentive: Vec<Inattentive>,
}

impl Default for SimulationSpec {
    fn default() -> Self {
        Self {
            declared: false,
            rt_s: (1.2, 3.5),
            continue_s: 2.0,
            iti_s: 1.0,
            break_s: 30.0,
            measures: Vec::new(),
            inattentive: Vec::new(),
        }
    }
}

/// When question `question` of `count` is answered, after the first answer, if its measure
/// names no `answer_s`: the questions spread evenly before Continue.
pub fn default_answer_s(question: usize, count: usize, continue_s: f64) -> f64 {
    continue_s * question as f64 / count.max(1) as f64
}
