//! Expanding a protocol's phases into the trials they contain, in design order.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::model::{
    Phase, Protocol, STIMULUS_ID_ATTRIBUTE, STIMULUS_SET_ATTRIBUTE, StimulusKind, StimulusSet,
};

/// One trial of the design: which stimulus, and the level of every factor it fixes.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct TrialSpec {
    pub stimulus_set: String,
    pub kind: StimulusKind,
    /// Factor name → level, for the factors this trial's set crosses or fixes.
    pub levels: BTreeMap<String, String>,
    pub stimulus_id: String,
}

impl TrialSpec {
    /// The value of an attribute used by constraints: a factor level, `stimulus_id` or
    /// `stimulus_set`. A factor the trial does not have (e.g. `character` on a human trial)
    /// reads as `None`, and two `None`s count as the same value.
    pub fn attribute(&self, name: &str) -> Option<&str> {
        attribute_of(name, &self.stimulus_id, &self.stimulus_set, &self.levels)
    }

    /// The stimulus file for a between-participants level (relative to the stimulus folder).
    pub fn stimulus_file(&self, protocol: &Protocol, condition: &str) -> Option<String> {
        let set = protocol.stimulus_set(&self.stimulus_set)?;
        let template = set
            .files
            .get(condition)
            .or_else(|| set.files.get("default"))?;
        let mut values = self.levels.clone();
        values.insert(STIMULUS_ID_ATTRIBUTE.to_owned(), self.stimulus_id.clone());
        if let Some(between) = &protocol.between {
            values.insert(between.name.clone(), condition.to_owned());
        }
        Some(template.render(&values))
    }
}

pub(crate) fn attribute_of<'a>(
    name: &str,
    stimulus_id: &'a str,
    stimulus_set: &'a str,
    levels: &'a BTreeMap<String, String>,
) -> Option<&'a str> {
    match name {
        STIMULUS_ID_ATTRIBUTE => Some(stimulus_id),
        STIMULUS_SET_ATTRIBUTE => Some(stimulus_set),
        factor => levels.get(factor).map(String::as_str),
    }
}

/// Every combination of the set's crossed factors, the first factor varying slowest.
pub fn set_trials(protocol: &Protocol, set: &StimulusSet) -> Vec<TrialSpec> {
    let mut combinations: Vec<BTreeMap<String, String>> = vec![set.fixed.clone()];
    for factor_name in &set.cross {
        let Some(factor) = protocol.factor(factor_name) else {
            continue;
        };
        combinations = combinations
            .into_iter()
            .flat_map(|partial| {
                factor.levels.iter().map(move |level| {
                    let mut next = partial.clone();
                    next.insert(factor_name.clone(), level.name.clone());
                    next
                })
            })
            .collect();
    }
    combinations
        .into_iter()
        .map(|levels| TrialSpec {
            stimulus_set: set.id.clone(),
            kind: set.kind,
            stimulus_id: set.stimulus_id.render(&levels),
            levels,
        })
        .collect()
}

/// The trials of a phase in design order: sets in order, each repeated `repeat` times.
pub fn phase_trials(protocol: &Protocol, phase: &Phase) -> Vec<TrialSpec> {
    let one_pass: Vec<TrialSpec> = phase
        .sets
        .iter()
        .filter_map(|id| protocol.stimulus_set(id))
        .flat_map(|set| set_trials(protocol, set))
        .collect();
    let mut trials = Vec::with_capacity(one_pass.len() * phase.repeat);
    for _ in 0..phase.repeat {
        trials.extend(one_pass.iter().cloned());
    }
    trials
}
