//! Effects estimated from a pilot study: per analysis × measure × between level, the pilot
//! participants' cell means (as the report computes them, after its exclusions) give a mean
//! vector μ and a covariance S (divisor n − 1). A simulated participant of that level draws
//! its cell means as μ + V Λ^½ z, z standard normal, from the eigendecomposition S = V Λ Vᵀ
//! (negative eigenvalues from rounding set to 0). With fewer pilot participants than cells S
//! is singular: simulated participants then vary only in the directions the pilot did, and
//! Mauchly's test is undefined, so the plan's rule applies Greenhouse-Geisser.
//!
//! Measures of one participant are drawn independently of each other; each ANOVA's power
//! depends on its own measure only. A participant in both a per-group and the mixed ANOVA of
//! the same measure has the same cell means in both, as in a real study.

use std::collections::BTreeMap;
use std::path::PathBuf;

use nalgebra::{DMatrix, DVector, SymmetricEigen};
use protocols::Protocol;
use protocols::rng::Stream;

use super::{CellSums, Design, PowerError};
use crate::report::{ALL, Report, ReportOptions};

/// One group's distribution of cell means for one analysis and measure.
#[derive(Debug, Clone, PartialEq)]
struct CellModel {
    analysis: String,
    measure: String,
    /// The between level (index), or `None` for everyone together.
    group: Option<usize>,
    mean: DVector<f64>,
    /// V Λ^½: cells × cells.
    loading: DMatrix<f64>,
}

/// Every group's cell-mean distribution, from a pilot's report.
#[derive(Debug, Clone, PartialEq)]
pub struct PilotModel {
    /// Pilot participants in the report.
    pub participants: usize,
    models: Vec<CellModel>,
}

