//! A participant's session plan: condition, practice trials, then the main trials in a seeded,
//! constraint-respecting order.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::design::{TrialSpec, attribute_of, phase_trials};
use crate::level::Level;
use crate::model::{Assignment, OptionOrder, Order, Protocol, Question, QuestionKind};
use crate::pairs::{PLACES, Positions};
use crate::rng::{ALGORITHM_VERSION, GENERATOR, Purpose, Stream};

/// How a participant's condition was chosen, recorded so it can be checked and reproduced.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct AssignmentRecord {
    /// `permuted_blocks`, `alternating`, or `none` when the protocol has no between factor.
    pub scheme: String,
    pub block_size: usize,
    pub block_index: usize,
    pub position_in_block: usize,
}

/// One trial in presentation order.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ScheduledTrial {
    /// Position in the session, counting practice trials, from 0.
    pub trial_index: usize,
    /// Position within its phase (practice or main), from 1.
    pub trial_number: usize,
    pub is_practice: bool,
    pub stimulus_set: String,
    pub kind: String,
    pub stimulus_id: String,
    /// The stimulus file for this participant's condition, relative to the stimulus folder.
    pub stim_file: String,
    /// Factor name → level (of a paired trial: its cell, without the compared factor).
    pub levels: BTreeMap<String, String>,
    /// A paired trial's members, in the places this participant sees them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pair: Option<ScheduledPair>,
}

/// A paired trial as scheduled: which member is in place `a` (left, or first) and which in
/// `b`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ScheduledPair {
    /// The compared factor; `None` for a stimulus against itself.
    pub factor: Option<String>,
    pub a: ScheduledMember,
    pub b: ScheduledMember,
    /// Whether `a` holds the design's second member.
    pub flipped: bool,
    /// The place (`a` or `b`) of the known-better member of a catch pair.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub better: Option<String>,
}

/// One member of a scheduled pair.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ScheduledMember {
    pub stimulus_id: String,
    /// Relative to the stimulus folder, for this participant's condition.
    pub stim_file: String,
    /// Its level of the compared factor (`n/a` for identical pairs).
    pub level: String,
}

impl ScheduledPair {
    /// The members in place order, `a` then `b`.
    pub fn members(&self) -> [&ScheduledMember; 2] {
        [&self.a, &self.b]
    }
}

/// Everything needed to reproduce and audit one participant's session order.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Schedule {
    pub study_id: String,
    pub protocol_version: String,
    pub protocol_sha256: String,
    pub generator: String,
    pub algorithm_version: u32,
    pub study_seed: u64,
    pub participant_index: u32,
    /// The between-participants level, or `n/a`.
    pub condition: String,
    pub assignment: AssignmentRecord,
    /// Backtracking steps the constrained shuffle took (0 for an unconstrained one).
    pub search_steps: usize,
    pub trials: Vec<ScheduledTrial>,
    /// Question id → this participant's on-screen option order, for every choice whose
    /// options are shuffled (`order = "shuffle"`); absent when none are.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub option_orders: BTreeMap<String, Vec<String>>,
}

