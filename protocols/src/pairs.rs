//! Paired presentation as data: a stimulus set whose trials show two of its stimuli — the
//! levels of one factor compared within each cell of the others, or each stimulus against
//! itself (a catch trial) — side by side or one after the other, and the preference question
//! that asks which of the two.
//!
//! The two members of a pair are named by their place: `a` is the left one (side by side)
//! or the first (sequential), `b` the right or second. The design lists each pair in
//! a canonical order; the schedule decides, per participant and trial, which member goes to
//! `a` ([`Positions`]), and the record writes both members with their places.

use serde::Serialize;

/// The places of a pair's members, as a preference question's options and the record's
/// column prefixes name them.
pub const PLACES: [&str; 2] = ["a", "b"];
/// The preference option of "no preference".
pub const TIE: &str = "tie";

/// How the two members are shown.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "layout")]
pub enum Layout {
    /// Both at once, at equal size, `a` on the left; clips start on the same tick.
    SideBySide,
    /// `a` first under the label "A" (a clip for its length, an image for the timeline's
    /// `stimulus_ms`), then `gap_s` of blank, then `b` under "B". The trial's onset — where the
    /// questions appear and response times start — is `b`'s.
    Sequential { gap_s: f64 },
}

impl Layout {
    /// The blank between a sequential pair's members; `None` side by side.
    pub fn gap_s(self) -> Option<f64> {
        match self {
            Self::SideBySide => None,
            Self::Sequential { gap_s } => Some(gap_s),
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Self::SideBySide => "side_by_side",
            Self::Sequential { .. } => "sequential",
        }
    }
}

/// Which member of a pair goes to place `a`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Positions {
    /// A seeded coin per participant and trial (EMOTE's 50 % flip).
    Random,
    /// Each pair in both orders: the order alternates over the set's pairs, over repeats and
    /// from one participant to the next, so every pair is seen equally often in each order
    /// by every two participants (and within a participant over two repeats).
    Counterbalanced,
}

/// What the pairs of a set compare.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "compare")]
pub enum Comparison {
    /// Levels of `factor` within each cell of the set's other factors: every pair of
    /// `levels`, or each of them against `against`. With `better`, the pairs are catch
    /// trials whose answer is known: the member with that level.
    Levels {
        factor: String,
        /// The compared levels, in the factor's order.
        levels: Vec<String>,
        against: Option<String>,
        better: Option<String>,
    },
    /// Each stimulus of the set against itself (a catch trial: no member is better).
    Identical,
}

/// A stimulus set's `[stimulus_sets.pairs]`, validated.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Pairs {
    pub comparison: Comparison,
    pub layout: Layout,
    pub positions: Positions,
}

impl Pairs {
    /// The compared factor, if the pairs compare levels.
    pub fn factor(&self) -> Option<&str> {
        match &self.comparison {
            Comparison::Levels { factor, .. } => Some(factor),
            Comparison::Identical => None,
        }
    }

    /// The pairs of levels compared in each cell, in canonical order: each against
    /// `against` (that level first), or every pair (the earlier level first); one pair of
    /// nothing for identical pairs.
    pub fn level_pairs(&self) -> Vec<Option<(String, String)>> {
        match &self.comparison {
            Comparison::Identical => vec![None],
            Comparison::Levels {
                levels, against, ..
            } => match against {
                Some(reference) => levels
                    .iter()
                    .filter(|l| *l != reference)
                    .map(|l| Some((reference.clone(), l.clone())))
                    .collect(),
                None => {
                    let mut out = Vec::new();
                    for (i, first) in levels.iter().enumerate() {
                        for second in &levels[i + 1..] {
                            out.push(Some((first.clone(), second.clone())));
                        }
                    }
                    out
                }
            },
        }
    }

    /// The known-better level of catch pairs, if any.
    pub fn better(&self) -> Option<&str> {
        match &self.comparison {
            Comparison::Levels { better, .. } => better.as_deref(),
            Comparison::Identical => None,
        }
    }
}

/// A preference question: which member of the pair (options `a`, `b`, and `tie` when
/// offered), asked on paired trials. Its answer column holds the place chosen; `level_column`
/// the chosen member's level of the compared factor (or `tie`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Preference {
    pub tie: bool,
    pub level_column: String,
}
