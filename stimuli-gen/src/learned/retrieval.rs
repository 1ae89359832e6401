//! Two-step retrieval (the paper's §"expression transfer"; DESIGN.md "Capture methods"): the
//! entries nearest by emotion distance — Jensen–Shannon divergence of 7-class probabilities —
//! then, among those, the one nearest by geometric distance (L2 of normalised features).

/// Jensen–Shannon divergence in nats: ½ KL(p‖m) + ½ KL(q‖m), m = (p + q)/2. Symmetric, zero
/// iff p = q, bounded by ln 2 (Lin 1991, "Divergence measures based on the Shannon entropy",
/// IEEE Trans. Inf. Theory 37(1); the same as `scipy.spatial.distance.jensenshannon(p, q)**2`
/// with the natural log). Terms with a zero probability contribute zero.
pub fn jsd(p: &[f32], q: &[f32]) -> f64 {
    let mut total = 0.0;
    for (&a, &b) in p.iter().zip(q) {
        let (a, b) = (a.max(0.0) as f64, b.max(0.0) as f64);
        let m = (a + b) / 2.0;
        if a > 0.0 {
            total += 0.5 * a * (a / m).ln();
        }
        if b > 0.0 {
            total += 0.5 * b * (b / m).ln();
        }
    }
    total.max(0.0)
}

/// Squared Euclidean distance.
pub fn l2_squared(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(x, y)| ((x - y) as f64).powi(2)).sum()
}

/// Indices of the `k` entries nearest to `query` by JSD (ties by index).
pub fn nearest_by_emotion(query: &[f32], probabilities: &[Vec<f32>], k: usize) -> Vec<usize> {
    let mut scored: Vec<(f64, usize)> = probabilities
        .iter()
        .enumerate()
        .map(|(i, p)| (jsd(query, p), i))
        .collect();
    scored.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    scored.into_iter().take(k).map(|(_, i)| i).collect()
}

/// The two-step retrieval: among the `k` nearest by emotion, the nearest by geometry.
pub fn two_step(
    query_probabilities: &[f32],
    query_features: &[f32],
    probabilities: &[Vec<f32>],
    features: &[Vec<f32>],
    k: usize,
) -> Option<usize> {
    nearest_by_emotion(query_probabilities, probabilities, k)
        .into_iter()
        .min_by(|&a, &b| {
            l2_squared(query_features, &features[a])
                .total_cmp(&l2_squared(query_features, &features[b]))
                .then(a.cmp(&b))
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn distribution(raw: Vec<f32>) -> Vec<f32> {
        let sum: f32 = raw.iter().sum::<f32>().max(1e-6);
        raw.iter().map(|v| v / sum).collect()
    }

    proptest! {
        #[test]
        fn jsd_is_symmetric_zero_on_equal_and_bounded(a in proptest::collection::vec(0.0f32..1.0, 7), b in proptest::collection::vec(0.0f32..1.0, 7)) {
            let (p, q) = (distribution(a), distribution(b));
            prop_assert!((jsd(&p, &q) - jsd(&q, &p)).abs() < 1e-12);
            prop_assert!(jsd(&p, &p).abs() < 1e-9);
            prop_assert!(jsd(&p, &q) <= std::f64::consts::LN_2 + 1e-9);
            prop_assert!(jsd(&p, &q) >= 0.0);
        }
    }

    #[test]
    fn disjoint_distributions_reach_ln_2() {
        let p = [1.0, 0.0, 0.0];
        let q = [0.0, 0.5, 0.5];
        assert!((jsd(&p, &q) - std::f64::consts::LN_2).abs() < 1e-12);
    }

    #[test]
    fn retrieval_finds_the_geometric_nearest_among_the_emotional_top_k() {
        // 100 entries: the first 40 share the query's emotion profile; entry 7 is the
        // geometric nearest of those; entry 90 is nearer in geometry but another emotion.
        let query_p = vec![0.9, 0.05, 0.05];
        let mut probabilities = vec![];
        let mut features = vec![];
        for i in 0..100 {
            let p = if i < 40 {
                vec![0.88, 0.06, 0.06]
            } else {
                vec![0.05, 0.9, 0.05]
            };
            probabilities.push(p);
            features.push(vec![10.0 + i as f32, 0.0]);
        }
        features[7] = vec![1.0, 0.0];
        features[90] = vec![0.0, 0.0];
        let query_f = vec![0.0, 0.0];
        let top = nearest_by_emotion(&query_p, &probabilities, 30);
        assert!(top.iter().all(|i| *i < 40));
        // Brute force over the top 30 agrees with two_step.
        let brute = *top
            .iter()
            .min_by(|a, b| {
                l2_squared(&query_f, &features[**a])
                    .total_cmp(&l2_squared(&query_f, &features[**b]))
            })
            .unwrap();
        let found = two_step(&query_p, &query_f, &probabilities, &features, 30).unwrap();
        assert_eq!(found, brute);
        assert_eq!(found, 7);
    }
}