impl Schedule {
    /// The options of question `question` in the order this participant sees them.
    pub fn options_shown<'p>(&self, question: &'p Question) -> Vec<&'p Level> {
        let QuestionKind::Choice { options, .. } = &question.kind else {
            return Vec::new();
        };
        match self.option_orders.get(&question.id) {
            Some(order) => order
                .iter()
                .filter_map(|name| options.iter().find(|o| &o.name == name))
                .collect(),
            None => options.iter().collect(),
        }
    }

    /// Gives the session another between level (an experimenter's override): the condition
    /// and every trial's stimulus file change; the order stays.
    pub fn reassign_condition(
        &mut self,
        protocol: &Protocol,
        condition: &str,
    ) -> Result<(), String> {
        let between = protocol.between.as_ref().ok_or_else(|| {
            format!(
                "study `{}` has no between factor to override",
                protocol.study.id
            )
        })?;
        if !between.levels.iter().any(|l| l.name == condition) {
            return Err(format!(
                "`{condition}` is not a level of `{}` ({})",
                between.name,
                between
                    .levels
                    .iter()
                    .map(|l| l.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
        for trial in &mut self.trials {
            let set = protocol.stimulus_set(&trial.stimulus_set).ok_or_else(|| {
                format!(
                    "stimulus set `{}` is not in the protocol",
                    trial.stimulus_set
                )
            })?;
            let no_file = || format!("stimulus set `{}` has no file for `{condition}`", set.id);
            if let Some(pair) = &mut trial.pair {
                let spec = |m: &ScheduledMember| {
                    let mut levels = trial.levels.clone();
                    if let Some(factor) = &pair.factor {
                        levels.insert(factor.clone(), m.level.clone());
                    }
                    TrialSpec {
                        stimulus_set: set.id.clone(),
                        kind: set.kind,
                        levels,
                        stimulus_id: m.stimulus_id.clone(),
                        pair: None,
                    }
                };
                pair.a.stim_file = spec(&pair.a)
                    .stimulus_file(protocol, condition)
                    .ok_or_else(no_file)?;
                pair.b.stim_file = spec(&pair.b)
                    .stimulus_file(protocol, condition)
                    .ok_or_else(no_file)?;
                continue;
            }
            let spec = TrialSpec {
                stimulus_set: set.id.clone(),
                kind: set.kind,
                levels: trial.levels.clone(),
                stimulus_id: trial.stimulus_id.clone(),
                pair: None,
            };
            trial.stim_file = spec
                .stimulus_file(protocol, condition)
                .ok_or_else(no_file)?;
        }
        self.condition = condition.to_owned();
        Ok(())
    }
}

/// Why no schedule could be made.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ScheduleError {
    #[error(
        "no trial order can satisfy the randomization constraints of study `{study}`: the design has too many trials sharing one value; \
         relax `no_repeat`/`max_run` in the protocol"
    )]
    Impossible { study: String },
    #[error(
        "no trial order satisfies the randomization constraints of study `{study}` within {attempts} search steps (participant {participant}); \
         relax `no_repeat`/`max_run` in the protocol or raise `max_attempts`"
    )]
    Unsatisfiable {
        study: String,
        participant: u32,
        attempts: usize,
    },
}

/// The condition of participant `participant_index` (0-based) under the protocol's scheme.
pub fn assign_condition(
    protocol: &Protocol,
    seed: u64,
    participant_index: u32,
) -> (String, AssignmentRecord) {
    let Some(between) = &protocol.between else {
        let record = AssignmentRecord {
            scheme: "none".into(),
            block_size: 1,
            block_index: participant_index as usize,
            position_in_block: 0,
        };
        return ("n/a".into(), record);
    };
    let index = participant_index as usize;
    let levels = between.levels.len();
    match between.assignment {
        Assignment::Alternating => (
            between.levels[index % levels].name.clone(),
            AssignmentRecord {
                scheme: "alternating".into(),
                block_size: levels,
                block_index: index / levels,
                position_in_block: index % levels,
            },
        ),
        Assignment::PermutedBlocks { block_size } => {
            let block_index = index / block_size;
            let position = index % block_size;
            let mut block: Vec<usize> = (0..block_size).map(|i| i % levels).collect();
            // A block index beyond u32 would need more than 4 billion participants.
            let block_u32 = u32::try_from(block_index).unwrap_or(u32::MAX);
            Stream::new(
                &protocol.study.id,
                seed,
                Purpose::AssignmentBlock(block_u32),
            )
            .shuffle(&mut block);
            (
                between.levels[block[position]].name.clone(),
                AssignmentRecord {
                    scheme: "permuted_blocks".into(),
                    block_size,
                    block_index,
                    position_in_block: position,
                },
            )
        }
    }
}

