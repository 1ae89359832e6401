//! The analysis input: one value per participant × within cell, plus an optional between group.

use nalgebra::DMatrix;

/// A within-participants factor and its levels, in the order analyses report them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WithinFactor {
    pub name: String,
    pub levels: Vec<String>,
}

/// The between-participants factor: each participant's group index into `levels`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BetweenFactor {
    pub name: String,
    pub levels: Vec<String>,
    pub group_of: Vec<usize>,
}

/// Aggregated repeated-measures data: `values[(i, c)]` is participant i's mean in cell c.
///
/// Cells are in row-major order of `factors`: the last factor varies fastest, so cell
/// `(l_1, …, l_F)` has index `((l_1 · L_2 + l_2) · L_3 + l_3) …`.
#[derive(Debug, Clone, PartialEq)]
pub struct CellMeans {
    pub subjects: Vec<String>,
    pub factors: Vec<WithinFactor>,
    pub between: Option<BetweenFactor>,
    pub values: DMatrix<f64>,
}

impl CellMeans {
    pub fn n_cells(&self) -> usize {
        self.factors.iter().map(|f| f.levels.len()).product()
    }

    /// The level index of each factor for cell `cell`.
    pub fn cell_levels(&self, mut cell: usize) -> Vec<usize> {
        let mut levels = vec![0; self.factors.len()];
        for (slot, factor) in levels.iter_mut().zip(&self.factors).rev() {
            let count = factor.levels.len();
            *slot = cell % count;
            cell /= count;
        }
        levels
    }

    /// Human-readable cell label, e.g. `character=mira, emotion=anger`.
    pub fn cell_label(&self, cell: usize) -> Vec<(String, String)> {
        self.cell_levels(cell)
            .into_iter()
            .zip(&self.factors)
            .map(|(l, f)| (f.name.clone(), f.levels[l].clone()))
            .collect()
    }
}

impl CellMeans {
    /// Participants × combinations of the `keep` factors (row-major in `keep` order), each the
    /// mean over the other factors' cells.
    pub fn marginal(&self, keep: &[usize]) -> DMatrix<f64> {
        let combos: usize = keep.iter().map(|&f| self.factors[f].levels.len()).product();
        let mut sums = DMatrix::zeros(self.values.nrows(), combos);
        let mut counts = vec![0usize; combos];
        for cell in 0..self.n_cells() {
            let levels = self.cell_levels(cell);
            let combo = keep
                .iter()
                .fold(0, |acc, &f| acc * self.factors[f].levels.len() + levels[f]);
            counts[combo] += 1;
            let mut column = sums.column_mut(combo);
            column += self.values.column(cell);
        }
        for (combo, &count) in counts.iter().enumerate() {
            let mut column = sums.column_mut(combo);
            column /= count.max(1) as f64;
        }
        sums
    }
}

/// One observation: a participant's value in one cell (several per cell are averaged).
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    pub subject: String,
    /// The participant's between-participants level, when the design has one.
    pub group: Option<String>,
    /// Level index of each within factor, in factor order.
    pub levels: Vec<usize>,
    pub value: f64,
}

/// A participant left out of the analysis, and why.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Excluded {
    pub participant: String,
    pub reason: String,
}

/// Why observations do not make a design.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DesignError {
    #[error(
        "participant `{participant}` appears in more than one level of `{between}` ({levels})\n  help: a between-participants factor must be constant within each participant"
    )]
    BetweenVaries {
        participant: String,
        between: String,
        levels: String,
    },
    #[error("{found} participant(s) with complete data, at least {needed} are needed{}", if *.excluded > 0 { format!(" ({} excluded for missing cells)", .excluded) } else { String::new() })]
    TooFewParticipants {
        found: usize,
        needed: usize,
        excluded: usize,
    },
}