/// Reads a pilot's trial files as `analysis report` does and estimates the model.
pub fn read(
    protocol: &Protocol,
    inputs: &[PathBuf],
    options: &ReportOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<PilotModel, PowerError> {
    let fail = |e: String| PowerError::Pilot(e);
    let files = crate::report::trials::find_trial_files(inputs, &options.mapping.input)
        .map_err(|e| fail(e.to_string()))?;
    progress(&format!("reading the pilot's {} file(s)", files.len()));
    let read = crate::report::trials::read_trials(&files, protocol, &options.mapping)
        .map_err(|e| fail(e.to_string()))?;
    let report = crate::report::compute(protocol, &files, &read, options, progress)
        .map_err(|e| fail(e.to_string()))?;
    PilotModel::from_report(protocol, &report)
}

impl PilotModel {
    /// The model of every analysis × measure × group in a computed pilot report.
    pub fn from_report(protocol: &Protocol, report: &Report) -> Result<Self, PowerError> {
        type Key = (String, String, Option<usize>);
        let mut rows: BTreeMap<Key, BTreeMap<String, Vec<f64>>> = BTreeMap::new();
        let level_index = |name: &str| {
            protocol
                .between
                .as_ref()
                .and_then(|b| b.levels.iter().position(|l| l.name == name))
        };
        for analysis in &report.analyses {
            let pooled = !analysis.mixed && analysis.group == ALL;
            // A participant's cells are consecutive, in design order.
            let mut seen_here: BTreeMap<Key, BTreeMap<String, Vec<f64>>> = BTreeMap::new();
            for cell in &analysis.cells {
                let group = if pooled {
                    None
                } else if analysis.mixed {
                    cell.group.as_deref().and_then(level_index)
                } else {
                    level_index(&analysis.group)
                };
                let key = (
                    analysis.analysis.clone(),
                    analysis.measure.name.clone(),
                    group,
                );
                seen_here
                    .entry(key)
                    .or_default()
                    .entry(cell.participant.clone())
                    .or_default()
                    .push(cell.value);
            }
            for (key, participants) in seen_here {
                let known = rows.entry(key).or_default();
                for (participant, values) in participants {
                    known.entry(participant).or_insert(values);
                }
            }
        }
        let mut models = Vec::new();
        for ((analysis, measure, group), participants) in rows {
            let n = participants.len();
            let where_ = || {
                let group = group
                    .and_then(|g| protocol.between.as_ref().map(|b| b.levels[g].name.clone()))
                    .map_or_else(String::new, |g| format!(", {g}"));
                format!("analysis `{analysis}`, {measure}{group}")
            };
            if n < 2 {
                return Err(PowerError::Pilot(format!(
                    "{}: {n} pilot participant(s); a covariance needs at least 2\n  help: run more pilot sessions in this group",
                    where_()
                )));
            }
            let values: Vec<&Vec<f64>> = participants.values().collect();
            let cells = values.first().map_or(0, |v| v.len());
            if values.iter().any(|v| v.len() != cells) {
                return Err(PowerError::Pilot(format!(
                    "{}: pilot participants have different numbers of cells",
                    where_()
                )));
            }
            let data = DMatrix::from_fn(n, cells, |i, c| values[i][c]);
            let mean = DVector::from_fn(cells, |c, _| data.column(c).mean());
            let centred = DMatrix::from_fn(n, cells, |i, c| data[(i, c)] - mean[c]);
            let covariance = centred.transpose() * &centred / (n as f64 - 1.0);
            let eigen = SymmetricEigen::new(covariance);
            let root = DMatrix::from_diagonal(&eigen.eigenvalues.map(|l| l.max(0.0).sqrt()));
            models.push(CellModel {
                analysis,
                measure,
                group,
                mean,
                loading: eigen.eigenvectors * root,
            });
        }
        Ok(Self {
            participants: report.participants,
            models,
        })
    }

    /// The index of the model a target draws a participant of `group` from.
    fn model_for(&self, target: &super::TargetDesign<'_>, group: Option<usize>) -> Option<usize> {
        let pooled = !target.target.mixed && target.group.is_none();
        let wanted = if pooled { None } else { group };
        self.models.iter().position(|m| {
            m.analysis == target.target.analysis
                && m.measure == target.target.measure
                && m.group == wanted
        })
    }

    /// Every target has a model for each group it draws participants from, of its size.
    pub(crate) fn check(&self, design: &Design<'_>) -> Result<(), PowerError> {
        let levels: Vec<Option<usize>> = match &design.protocol.between {
            Some(b) => (0..b.levels.len()).map(Some).collect(),
            None => vec![None],
        };
        for target in &design.targets {
            for &group in &levels {
                if target.group.is_some() && target.group != group {
                    continue;
                }
                let name = group
                    .and_then(|g| {
                        design
                            .protocol
                            .between
                            .as_ref()
                            .map(|b| b.levels[g].name.as_str())
                    })
                    .unwrap_or(ALL);
                match self.model_for(target, group).map(|i| &self.models[i]) {
                    None => {
                        return Err(PowerError::Pilot(format!(
                            "analysis `{}`, {}: the pilot has no participants in `{name}`\n  help: the pilot must have run every between level the simulated studies assign",
                            target.target.analysis, target.target.measure
                        )));
                    }
                    Some(m) if m.mean.len() != target.cells => {
                        return Err(PowerError::Pilot(format!(
                            "analysis `{}`, {}: the pilot has {} cells, the protocol's design {}\n  help: pass the protocol the pilot was collected with (--protocol)",
                            target.target.analysis,
                            target.target.measure,
                            m.mean.len(),
                            target.cells
                        )));
                    }
                    Some(_) => {}
                }
            }
        }
        Ok(())
    }

    /// Draws participant `index` of a simulated study: one draw per model of their group,
    /// added to every target that uses it.
    pub(crate) fn draw_participant(
        &self,
        design: &Design<'_>,
        study_seed: u64,
        index: u32,
        group: Option<usize>,
        sums: &mut [CellSums],
    ) {
        let mut stream = Stream::simulated_participant(study_seed, index);
        let draws: Vec<Option<DVector<f64>>> = self
            .models
            .iter()
            .map(|m| {
                (m.group.is_none() || m.group == group).then(|| {
                    let z = DVector::from_fn(m.mean.len(), |_, _| stream.normal(1.0));
                    &m.mean + &m.loading * z
                })
            })
            .collect();
        for (target, sums) in design.targets.iter().zip(sums) {
            if target.group.is_some() && target.group != group {
                continue;
            }
            let drawn = self
                .model_for(target, group)
                .and_then(|i| draws[i].as_ref());
            if let Some(x) = drawn {
                sums.push(group, x.iter().copied());
            }
        }
    }
}
