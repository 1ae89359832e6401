//! The readable output of `analysis mixed`, laid out like lme4's `summary()` followed by afex's
//! and lmerTest's term tables and emmeans' means. Each table of a fit is built once as a
//! [`Table`] and rendered for the terminal ([`Table::text`]) or the report's Markdown
//! ([`Table::markdown`]).

use std::fmt::Write;

use super::MixedReport;
use crate::numbers::{decimal as num, p_cell};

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

    for table in tables(r) {
        let _ = writeln!(out, "{}", table.text());
    }
    if !r.warnings.is_empty() {
        let _ = writeln!(out);
        for w in &r.warnings {
            let _ = writeln!(out, "warning: {w}");
        }
    }
    out
}

/// One table of a fit: its title, column names and cells; the numeric columns are
/// right-aligned on a terminal.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    pub title: String,
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
    /// Per column: numbers (right-aligned) or names.
    pub numeric: Vec<bool>,
}

impl Table {
    fn new(title: impl Into<String>, columns: &[(&str, bool)]) -> Self {
        Self {
            title: title.into(),
            header: columns.iter().map(|(c, _)| (*c).to_owned()).collect(),
            rows: Vec::new(),
            numeric: columns.iter().map(|(_, n)| *n).collect(),
        }
    }

    /// The title, then the header and rows indented, each column as wide as its widest cell.
    pub fn text(&self) -> String {
        let widths: Vec<usize> = (0..self.header.len())
            .map(|k| {
                std::iter::once(&self.header)
                    .chain(&self.rows)
                    .map(|row| row.get(k).map_or(0, |c| c.chars().count()))
                    .max()
                    .unwrap_or(0)
            })
            .collect();
        let line = |row: &[String]| {
            let cells: Vec<String> = row
                .iter()
                .enumerate()
                .map(|(k, cell)| {
                    let pad = widths[k].saturating_sub(cell.chars().count());
                    if self.numeric[k] {
                        format!("{}{cell}", " ".repeat(pad))
                    } else {
                        format!("{cell}{}", " ".repeat(pad))
                    }
                })
                .collect();
            format!("  {}", cells.join("  ").trim_end())
        };
        let mut out = format!("{}\n", self.title);
        out += &line(&self.header);
        out.push('\n');
        for row in &self.rows {
            out += &line(row);
            out.push('\n');
        }
        out
    }

    /// The title in bold, then a Markdown table.
    pub fn markdown(&self) -> String {
        let row = |cells: &[String]| format!("| {} |\n", cells.join(" | "));
        let mut out = format!("**{}**\n\n", self.title);
        out += &row(&self.header);
        out += &row(&vec!["---".to_owned(); self.header.len()]);
        for cells in &self.rows {
            out += &row(cells);
        }
        out
    }
}

/// The tables of a fit, in the order they are shown: random effects, fixed effects, then
/// those the fit has of the likelihood-ratio tests, the Satterthwaite F tests, the marginal
/// means and the pairwise contrasts.
pub fn tables(r: &MixedReport) -> Vec<Table> {
    let linear = r.family != "binomial";
    let mut out = Vec::new();
    let mut random = Table::new(
        "Random effects",
        &[
            ("Group", false),
            ("Term", false),
            ("Variance", true),
            ("SD", true),
            ("Corr", false),
        ],
    );
    for v in &r.random {
        let corr: Vec<String> = v.corr.iter().map(|c| num(c.r, 3)).collect();
        random.rows.push(vec![
            v.group.clone(),
            v.term.clone(),
            num(v.variance, 4),
            num(v.sd, 4),
            corr.join(" "),
        ]);
    }
    out.push(random);
    let statistic = if linear { "t" } else { "z" };
    let mut columns = vec![
        ("Term", false),
        ("Estimate", true),
        ("SE", true),
        (statistic, true),
    ];
    if linear {
        columns.push(("df", true));
    }
    columns.push(("p", true));
    let mut fixed = Table::new("Fixed effects", &columns);
    for f in &r.fixed {
        let mut row = vec![
            f.term.clone(),
            num(f.estimate, 4),
            num(f.se, 4),
            num(f.t.or(f.z).unwrap_or(f64::NAN), 3),
        ];
        if linear {
            row.push(f.df.map_or(String::new(), |d| num(d, 2)));
        }
        row.push(p_cell(f.p));
        fixed.rows.push(row);
    }
    out.push(fixed);
    if !r.lrt.is_empty() {
        let mut lrt = Table::new(
            "Likelihood-ratio tests (each term dropped, ML refits; afex method = \"LRT\")",
            &[("Term", false), ("df", true), ("Chisq", true), ("p", true)],
        );
        for t in &r.lrt {
            lrt.rows.push(vec![
                t.term.clone(),
                t.df.to_string(),
                num(t.chisq, 3),
                p_cell(t.p),
            ]);
        }
        out.push(lrt);
    }
    if !r.satterthwaite.is_empty() {
        let mut f_tests = Table::new(
            "F tests with Satterthwaite df (lmerTest)",
            &[
                ("Term", false),
                ("NumDF", true),
                ("DenDF", true),
                ("F", true),
                ("p", true),
            ],
        );
        for t in &r.satterthwaite {
            f_tests.rows.push(vec![
                t.term.clone(),
                t.num_df.to_string(),
                num(t.den_df, 2),
                num(t.f, 3),
                p_cell(t.p),
            ]);
        }
        out.push(f_tests);
    }
    if !r.emmeans.is_empty() {
        let scale = if linear { "" } else { " (probabilities)" };
        let mut means = Table::new(
            format!("Estimated marginal means{scale}"),
            &[
                ("Factor", false),
                ("Level", false),
                ("Estimate", true),
                ("SE", true),
            ],
        );
        for m in &r.emmeans {
            means.rows.push(vec![
                m.factor.clone(),
                m.level.clone(),
                num(m.estimate, 4),
                num(m.se, 4),
            ]);
        }
        out.push(means);
        let scale = if linear { "" } else { " (log odds ratios)" };
        let mut contrasts = Table::new(
            format!("Pairwise contrasts{scale}"),
            &[
                ("Contrast", false),
                ("Estimate", true),
                ("SE", true),
                ("z", true),
                ("p bonf", true),
                ("p holm", true),
            ],
        );
        for c in &r.contrasts {
            contrasts.rows.push(vec![
                c.contrast.clone(),
                num(c.estimate, 4),
                num(c.se, 4),
                num(c.z, 3),
                p_cell(c.p_bonferroni),
                p_cell(c.p_holm),
            ]);
        }
        out.push(contrasts);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::Table;

    fn table() -> Table {
        let mut t = Table::new("Fixed effects", &[("Term", false), ("Estimate", true)]);
        t.rows.push(vec!["(Intercept)".into(), "4.3459".into()]);
        t.rows.push(vec!["cond1".into(), "-0.46".into()]);
        t
    }

    /// One table, two renderings: names left and numbers right in columns as wide as their
    /// widest cell for the terminal; a pipe table under a bold title for Markdown.
    #[test]
    fn a_table_renders_as_text_and_as_markdown() {
        assert_eq!(
            table().text(),
            "Fixed effects\n  Term         Estimate\n  (Intercept)    4.3459\n  cond1           -0.46\n"
        );
        assert_eq!(
            table().markdown(),
            "**Fixed effects**\n\n| Term | Estimate |\n| --- | --- |\n| (Intercept) | 4.3459 |\n| cond1 | -0.46 |\n"
        );
    }
}