/// The full session plan of participant `participant_index` (0-based) for study seed `seed`.
pub fn schedule(
    protocol: &Protocol,
    seed: u64,
    participant_index: u32,
) -> Result<Schedule, ScheduleError> {
    let (condition, assignment) = assign_condition(protocol, seed, participant_index);
    let practice = phase_trials(protocol, &protocol.practice);
    let main = phase_trials(protocol, &protocol.main);
    let (order, search_steps) = match protocol.randomization.order {
        Order::Fixed => ((0..main.len()).collect(), 0),
        Order::Shuffle => {
            let mut stream =
                Stream::new(&protocol.study.id, seed, Purpose::Order(participant_index));
            constrained_order(
                &main,
                &protocol.randomization.max_run,
                protocol.randomization.max_attempts,
                &mut stream,
            )
            .map_err(|failure| match failure {
                SearchFailure::Exhausted => ScheduleError::Impossible {
                    study: protocol.study.id.clone(),
                },
                SearchFailure::Budget => ScheduleError::Unsatisfiable {
                    study: protocol.study.id.clone(),
                    participant: participant_index,
                    attempts: protocol.randomization.max_attempts,
                },
            })?
        }
    };
    let placed = practice
        .iter()
        .map(|t| (true, t))
        .chain(order.iter().map(|&i| (false, &main[i])));
    let mut practice_number = 0;
    let mut main_number = 0;
    let mut positions = Stream::new(
        &protocol.study.id,
        seed,
        Purpose::PairPositions(participant_index),
    );
    let trials = placed
        .enumerate()
        .map(|(trial_index, (is_practice, spec))| {
            let number = if is_practice {
                &mut practice_number
            } else {
                &mut main_number
            };
            *number += 1;
            ScheduledTrial {
                trial_index,
                trial_number: *number,
                is_practice,
                stimulus_set: spec.stimulus_set.clone(),
                kind: spec.kind.as_str().to_owned(),
                stimulus_id: spec.stimulus_id.clone(),
                stim_file: match spec.pair {
                    Some(_) => "n/a".into(),
                    None => spec
                        .stimulus_file(protocol, &condition)
                        .unwrap_or_else(|| "n/a".into()),
                },
                levels: spec.levels.clone(),
                pair: spec.pair.as_ref().map(|pair| {
                    scheduled_pair(
                        protocol,
                        spec,
                        pair,
                        &condition,
                        participant_index,
                        &mut positions,
                    )
                }),
            }
        })
        .collect();
    Ok(Schedule {
        study_id: protocol.study.id.clone(),
        protocol_version: protocol.study.version.clone(),
        protocol_sha256: protocol.sha256.clone(),
        generator: GENERATOR.into(),
        algorithm_version: ALGORITHM_VERSION,
        study_seed: seed,
        participant_index,
        condition,
        assignment,
        search_steps,
        trials,
        option_orders: option_orders(protocol, seed, participant_index),
    })
}

/// A paired trial's members in this participant's places: `random` positions flip on a coin
/// from the participant's pair-positions stream (one draw per paired trial, in presentation
/// order); `counterbalanced` ones flip when the pair's index in its set, its repeat and the
/// participant's index add up to an odd number.
fn scheduled_pair(
    protocol: &Protocol,
    spec: &TrialSpec,
    pair: &crate::design::PairSpec,
    condition: &str,
    participant_index: u32,
    stream: &mut Stream,
) -> ScheduledPair {
    let positions = protocol
        .stimulus_set(&spec.stimulus_set)
        .and_then(|s| s.pairs.as_ref())
        .map_or(Positions::Random, |p| p.positions);
    let flipped = match positions {
        Positions::Random => stream.below(2) == 1,
        Positions::Counterbalanced => {
            (pair.index + pair.repeat + participant_index as usize) % 2 == 1
        }
    };
    let member = |i: usize| {
        let m = &pair.members[i];
        ScheduledMember {
            stimulus_id: m.stimulus_id.clone(),
            stim_file: spec
                .member_file(protocol, condition, i)
                .unwrap_or_else(|| "n/a".into()),
            level: m.level(pair.factor.as_deref()).unwrap_or("n/a").to_owned(),
        }
    };
    let (first, second) = if flipped { (1, 0) } else { (0, 1) };
    ScheduledPair {
        factor: pair.factor.clone(),
        a: member(first),
        b: member(second),
        flipped,
        better: pair
            .better
            .map(|b| if b == first { PLACES[0] } else { PLACES[1] }.to_owned()),
    }
}

