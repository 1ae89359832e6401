//! An A/B study end to end: simulated participants of the EMOTE-shaped example (planted
//! Bradley–Terry worths, two inattentive participants) through the real session and storage,
//! then `analysis report`'s reader and `[exclusions]`: the attention check scores the catch
//! pairs — "no preference" for a clip against itself, the truth over the broken clip — and its
//! counts equal an independent count over the CSVs.
#![allow(clippy::unwrap_used)] // Test code: a failed unwrap is a failed test.

use std::path::Path;

use analysis::report::ReportOptions;

const PLANTED: &str = r#"
[exclusions]
attention = { sets = ["same", "known_bad"], min_accuracy = 0.75 }
[simulation]
[[simulation.measures]]
question = "natural"
worth = { ours = 0.8, base1 = 0.0, base2 = -0.4, base3 = 0.3, truth = 3.0, broken = -3.0 }
position_bias = 0.2
tie_share = 0.8
[[simulation.inattentive]]
participants = [3, 7]
"#;

#[test]
fn catch_pairs_are_scored_by_the_attention_check() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let path = root.join("protocols/examples/ab-preference.toml");
    let text = format!("{}{PLANTED}", std::fs::read_to_string(&path).unwrap());
    let protocol = protocols::parse_bytes(&path, text.as_bytes()).unwrap();
    let results = std::env::temp_dir().join(format!("mien-pairs-e2e-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&results);
    let pause = std::time::Duration::ZERO;
    study_app::simulate::simulate(&protocol, &results, 10, 11, pause, None).unwrap();
    // Independently: per participant, the catch trials answered right.
    let mut expected = Vec::new();
    for p in 1..=10 {
        let csv = results.join(format!(
            "ab-preference/sub-S{p:02}/sub-S{p:02}_ses-1_trials.csv"
        ));
        let rows =
            protocols::record::rows_by_column(&std::fs::read_to_string(csv).unwrap()).unwrap();
        assert_eq!(rows.len(), 42);
        let (mut right, mut checks) = (0, 0);
        for row in &rows {
            match row["stimulus_set"].as_str() {
                "same" => {
                    checks += 1;
                    right += usize::from(row["natural"] == "tie");
                    assert_eq!(row["a_stimulus_id"], row["b_stimulus_id"]);
                }
                "known_bad" => {
                    checks += 1;
                    right += usize::from(row["natural_level"] == "truth");
                    let levels = [row["a_level"].as_str(), row["b_level"].as_str()];
                    assert!(levels.contains(&"truth") && levels.contains(&"broken"));
                }
                _ => {}
            }
        }
        assert_eq!(checks, 14);
        expected.push((format!("S{p:02}"), right));
    }
    let report = analysis::report::run(
        &protocol,
        std::slice::from_ref(&results),
        &ReportOptions::new(results.join("report")),
        &mut |_| {},
    )
    .unwrap();
    for (participant, right) in &expected {
        let reasons = report
            .exclusions
            .participants
            .iter()
            .find(|e| &e.participant == participant)
            .map(|e| e.reasons.clone())
            .unwrap_or_default();
        let excluded = (*right as f64) / 14.0 < 0.75;
        assert_eq!(
            !reasons.is_empty(),
            excluded,
            "{participant}: {right} of 14, {reasons:?}"
        );
        if excluded {
            assert!(
                reasons[0].contains(&format!("{right} of 14 correct")),
                "{participant}: {reasons:?}"
            );
        }
    }
    // The inattentive participants answer at random and fail; the attentive ones mostly pass.
    for participant in ["S03", "S07"] {
        assert!(
            report
                .exclusions
                .participants
                .iter()
                .any(|e| e.participant == participant)
        );
    }
    assert!(
        report.exclusions.participants.len() <= 5,
        "{:?}",
        report.exclusions.participants
    );
    std::fs::remove_dir_all(&results).unwrap();
}