impl CellMeans {
    /// Averages observations per participant × cell and drops, listwise, every participant
    /// missing a cell (returned with the first missing cell named). Participants keep their
    /// order of first appearance; between levels follow `between_order`, then first
    /// appearance.
    pub fn from_observations(
        factors: Vec<WithinFactor>,
        between: Option<(&str, &[String])>,
        observations: &[Observation],
    ) -> Result<(Self, Vec<Excluded>), DesignError> {
        let cells: usize = factors.iter().map(|f| f.levels.len()).product();
        let mut order: Vec<&str> = Vec::new();
        /// Running sums of one participant's cells.
        struct Cells<'a> {
            total: Vec<f64>,
            count: Vec<u32>,
            group: Option<&'a str>,
        }
        let mut sums: std::collections::HashMap<&str, Cells> = std::collections::HashMap::new();
        for o in observations {
            let entry = sums.entry(o.subject.as_str()).or_insert_with(|| {
                order.push(o.subject.as_str());
                Cells {
                    total: vec![0.0; cells],
                    count: vec![0; cells],
                    group: None,
                }
            });
            let cell = o
                .levels
                .iter()
                .zip(&factors)
                .fold(0, |acc, (&l, f)| acc * f.levels.len() + l);
            entry.total[cell] += o.value;
            entry.count[cell] += 1;
            if let (Some((name, _)), Some(group)) = (between, o.group.as_deref()) {
                match entry.group {
                    Some(existing) if existing != group => {
                        return Err(DesignError::BetweenVaries {
                            participant: o.subject.clone(),
                            between: name.to_owned(),
                            levels: format!("{existing}, {group}"),
                        });
                    }
                    _ => entry.group = Some(group),
                }
            }
        }
        let mut excluded = Vec::new();
        let mut complete: Vec<(&str, Vec<f64>, Option<&str>)> = Vec::new();
        for subject in order {
            let Cells {
                total,
                count,
                group,
            } = &sums[subject];
            match (0..cells).find(|&c| count[c] == 0) {
                None => complete.push((
                    subject,
                    total
                        .iter()
                        .zip(count)
                        .map(|(t, &c)| t / f64::from(c))
                        .collect(),
                    *group,
                )),
                Some(first) => {
                    let missing = count.iter().filter(|&&c| c == 0).count();
                    let probe = Self {
                        subjects: vec![],
                        factors: factors.clone(),
                        between: None,
                        values: DMatrix::zeros(0, cells),
                    };
                    let label: Vec<String> = probe
                        .cell_label(first)
                        .into_iter()
                        .map(|(f, l)| format!("{f}={l}"))
                        .collect();
                    let more = if missing > 1 {
                        format!(" and {} more cell(s)", missing - 1)
                    } else {
                        String::new()
                    };
                    excluded.push(Excluded {
                        participant: subject.to_owned(),
                        reason: format!("no data in cell {}{more}", label.join(", ")),
                    });
                }
            }
        }
        let between_factor = between.map(|(name, declared)| {
            let mut levels: Vec<String> = declared
                .iter()
                .filter(|l| complete.iter().any(|c| c.2 == Some(l.as_str())))
                .cloned()
                .collect();
            for (_, _, group) in &complete {
                if let Some(g) = group
                    && !levels.iter().any(|l| l == g)
                {
                    levels.push((*g).to_owned());
                }
            }
            let group_of = complete
                .iter()
                .map(|c| {
                    c.2.and_then(|g| levels.iter().position(|l| l == g))
                        .unwrap_or(0)
                })
                .collect();
            BetweenFactor {
                name: name.to_owned(),
                levels,
                group_of,
            }
        });
        let needed = 2 + between_factor
            .as_ref()
            .map_or(0, |b| b.levels.len().saturating_sub(1));
        if complete.len() < needed {
            return Err(DesignError::TooFewParticipants {
                found: complete.len(),
                needed,
                excluded: excluded.len(),
            });
        }
        let values = DMatrix::from_fn(complete.len(), cells, |i, c| complete[i].1[c]);
        let subjects = complete.iter().map(|c| c.0.to_owned()).collect();
        Ok((
            Self {
                subjects,
                factors,
                between: between_factor,
                values,
            },
            excluded,
        ))
    }
}

/// A main effect or interaction: the indices of its within factors, ascending.
pub type Effect = Vec<usize>;

/// An effect's name: its factors' names joined by `:` in factor order (`character:method`).
pub fn effect_name(factors: &[WithinFactor], effect: &[usize]) -> String {
    effect
        .iter()
        .map(|&i| factors[i].name.as_str())
        .collect::<Vec<_>>()
        .join(":")
}

