//! `analysis pairs`: another tool's A/B file — one row per answer with its participant, the
//! left and right stimuli's levels and the choice, as crowd-working scripts write them — read
//! into pair counts and analysed as the report analyses a paired protocol
//! ([`crate::preference`]): per pair the shares with exact CIs and binomial tests, Holm
//! across pairs, the Bradley–Terry and Thurstone scale values, the position bias.

use std::collections::BTreeSet;

use serde::Serialize;

use crate::input::Combined;
use crate::preference::{
    Link, PairCount, PairPreference, PositionBias, ScaleValue, position_bias, preferences,
    scale_values,
};

/// The columns of an A/B file and the choice's tie value.
#[derive(Debug, Clone)]
pub struct PairColumns {
    pub participant: String,
    pub left: String,
    pub right: String,
    pub choice: String,
    /// The choice of "no preference" (default `tie`).
    pub tie: String,
    /// The level the scale values are measured from (default: the first in byte order, as
    /// R's factor levels in the C locale).
    pub reference: Option<String>,
}

/// What `analysis pairs` computes, in the shape of its `--json` output.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairsResult {
    pub participants: usize,
    pub answers: usize,
    pub ties: u64,
    pub levels: Vec<String>,
    pub reference: String,
    pub pairs: Vec<PairPreference>,
    pub bradley_terry: Vec<ScaleValue>,
    pub thurstone: Vec<ScaleValue>,
    pub position_bias: PositionBias,
}

/// Which member a row's choice names: the left or right level itself, `left`/`right`
/// (`l`/`r`, `a`/`b`, `1`/`2`, any case), or the tie value.
enum Chosen {
    Left,
    Right,
    Tie,
}

fn chosen(choice: &str, left: &str, right: &str, tie: &str) -> Option<Chosen> {
    if choice == tie {
        return Some(Chosen::Tie);
    }
    if choice == left && choice != right {
        return Some(Chosen::Left);
    }
    if choice == right && choice != left {
        return Some(Chosen::Right);
    }
    match choice.to_ascii_lowercase().as_str() {
        "left" | "l" | "a" | "1" => Some(Chosen::Left),
        "right" | "r" | "b" | "2" => Some(Chosen::Right),
        _ => None,
    }
}

/// The analysis of `data`, whose columns are `columns`' (in the order participant, left,
/// right, choice); an unreadable choice is an error at its file:line:column.
pub fn analyse(data: &Combined, columns: &PairColumns) -> Result<PairsResult, String> {
    let mut levels = BTreeSet::new();
    let mut participants = BTreeSet::new();
    let mut counts: Vec<PairCount> = Vec::new();
    let (mut left_chosen, mut answered, mut ties) = (0u64, 0u64, 0u64);
    for (r, row) in data.rows.iter().enumerate() {
        let field = |i: usize| row.get(i).unwrap_or_default().trim();
        let (participant, left, right, choice) = (field(0), field(1), field(2), field(3));
        if left.is_empty() || right.is_empty() {
            return Err(format!(
                "{}: an empty stimulus\n  help: every row names its left and right stimuli",
                data.place(r, &columns.left)
            ));
        }
        let which = chosen(choice, left, right, &columns.tie).ok_or_else(|| {
            format!(
                "{}: choice `{choice}` is neither `{left}` nor `{right}`, left/right (l/r, a/b, 1/2) or `{}`\n  help: name the tie value with --tie",
                data.place(r, &columns.choice),
                columns.tie
            )
        })?;
        participants.insert(participant.to_owned());
        levels.insert(left.to_owned());
        levels.insert(right.to_owned());
        if left == right {
            // A stimulus against itself: only its position counts.
            match which {
                Chosen::Tie => ties += 1,
                Chosen::Left => (left_chosen, answered) = (left_chosen + 1, answered + 1),
                Chosen::Right => answered += 1,
            }
            continue;
        }
        let (first, second) = if left < right {
            (left, right)
        } else {
            (right, left)
        };
        let index = match counts
            .iter()
            .position(|c| c.first == first && c.second == second)
        {
            Some(i) => i,
            None => {
                counts.push(PairCount {
                    first: first.to_owned(),
                    second: second.to_owned(),
                    first_chosen: 0,
                    second_chosen: 0,
                    ties: 0,
                });
                counts.len() - 1
            }
        };
        let count = &mut counts[index];
        let level = match which {
            Chosen::Tie => {
                count.ties += 1;
                ties += 1;
                continue;
            }
            Chosen::Left => {
                left_chosen += 1;
                left
            }
            Chosen::Right => right,
        };
        answered += 1;
        if level == count.first {
            count.first_chosen += 1;
        } else {
            count.second_chosen += 1;
        }
    }
    if counts.is_empty() {
        return Err("no pair of two different stimuli to compare".to_owned());
    }
    counts.sort_by(|a, b| (&a.first, &a.second).cmp(&(&b.first, &b.second)));
    let levels: Vec<String> = levels.into_iter().collect();
    let reference = match &columns.reference {
        Some(r) if levels.contains(r) => r.clone(),
        Some(r) => {
            return Err(format!(
                "--reference {r}: not a level of the file ({})",
                protocols::diagnostic::short_list(&levels)
            ));
        }
        None => levels[0].clone(),
    };
    Ok(PairsResult {
        participants: participants.len(),
        answers: data.rows.len(),
        ties,
        bradley_terry: scale_values(&levels, &reference, &counts, Link::Logit)?,
        thurstone: scale_values(&levels, &reference, &counts, Link::Probit)?,
        pairs: preferences(counts),
        position_bias: position_bias(left_chosen, answered),
        levels,
        reference,
    })
}

/// The result as Markdown tables, for the terminal (the report's tables).
pub fn markdown(result: &PairsResult) -> String {
    use crate::report::preferences::{bias_sentence, pairs_table, scale_table};
    let same = |level: &str| level.to_owned();
    format!(
        "{} answers of {} participants; {} of no preference, left out of the shares and counted half for each member in the scale values.\n\n{}\nScale values ({} = 0): Bradley–Terry (logit) and Thurstone Case V (probit), as BradleyTerry2's BTm.\n\n{}\n{}\n",
        result.answers,
        result.participants,
        result.ties,
        pairs_table(&result.pairs, &same),
        result.reference,
        scale_table(&result.bradley_terry, &result.thurstone, None, &same),
        bias_sentence(&result.position_bias)
    )
}