/// Each shuffled choice's options in this participant's order, drawn in question order from
/// the participant's option-order stream.
fn option_orders(
    protocol: &Protocol,
    seed: u64,
    participant_index: u32,
) -> BTreeMap<String, Vec<String>> {
    let mut stream = Stream::new(
        &protocol.study.id,
        seed,
        Purpose::OptionOrder(participant_index),
    );
    let mut orders = BTreeMap::new();
    for question in &protocol.questions {
        if let QuestionKind::Choice {
            order: OptionOrder::Shuffle,
            ..
        } = &question.kind
        {
            let mut names = question.option_names();
            stream.shuffle(&mut names);
            orders.insert(question.id.clone(), names);
        }
    }
    orders
}

/// A random order of `trials` in which no attribute's value runs longer than its `max_run`.
///
/// Depth-first search: each position draws a seeded random order of the remaining trials and
/// takes the first that keeps every run within bounds and leaves a feasible remainder; on a dead
/// end it backtracks. Without constraints this is a plain Fisher–Yates shuffle. The orders are
/// not exactly uniform over all valid orders (rejection sampling would be, but is hopeless for
/// tight constraints on 91 trials); every trial can still appear at every position.
/// Returns the order and the number of search steps.
fn constrained_order(
    trials: &[TrialSpec],
    max_run: &BTreeMap<String, usize>,
    max_steps: usize,
    stream: &mut Stream,
) -> Result<(Vec<usize>, usize), SearchFailure> {
    let mut all: Vec<usize> = (0..trials.len()).collect();
    if max_run.is_empty() {
        stream.shuffle(&mut all);
        return Ok((all, 0));
    }
    let constraints: Vec<(&str, usize)> = max_run.iter().map(|(a, &r)| (a.as_str(), r)).collect();
    let mut order: Vec<usize> = Vec::with_capacity(trials.len());
    let mut used = vec![false; trials.len()];
    // One frame per filled position: candidates in the order they will be tried.
    let mut frames: Vec<(Vec<usize>, usize)> = Vec::with_capacity(trials.len());
    let mut steps = 0;
    let candidates = |order: &[usize], used: &[bool], stream: &mut Stream| {
        let mut c: Vec<usize> = (0..trials.len()).filter(|&i| !used[i]).collect();
        stream.shuffle(&mut c);
        c.retain(|&i| runs_ok(trials, order, i, &constraints));
        c
    };
    frames.push((candidates(&order, &used, stream), 0));
    while order.len() < trials.len() {
        steps += 1;
        if steps > max_steps {
            return Err(SearchFailure::Budget);
        }
        let frame = frames.last_mut().ok_or(SearchFailure::Exhausted)?;
        if frame.1 >= frame.0.len() {
            // Dead end: undo the previous placement and try its next candidate.
            frames.pop();
            let last = order.pop().ok_or(SearchFailure::Exhausted)?;
            used[last] = false;
            continue;
        }
        let pick = frame.0[frame.1];
        frame.1 += 1;
        order.push(pick);
        used[pick] = true;
        if !remainder_feasible(trials, &order, &used, &constraints) {
            order.pop();
            used[pick] = false;
            continue;
        }
        if order.len() < trials.len() {
            frames.push((candidates(&order, &used, stream), 0));
        }
    }
    Ok((order, steps))
}