/// Every non-empty subset of `factor_count` factors: main effects first, then 2-way, 3-way …,
/// each order in lexicographic (itertools `combinations`) order.
pub fn all_effects(factor_count: usize) -> Vec<Effect> {
    let mut effects = Vec::new();
    for size in 1..=factor_count {
        combinations(factor_count, size, 0, &mut Vec::new(), &mut effects);
    }
    effects
}

fn combinations(
    n: usize,
    size: usize,
    start: usize,
    current: &mut Vec<usize>,
    out: &mut Vec<Effect>,
) {
    if current.len() == size {
        out.push(current.clone());
        return;
    }
    for i in start..n {
        current.push(i);
        combinations(n, size, i + 1, current, out);
        current.pop();
    }
}

/// Orthonormal Helmert contrasts for `levels` levels: a `levels × (levels − 1)` matrix whose
/// columns are orthonormal and orthogonal to the ones vector (column j contrasts level j + 1
/// with the mean of levels 0..=j).
pub fn helmert(levels: usize) -> DMatrix<f64> {
    let mut h = DMatrix::zeros(levels, levels.saturating_sub(1));
    for j in 0..levels.saturating_sub(1) {
        let k = (j + 1) as f64;
        let norm = (k * (k + 1.0)).sqrt();
        for i in 0..=j {
            h[(i, j)] = 1.0 / norm;
        }
        h[(j + 1, j)] = -k / norm;
    }
    h
}

/// The `cells × df` orthonormal contrast matrix of an effect: the Kronecker product, over the
/// factors in order, of Helmert contrasts (factors in the effect) and the normalised averaging
/// vector 1/√L (factors not in it). The standard multivariate route to RM-ANOVA (e.g. SPSS GLM
/// repeated measures; O'Brien & Kaiser 1985).
pub fn effect_contrasts(factors: &[WithinFactor], effect: &[usize]) -> DMatrix<f64> {
    let mut matrix = DMatrix::from_element(1, 1, 1.0);
    for (index, factor) in factors.iter().enumerate() {
        let levels = factor.levels.len();
        let part = if effect.contains(&index) {
            helmert(levels)
        } else {
            DMatrix::from_element(levels, 1, 1.0 / (levels as f64).sqrt())
        };
        matrix = matrix.kronecker(&part);
    }
    matrix
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn effects_come_in_order_of_size_then_position() {
        assert_eq!(
            all_effects(3),
            vec![
                vec![0],
                vec![1],
                vec![2],
                vec![0, 1],
                vec![0, 2],
                vec![1, 2],
                vec![0, 1, 2]
            ]
        );
    }

    #[test]
    fn helmert_is_orthonormal_and_sums_to_zero() {
        for levels in 2..8 {
            let h = helmert(levels);
            let gram = h.transpose() * &h;
            assert!(
                (gram - DMatrix::identity(levels - 1, levels - 1))
                    .abs()
                    .max()
                    < 1e-14
            );
            assert!(h.row_sum().abs().max() < 1e-14);
        }
    }

    #[test]
    fn effect_contrasts_are_orthonormal_with_the_effect_df() {
        let factors: Vec<WithinFactor> = [4, 7, 3]
            .iter()
            .enumerate()
            .map(|(i, &l)| WithinFactor {
                name: format!("f{i}"),
                levels: (0..l).map(|x| x.to_string()).collect(),
            })
            .collect();
        for effect in all_effects(3) {
            let c = effect_contrasts(&factors, &effect);
            let df: usize = effect
                .iter()
                .map(|&i| factors[i].levels.len() - 1)
                .product();
            assert_eq!(c.shape(), (84, df));
            assert!((c.transpose() * &c - DMatrix::identity(df, df)).abs().max() < 1e-13);
        }
    }

    #[test]
    fn cell_levels_are_row_major() {
        let data = CellMeans {
            subjects: vec![],
            factors: vec![
                WithinFactor {
                    name: "a".into(),
                    levels: vec!["a1".into(), "a2".into()],
                },
                WithinFactor {
                    name: "b".into(),
                    levels: vec!["b1".into(), "b2".into(), "b3".into()],
                },
            ],
            between: None,
            values: DMatrix::zeros(0, 6),
        };
        assert_eq!(data.cell_levels(0), vec![0, 0]);
        assert_eq!(data.cell_levels(2), vec![0, 2]);
        assert_eq!(data.cell_levels(4), vec![1, 1]);
    }
}
