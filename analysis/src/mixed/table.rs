//! The readable output of `analysis mixed`, laid out like lme4's `summary()` followed by afex's
//! and lmerTest's term tables and emmeans' means.

use std::fmt::Write;

use super::MixedReport;
use crate::table::p_text;

/// A number to `digits` decimals, `n/a` when it is not finite.
pub(crate) fn num(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "n/a".into()
    }
}

/// Renders the report for a terminal.
pub fn render(r: &MixedReport) -> String {
    let mut out = String::new();
    let kind = match r.family {
        "binomial" => "Generalized linear mixed model (binomial, logit link)",
        _ => "Linear mixed model",
    };
    let _ = writeln!(out, "{kind} fitted by {}", r.method);
    let _ = writeln!(out, "  {}", r.formula);
    let groups: Vec<String> = r
        .groups
        .iter()
        .map(|g| format!("{} {}", g.group, g.levels))
        .collect();
    let _ = writeln!(
        out,
        "  {} observations{}; groups: {}",
        r.nobs,
        if r.rows_missing > 0 {
            format!(" ({} rows with a missing value left out)", r.rows_missing)
        } else {
            String::new()
        },
        groups.join(", ")
    );
    for f in &r.levels {
        let coded: Vec<String> = f
            .levels
            .iter()
            .enumerate()
            .map(|(i, l)| format!("{} = {l}", i + 1))
            .collect();
        let _ = writeln!(
            out,
            "  {}: {} (sum-to-zero; level {} is minus the sum)",
            f.factor,
            coded.join(", "),
            f.levels.len()
        );
    }
    let _ = writeln!(out);
    let _ = write!(
        out,
        "  logLik {}   -2logLik {}",
        num(r.loglik, 4),
        num(r.minus_two_loglik, 4)
    );
    if let Some(reml) = r.reml_criterion {
        let _ = write!(out, "   REML criterion {}", num(reml, 4));
    }
    let _ = writeln!(
        out,
        "   AIC {}   BIC {}   df {}",
        num(r.aic, 2),
        num(r.bic, 2),
        r.df
    );
    let _ = writeln!(
        out,
        "  converged: {}   singular: {}",
        if r.converged { "yes" } else { "NO" },
        if r.singular { "YES" } else { "no" }
    );
    let _ = writeln!(out);

    let _ = writeln!(out, "Random effects");
    let gw = r
        .random
        .iter()
        .map(|v| v.group.len())
        .max()
        .unwrap_or(5)
        .max(5);
    let tw = r
        .random
        .iter()
        .map(|v| v.term.len())
        .max()
        .unwrap_or(4)
        .max(4);
    let _ = writeln!(
        out,
        "  {:<gw$}  {:<tw$}  {:>10}  {:>9}  Corr",
        "Group", "Term", "Variance", "SD"
    );
    for v in &r.random {
        let corr: Vec<String> = v.corr.iter().map(|c| num(c.r, 3)).collect();
        let _ = writeln!(
            out,
            "  {:<gw$}  {:<tw$}  {:>10}  {:>9}  {}",
            v.group,
            v.term,
            num(v.variance, 4),
            num(v.sd, 4),
            corr.join(" ")
        );
    }
    let _ = writeln!(out);

    let _ = writeln!(out, "Fixed effects");
    let fw = r
        .fixed
        .iter()
        .map(|f| f.term.len())
        .max()
        .unwrap_or(4)
        .max(4);
    let linear = r.family != "binomial";
    let _ = writeln!(
        out,
        "  {:<fw$}  {:>10}  {:>9}  {:>8}{}  {:>6}",
        "Term",
        "Estimate",
        "SE",
        if linear { "t" } else { "z" },
        if linear { "        df" } else { "" },
        "p"
    );
    for f in &r.fixed {
        let ratio = f.t.or(f.z).unwrap_or(f64::NAN);
        let df =
            f.df.map_or(String::new(), |d| format!("  {:>8}", num(d, 2)));
        let _ = writeln!(
            out,
            "  {:<fw$}  {:>10}  {:>9}  {:>8}{}  {:>6}",
            f.term,
            num(f.estimate, 4),
            num(f.se, 4),
            num(ratio, 3),
            if linear { df } else { String::new() },
            p_text(f.p)
        );
    }

    if !r.lrt.is_empty() {
        let _ = writeln!(out);
        let _ = writeln!(
            out,
            "Likelihood-ratio tests (each term dropped, ML refits; afex method = \"LRT\")"
        );
        let w = r.lrt.iter().map(|t| t.term.len()).max().unwrap_or(4).max(4);
        let _ = writeln!(
            out,
            "  {:<w$}  {:>3}  {:>10}  {:>6}",
            "Term", "df", "Chisq", "p"
        );
        for t in &r.lrt {
            let _ = writeln!(
                out,
                "  {:<w$}  {:>3}  {:>10}  {:>6}",
                t.term,
                t.df,
                num(t.chisq, 3),
                p_text(t.p)
            );
        }
    }
    if !r.satterthwaite.is_empty() {
        let _ = writeln!(out);
        let _ = writeln!(out, "F tests with Satterthwaite df (lmerTest)");
        let w = r
            .satterthwaite
            .iter()
            .map(|t| t.term.len())
            .max()
            .unwrap_or(4)
            .max(4);
        let _ = writeln!(
            out,
            "  {:<w$}  {:>5}  {:>9}  {:>9}  {:>6}",
            "Term", "NumDF", "DenDF", "F", "p"
        );
        for t in &r.satterthwaite {
            let _ = writeln!(
                out,
                "  {:<w$}  {:>5}  {:>9}  {:>9}  {:>6}",
                t.term,
                t.num_df,
                num(t.den_df, 2),
                num(t.f, 3),
                p_text(t.p)
            );
        }
    }
    if !r.emmeans.is_empty() {
        let _ = writeln!(out);
        let scale = if linear { "" } else { " (probabilities)" };
        let _ = writeln!(out, "Estimated marginal means{scale}");
        for m in &r.emmeans {
            let _ = writeln!(
                out,
                "  {} = {:<12}  {:>9}  SE {:>8}",
                m.factor,
                m.level,
                num(m.estimate, 4),
                num(m.se, 4)
            );
        }
        let _ = writeln!(
            out,
            "Pairwise contrasts{}",
            if linear { "" } else { " (log odds ratios)" }
        );
        let w = r
            .contrasts
            .iter()
            .map(|c| c.contrast.len())
            .max()
            .unwrap_or(8)
            .max(8);
        let _ = writeln!(
            out,
            "  {:<w$}  {:>9}  {:>8}  {:>8}  {:>6}  {:>6}",
            "Contrast", "Estimate", "SE", "z", "p bonf", "p holm"
        );
        for c in &r.contrasts {
            let _ = writeln!(
                out,
                "  {:<w$}  {:>9}  {:>8}  {:>8}  {:>6}  {:>6}",
                c.contrast,
                num(c.estimate, 4),
                num(c.se, 4),
                num(c.z, 3),
                p_text(c.p_bonferroni),
                p_text(c.p_holm)
            );
        }
    }
    if !r.warnings.is_empty() {
        let _ = writeln!(out);
        for w in &r.warnings {
            let _ = writeln!(out, "warning: {w}");
        }
    }
    out
}