#[derive(Debug)]
enum SearchFailure {
    /// Every branch was tried: no valid order exists.
    Exhausted,
    /// The step budget ran out first.
    Budget,
}

/// Whether appending trial `next` keeps every constrained attribute's run within bounds.
fn runs_ok(
    trials: &[TrialSpec],
    order: &[usize],
    next: usize,
    constraints: &[(&str, usize)],
) -> bool {
    constraints.iter().all(|&(attribute, limit)| {
        let value = trials[next].attribute(attribute);
        let run = order
            .iter()
            .rev()
            .take_while(|&&i| trials[i].attribute(attribute) == value)
            .count();
        run < limit
    })
}

/// A necessary condition for completing the order: for each constraint with limit r, a value
/// with c remaining trials needs at least ⌈c/r⌉ − 1 separators among the other remaining
/// trials (one fewer slot if the current run already has that value). Prunes hopeless branches
/// early so the search rarely backtracks far.
fn remainder_feasible(
    trials: &[TrialSpec],
    order: &[usize],
    used: &[bool],
    constraints: &[(&str, usize)],
) -> bool {
    let remaining: Vec<usize> = (0..trials.len()).filter(|&i| !used[i]).collect();
    if remaining.is_empty() {
        return true;
    }
    constraints.iter().all(|&(attribute, limit)| {
        let mut counts: BTreeMap<Option<&str>, usize> = BTreeMap::new();
        for &i in &remaining {
            *counts.entry(trials[i].attribute(attribute)).or_default() += 1;
        }
        let tail_value = order.last().map(|&i| trials[i].attribute(attribute));
        let tail_run = order
            .iter()
            .rev()
            .take_while(|&&i| Some(trials[i].attribute(attribute)) == tail_value)
            .count();
        counts.iter().all(|(value, &count)| {
            let others = remaining.len() - count;
            // Slots: `others + 1` gaps, each holding up to `limit`; the first gap is shorter if
            // the order currently ends in a run of this value.
            let first_gap = if tail_value == Some(*value) {
                limit.saturating_sub(tail_run)
            } else {
                limit
            };
            count <= first_gap + others * limit
        })
    })
}

/// Does `schedule` hold every attribute's runs within the protocol's limits? For tests and for
/// checking a schedule read back from a session file.
pub fn violates_constraints(
    schedule: &Schedule,
    max_run: &BTreeMap<String, usize>,
) -> Option<String> {
    let main: Vec<&ScheduledTrial> = schedule.trials.iter().filter(|t| !t.is_practice).collect();
    for (attribute, &limit) in max_run {
        let mut run = 0;
        for (i, trial) in main.iter().enumerate() {
            run = if i > 0 && main[i - 1].attribute(attribute) == trial.attribute(attribute) {
                run + 1
            } else {
                1
            };
            if run > limit {
                return Some(format!(
                    "{attribute} runs {run} > {limit} at main trial {}",
                    trial.trial_number
                ));
            }
        }
    }
    None
}

impl ScheduledTrial {
    /// The stimulus files the trial shows: its own, or a pair's members in place order.
    pub fn files(&self) -> Vec<&str> {
        match &self.pair {
            Some(pair) => vec![pair.a.stim_file.as_str(), pair.b.stim_file.as_str()],
            None => vec![self.stim_file.as_str()],
        }
    }

    /// The stimulus ids of [`ScheduledTrial::files`], in the same order.
    pub fn stimulus_ids(&self) -> Vec<&str> {
        match &self.pair {
            Some(pair) => vec![pair.a.stimulus_id.as_str(), pair.b.stimulus_id.as_str()],
            None => vec![self.stimulus_id.as_str()],
        }
    }

    /// See [`TrialSpec::attribute`].
    pub fn attribute(&self, name: &str) -> Option<&str> {
        attribute_of(name, &self.stimulus_id, &self.stimulus_set, &self.levels)
    }
}
