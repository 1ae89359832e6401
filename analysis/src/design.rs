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

/// A main effect or interaction: the indices of its within factors, ascending.
pub type Effect = Vec<usize>;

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
