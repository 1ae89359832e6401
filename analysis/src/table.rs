//! The readable ANOVA table, laid out like SPSS's "Tests of Within-Subjects Effects" and afex's
//! `nice()`: one line per effect, Greenhouse-Geisser df and p where sphericity is violated
//! (marked `*`), then Mauchly's test, the epsilons and the pairwise comparisons.

use std::fmt::Write;

use crate::numbers::{decimal as num, p_cell};
use crate::{Adjustment, AnovaReport};

/// Renders the report as plain text for a terminal.
pub fn render(report: &AnovaReport, adjustment: Adjustment) -> String {
    let mut out = String::new();
    let d = &report.design;
    let _ = writeln!(
        out,
        "Repeated-measures ANOVA of `{}` by {}{} (n = {})",
        d.dv,
        d.within.join(" × "),
        d.between
            .as_ref()
            .map_or(String::new(), |b| format!(", between {b}")),
        report.n
    );
    if !d.filters.is_empty() {
        let _ = writeln!(out, "rows where {}", d.filters.join(" and "));
    }
    let _ = writeln!(
        out,
        "{} rows used, {} dropped for missing values",
        report.rows_used, report.rows_missing
    );
    for e in &report.excluded {
        let _ = writeln!(out, "excluded {}: {}", e.participant, e.reason);
    }
    let _ = writeln!(out);
    let width = report
        .effects
        .iter()
        .map(|e| e.effect.len())
        .max()
        .unwrap_or(6)
        .max(6);
    let _ = writeln!(
        out,
        "{:<width$}  {:>8} {:>9} {:>12} {:>12} {:>9} {:>7} {:>6} {:>6}",
        "Effect", "df1", "df2", "SS", "SS error", "F", "p", "ηp²", "ηG²"
    );
    for e in &report.effects {
        let (df1, df2, p, mark) = match (&e.corrected, e.gg_applied) {
            (Some(c), true) => (num(c.gg.df1, 3), num(c.gg.df2, 3), c.gg.p, "*"),
            _ => (e.df1.to_string(), e.df2.to_string(), e.p, ""),
        };
        let _ = writeln!(
            out,
            "{:<width$}  {:>8} {:>9} {:>12} {:>12} {:>9} {:>7} {:>6} {:>6}{mark}",
            e.effect,
            df1,
            df2,
            num(e.ss_effect, 3),
            num(e.ss_error, 3),
            num(e.f, 3),
            p_cell(p),
            num(e.partial_eta_sq, 3),
            num(e.generalized_eta_sq, 3),
        );
    }
    let _ = writeln!(
        out,
        "* sphericity violated or untestable: Greenhouse-Geisser corrected df and p\n"
    );
    let _ = writeln!(out, "Mauchly's test and epsilons");
    let _ = writeln!(
        out,
        "{:<width$}  {:>8} {:>9} {:>4} {:>7} {:>7} {:>7} {:>7} {:>7}",
        "Effect", "W", "χ²", "df", "p", "ε GG", "ε HF", "HF raw", "ε LB"
    );
    for e in report.effects.iter().filter(|e| e.epsilon.is_some()) {
        let Some(eps) = &e.epsilon else { continue };
        let test = match &e.mauchly {
            Some(m) => format!(
                "{:>8} {:>9} {:>4} {:>7}",
                num(m.w, 4),
                num(m.chi2, 3),
                m.df,
                p_cell(m.p)
            ),
            None => format!("{:>8} {:>9} {:>4} {:>7}", ".", ".", ".", "."),
        };
        let _ = writeln!(
            out,
            "{:<width$}  {test} {:>7} {:>7} {:>7} {:>7}",
            e.effect,
            num(eps.gg, 3),
            num(eps.hf, 3),
            num(eps.hf_raw, 3),
            num(eps.lower_bound, 3)
        );
        if let Some(note) = &e.mauchly_note {
            let _ = writeln!(out, "{:<width$}    Mauchly {note}", "");
        }
    }
    let label = match adjustment {
        Adjustment::Bonferroni => "Bonferroni",
        Adjustment::Holm => "Holm",
    };
    let _ = writeln!(
        out,
        "\nPairwise comparisons ({label}-adjusted; mean difference a − b, 95% family CI by Bonferroni)"
    );
    for p in report.pairwise.iter().chain(&report.simple_pairwise) {
        let within = p.within_level_of.as_ref().map_or(String::new(), |w| {
            w.iter().map(|(k, v)| format!(" [{k}={v}]")).collect()
        });
        let _ = writeln!(
            out,
            "{}{}: {} − {} = {} (SE {}), t({}) = {}, p = {}, CI [{}, {}]",
            p.factor,
            within,
            p.a,
            p.b,
            num(p.mean_diff, 3),
            num(p.se, 3),
            p.df,
            num(p.t, 3),
            p_cell(p.p_adjusted(adjustment)),
            num(p.ci_low, 3),
            num(p.ci_high, 3)
        );
    }
    let tested: Vec<_> = report
        .shapiro_wilk
        .iter()
        .filter(|s| s.p.is_some())
        .collect();
    let violations = tested
        .iter()
        .filter(|s| s.p.is_some_and(|p| p < 0.05))
        .count();
    let undefined = report.shapiro_wilk.len() - tested.len();
    let _ = writeln!(
        out,
        "\nShapiro-Wilk: {violations} of {} cells with p < .05{}",
        tested.len(),
        if undefined > 0 {
            format!(", {undefined} undefined (constant or too small)")
        } else {
            String::new()
        }
    );
    let outliers: usize = report.outliers.iter().map(|o| o.outliers.len()).sum();
    let extreme: usize = report.outliers.iter().map(|o| o.extreme.len()).sum();
    let _ = writeln!(
        out,
        "Boxplot: {outliers} outlier(s) beyond 1.5 IQR and {extreme} extreme value(s) beyond 3 IQR across cells"
    );
    out
}
