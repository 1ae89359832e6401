//! Writing a computed [`Report`]: tidy CSV tables, `results.json`, the figures, `report.md`
//! and a self-contained `report.html` made from the Markdown (pulldown-cmark) with the
//! figures inlined. Every file goes to a temporary file in the output folder, is fsynced and
//! renamed over its name, so an interrupted report leaves no half-written file.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

use protocols::Protocol;
use protocols::analyses::{BetweenUse, Sphericity};

use super::csv::csv_text;
use super::{ALL, Analysis, Correction, Report, ReportError, apa, group_label, label_of, plots};
use crate::numbers::{self, exact};

pub(crate) fn write_file(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    let fail = |e: std::io::Error| ReportError::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let dir = path.parent().unwrap_or_else(|| Path::new("."));
    let mut file = tempfile::NamedTempFile::new_in(dir).map_err(fail)?;
    file.write_all(bytes).map_err(fail)?;
    file.as_file().sync_all().map_err(fail)?;
    file.persist(path).map_err(|e| fail(e.error))?;
    Ok(())
}

fn effects_table(a: &Analysis) -> String {
    let effects = a.effects.iter().zip(&a.corrections).map(|(e, &c)| {
        let gg = e.corrected.as_ref().map(|c| &c.gg);
        let (df1, df2) = apa::reported_df(e, c);
        vec![
            e.effect.clone(),
            e.df1.to_string(),
            e.df2.to_string(),
            exact(e.ss_effect),
            exact(e.ss_error),
            exact(e.f),
            exact(e.p),
            exact(e.partial_eta_sq),
            exact(e.generalized_eta_sq),
            e.mauchly.as_ref().map_or("n/a".into(), |m| exact(m.w)),
            e.mauchly.as_ref().map_or("n/a".into(), |m| exact(m.p)),
            e.epsilon.as_ref().map_or("n/a".into(), |x| exact(x.gg)),
            e.epsilon.as_ref().map_or("n/a".into(), |x| exact(x.hf)),
            gg.map_or("n/a".into(), |g| exact(g.df1)),
            gg.map_or("n/a".into(), |g| exact(g.df2)),
            gg.map_or("n/a".into(), |g| exact(g.p)),
            e.gg_applied.to_string(),
            c.name().to_owned(),
            exact(df1),
            exact(df2),
            exact(apa::reported_p(e, c)),
        ]
    });
    let header = [
        "effect",
        "df1",
        "df2",
        "ss_effect",
        "ss_error",
        "F",
        "p",
        "partial_eta_sq",
        "generalized_eta_sq",
        "mauchly_W",
        "mauchly_p",
        "epsilon_gg",
        "epsilon_hf",
        "gg_df1",
        "gg_df2",
        "gg_p",
        "gg_applied",
        "correction",
        "reported_df1",
        "reported_df2",
        "reported_p",
    ];
    csv_text(&header, effects)
}

fn pairwise_table(a: &Analysis) -> String {
    let pairs = a.pairwise.iter().map(|p| {
        let within = p
            .within_level_of
            .as_ref()
            .map(|w| {
                w.iter()
                    .map(|(k, v)| format!("{k}={v}"))
                    .collect::<Vec<_>>()
                    .join(";")
            })
            .unwrap_or_else(|| "n/a".into());
        vec![
            p.factor.clone(),
            within,
            p.a.clone(),
            p.b.clone(),
            exact(p.mean_diff),
            exact(p.se),
            exact(p.t),
            p.df.to_string(),
            exact(p.p_unc),
            exact(p.p_bonf),
            exact(p.p_holm),
            exact(p.ci_low),
            exact(p.ci_high),
        ]
    });
    let header = [
        "factor",
        "within_level_of",
        "a",
        "b",
        "mean_diff",
        "se",
        "t",
        "df",
        "p_unc",
        "p_bonf",
        "p_holm",
        "ci_low",
        "ci_high",
    ];
    csv_text(&header, pairs)
}

/// Every marginal table of the analysis in one tidy file: a column per factor that any of
/// them is over (in first-use order), `all` where a row's table is not over it.
fn descriptives_table(a: &Analysis) -> String {
    let mut factors: Vec<&str> = Vec::new();
    for t in &a.descriptives {
        for f in &t.factors {
            if !factors.contains(&f.as_str()) {
                factors.push(f);
            }
        }
    }
    let rows = a.descriptives.iter().flat_map(|t| &t.rows).map(|d| {
        let mut row: Vec<String> = factors
            .iter()
            .map(|f| d.levels.get(*f).cloned().unwrap_or_else(|| ALL.into()))
            .collect();
        row.extend([d.n.to_string(), exact(d.mean), exact(d.sd)]);
        row
    });
    let mut header = factors.clone();
    header.extend(["n", "mean", "sd"]);
    csv_text(&header, rows)
}

fn shapiro_table(a: &Analysis) -> String {
    let sw = a.shapiro_wilk.iter().map(|s| {
        let cell = s
            .cell
            .iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect::<Vec<_>>()
            .join(";");
        vec![
            cell,
            s.n.to_string(),
            s.w.map_or("n/a".into(), exact),
            s.p.map_or("n/a".into(), exact),
            s.note.clone().unwrap_or_else(|| "n/a".into()),
        ]
    });
    csv_text(&["cell", "n", "W", "p", "note"], sw)
}

/// Per category: accuracy against chance, Hu, pc and the paired test; then the overall
/// accuracy.
fn recognition_table(r: &crate::recognition::Recognition) -> String {
    let header = [
        "category",
        "trials",
        "correct",
        "accuracy",
        "chance",
        "p_binomial",
        "participants",
        "mean_hu",
        "mean_pc",
        "mean_arcsine_difference",
        "t",
        "df",
        "p",
        "p_bonferroni",
        "p_holm",
    ];
    let chance = |c: &crate::recognition::AgainstChance| {
        vec![
            c.trials.to_string(),
            c.correct.to_string(),
            exact(c.accuracy),
            exact(c.chance),
            exact(c.p_binomial),
        ]
    };
    let rows = r
        .categories
        .iter()
        .map(|c| {
            let mut row = vec![c.category.clone()];
            row.extend(chance(&c.against_chance));
            row.extend([
                c.participants.to_string(),
                exact(c.mean_hu),
                exact(c.mean_pc),
                exact(c.mean_arcsine_difference),
                exact(c.t),
                c.df.to_string(),
                exact(c.p),
                exact(c.p_bonferroni),
                exact(c.p_holm),
            ]);
            row
        })
        .chain(std::iter::once({
            let mut row = vec!["overall".to_owned()];
            row.extend(chance(&r.overall));
            row.extend(std::iter::repeat_n(String::new(), 9));
            row
        }));
    csv_text(&header, rows)
}

/// The recognition section of report.md: a table and the pooled tests per matrix.
fn recognition_text(protocol: &Protocol, report: &Report) -> String {
    let mut md = String::new();
    let matrices: Vec<&super::confusion::ConfusionMatrix> = report
        .confusion
        .iter()
        .filter(|m| m.recognition.is_some())
        .collect();
    if matrices.is_empty() {
        return md;
    }
    let _ = writeln!(
        md,
        "## Recognition

Per category: accuracy against chance (1 / number of options; exact one-sided binomial test), Wagner's (1993) unbiased hit rate Hu and chance proportion pc (means over participants), and the paired t-test of arcsin(√Hu) against arcsin(√pc) (Bonferroni / Holm over the categories). Tables: `tables/recognition_*.csv`; the participants' arcsin(√Hu) − arcsin(√pc): `data/recognition_*.csv`.\n"
    );
    for m in matrices {
        let Some(r) = &m.recognition else { continue };
        let group = if m.group == ALL {
            String::new()
        } else {
            format!(", {}", group_label(protocol, &m.group))
        };
        let _ = writeln!(md, "### `{}`: {}{group}\n", m.question, m.title);
        let _ = writeln!(
            md,
            "| {} | accuracy | p (binomial) | Hu | pc | t (df) | p Bonf. | p Holm |\n|---|---|---|---|---|---|---|---|",
            m.target_factor
        );
        for c in &r.categories {
            let a = &c.against_chance;
            let _ = writeln!(
                md,
                "| {} | {} ({}/{}) | {} | {} | {} | {} ({}) | {} | {} |",
                label_of(protocol, &m.target_factor, &c.category),
                numbers::bounded(a.accuracy, 3),
                a.correct,
                a.trials,
                numbers::p_cell(a.p_binomial),
                numbers::bounded(c.mean_hu, 3),
                numbers::bounded(c.mean_pc, 3),
                numbers::decimal(c.t, 2),
                c.df,
                numbers::p_cell(c.p_bonferroni),
                numbers::p_cell(c.p_holm)
            );
        }
        let o = &r.overall;
        let chi = &r.chi_square;
        let family = report
            .confusion
            .iter()
            .filter(|x| x.question == m.question && x.recognition.is_some())
            .count();
        let bonferroni = if family > 1 {
            format!(
                " (Bonferroni over this question's {family} matrices: p {})",
                numbers::p_value(chi.p_bonferroni)
            )
        } else {
            String::new()
        };
        let _ = writeln!(
            md,
            "\nOverall accuracy {} ({}/{}) against chance {}: p {}. Cohen's κ = {}. χ²({}) = {}{}, p {}{bonferroni}.",
            numbers::bounded(o.accuracy, 3),
            o.correct,
            o.trials,
            numbers::bounded(o.chance, 3),
            numbers::p_value(o.p_binomial),
            numbers::bounded(r.kappa, 3),
            chi.df,
            numbers::decimal(chi.statistic, 2),
            if chi.yates { " (Yates-corrected)" } else { "" },
            numbers::p_value(chi.p),
        );
        if let Some(effects) = &r.anova {
            for e in effects {
                let c = super::compute::correction(e, Sphericity::MauchlyThenGg);
                let _ = writeln!(
                    md,
                    "RM-ANOVA of arcsin(√Hu) − arcsin(√pc) by {} (n = {}): F({}) = {}, p {}, ηp² = {}{}.",
                    e.effect,
                    r.anova_participants,
                    apa::df_text(e, c),
                    numbers::decimal(e.f, 2),
                    numbers::p_value(apa::reported_p(e, c)),
                    numbers::bounded(e.partial_eta_sq, 2),
                    if c == Correction::None {
                        ""
                    } else {
                        " (Greenhouse-Geisser)"
                    }
                );
            }
        }
        md.push('\n');
    }
    md
}

fn stimulus_table(report: &Report) -> String {
    let mut measures: Vec<&str> = Vec::new();
    for row in &report.stimuli {
        for m in row.means.keys() {
            if !measures.contains(&m.as_str()) {
                measures.push(m);
            }
        }
    }
    let mut header = vec!["stimulus_set", "stimulus_id", "group", "trials"];
    header.extend(measures.iter().copied());
    let rows = report.stimuli.iter().map(|r| {
        let mut row = vec![
            r.stimulus_set.clone(),
            r.stimulus_id.clone(),
            r.group.clone(),
            r.trials.to_string(),
        ];
        row.extend(
            measures
                .iter()
                .map(|m| r.means.get(*m).map_or_else(|| "n/a".into(), |x| exact(*x))),
        );
        row
    });
    csv_text(&header, rows)
}

/// `data/<stem>.csv`: the participant × cell means the analysis was computed from.
fn cells_table(protocol: &Protocol, a: &Analysis, within: &[String]) -> String {
    let mut header: Vec<&str> = vec!["participant"];
    let between = protocol.between.as_ref().filter(|_| a.mixed);
    if let Some(b) = between {
        header.push(&b.name);
    }
    header.extend(within.iter().map(String::as_str));
    header.push("value");
    let rows = a.cells.iter().map(|c| {
        let mut row = vec![c.participant.clone()];
        if between.is_some() {
            row.push(c.group.clone().unwrap_or_default());
        }
        row.extend(c.levels.iter().cloned());
        row.push(exact(c.value));
        row
    });
    csv_text(&header, rows)
}

/// `report.R`: every ANOVA again with afex (Singmann et al.; type III sums of squares, as
/// here), from `data/`, each F and p compared with `tables/`.
fn r_script(protocol: &Protocol, report: &Report) -> String {
    let mut r = String::from(
        r#"# Reproduces every ANOVA of this report with R afex, from the report's own data/ (one mean
# per participant and cell, after exclusions) and compares F, p and the Greenhouse-Geisser p
# with tables/. Run in the report folder: Rscript report.R  (install.packages("afex") first).
suppressPackageStartupMessages(library(afex))
largest <- c(F = 0, p = 0, gg_p = 0)
key <- function(x) vapply(strsplit(x, ":"), function(p) paste(sort(p), collapse = ":"), "")
number <- function(x) suppressWarnings(as.numeric(x))
# Every cell as text, as the report wrote it (no type guessing).
read_text <- function(folder, file) read.csv(file.path(folder, file), colClasses = "character")
check <- function(stem, within, between = NULL) {
  d <- read_text("data", paste0(stem, ".csv"))
  d$value <- as.numeric(d$value)
  fit <- aov_ez(id = "participant", dv = "value", data = d, within = within,
                between = between, type = 3)
  none <- as.data.frame(anova(fit, correction = "none"))
  # car leaves out the epsilons of effects whose covariance is singular (df above n - groups);
  # Mien reports them from the singular matrix (see results.json conventions): not compared.
  adj <- suppressWarnings(summary(fit)$pval.adjustments)
  mien <- read_text("tables", paste0("anova_", stem, ".csv"))
  rownames(mien) <- key(mien$effect)
  for (effect in rownames(none)) {
    m <- mien[key(effect), ]
    d_f <- abs(exact(m$F) - none[effect, "F"])
    d_p <- abs(exact(m$p) - none[effect, "Pr(>F)"])
    has_gg <- !is.na(exact(m$gg_p)) && !is.null(adj) && effect %in% rownames(adj)
    d_gg <- if (has_gg) abs(exact(m$gg_p) - adj[effect, "Pr(>F[GG])"]) else 0
    largest <<- pmax(largest, c(d_f, d_p, d_gg))
    cat(sprintf("%-24s %-32s F = %12.6g (afex %12.6g)  p = %.6g (afex %.6g)%s\n", stem, effect,
                exact(m$F), none[effect, "F"], exact(m$p), none[effect, "Pr(>F)"],
                if (has_gg) sprintf("  GG p = %.6g (afex %.6g)", exact(m$gg_p),
                                    adj[effect, "Pr(>F[GG])"]) else ""))
  }
}
"#,
    );
    let quoted = |items: &[String]| {
        items
            .iter()
            .map(|i| format!("\"{i}\""))
            .collect::<Vec<_>>()
            .join(", ")
    };
    for a in &report.analyses {
        let Some(spec) = report.plan.analyses.iter().find(|s| s.id == a.analysis) else {
            continue;
        };
        let between = match (&protocol.between, a.mixed) {
            (Some(b), true) => format!(", between = \"{}\"", b.name),
            _ => String::new(),
        };
        let _ = writeln!(
            r,
            "check(\"{}\", c({}){between})",
            a.stem,
            quoted(&spec.within)
        );
    }
    r.push_str(
        r#"cat(sprintf("largest difference from afex: F %.3g, p %.3g, GG p %.3g\n", largest["F"], largest["p"], largest["gg_p"]))
"#,
    );
    if !report.mixed_models.is_empty() {
        r.push_str(
            r#"
# The mixed models, refitted by lme4 from data/ (the trials each model read) and compared in
# logLik; glmer's inner tolerance tightened (its default 1e-7 stops PIRLS early).
suppressPackageStartupMessages(library(lme4))
options(contrasts = c("contr.sum", "contr.poly"))
check_mixed <- function(stem, formula, binomial, numeric, loglik) {
  d <- read_text("data", paste0(stem, ".csv"))
  for (v in names(d)) d[[v]] <- if (v %in% numeric) as.numeric(d[[v]]) else factor(d[[v]])
  m <- if (binomial) glmer(as.formula(formula), d, family = binomial,
                           control = glmerControl(tolPwrss = 1e-10))
       else lmer(as.formula(formula), d)
  cat(sprintf("%-24s logLik %.6f (lme4 %.6f)\n", stem, loglik, as.numeric(logLik(m))))
}
"#,
        );
        for m in &report.mixed_models {
            let _ = writeln!(
                r,
                "check_mixed(\"{}\", \"{}\", {}, c({}), {:.10})",
                m.stem,
                m.model.formula.replace('\\', "\\\\").replace('"', "\\\""),
                if m.model.family == "binomial" {
                    "TRUE"
                } else {
                    "FALSE"
                },
                quoted(&m.numeric_columns),
                m.model.loglik
            );
        }
    }
    r
}

pub(super) fn write_outputs(
    protocol: &Protocol,
    report: &Report,
    out: &Path,
    emit_r: bool,
) -> Result<(), ReportError> {
    let mkdir = |p: &Path| {
        std::fs::create_dir_all(p).map_err(|e| ReportError::Write {
            path: p.to_path_buf(),
            message: e.to_string(),
        })
    };
    let tables = out.join("tables");
    let figures = out.join("figures");
    let data = out.join("data");
    mkdir(&tables)?;
    mkdir(&figures)?;
    mkdir(&data)?;
    let json = serde_json::to_string_pretty(report).map_err(|e| ReportError::Write {
        path: out.join("results.json"),
        message: e.to_string(),
    })?;
    write_file(&out.join("results.json"), json.as_bytes())?;
    for (name, text) in super::mixed::tables(&report.mixed_models) {
        write_file(&tables.join(name), text.as_bytes())?;
    }
    for m in &report.mixed_models {
        write_file(&data.join(format!("{}.csv", m.stem)), m.data.as_bytes())?;
    }
    for a in &report.analyses {
        let stem = &a.stem;
        write_file(
            &tables.join(format!("anova_{stem}.csv")),
            effects_table(a).as_bytes(),
        )?;
        write_file(
            &tables.join(format!("pairwise_{stem}.csv")),
            pairwise_table(a).as_bytes(),
        )?;
        write_file(
            &tables.join(format!("descriptives_{stem}.csv")),
            descriptives_table(a).as_bytes(),
        )?;
        write_file(
            &tables.join(format!("shapiro_{stem}.csv")),
            shapiro_table(a).as_bytes(),
        )?;
        if let Some(np) = &a.nonparametric {
            let rows = np
                .friedman
                .iter()
                .map(|f| {
                    vec![
                        "friedman".to_owned(),
                        f.factor.clone(),
                        "n/a".into(),
                        "n/a".into(),
                        f.n.to_string(),
                        exact(f.chi2),
                        f.df.to_string(),
                        exact(f.p),
                        "n/a".into(),
                        "n/a".into(),
                        exact(f.kendall_w),
                        "chi2".into(),
                    ]
                })
                .chain(np.signed_rank.iter().map(|s| {
                    vec![
                        "wilcoxon".to_owned(),
                        s.factor.clone(),
                        s.a.clone(),
                        s.b.clone(),
                        s.n.to_string(),
                        exact(s.statistic),
                        "n/a".into(),
                        exact(s.p),
                        exact(s.p_bonf),
                        exact(s.p_holm),
                        "n/a".into(),
                        s.method.to_owned(),
                    ]
                }));
            let header = [
                "test",
                "factor",
                "a",
                "b",
                "n",
                "statistic",
                "df",
                "p",
                "p_bonf",
                "p_holm",
                "kendall_w",
                "p_method",
            ];
            write_file(
                &tables.join(format!("nonparametric_{stem}.csv")),
                csv_text(&header, rows).as_bytes(),
            )?;
        }
        if let Some(spec) = report.plan.analyses.iter().find(|s| s.id == a.analysis) {
            write_file(
                &data.join(format!("{stem}.csv")),
                cells_table(protocol, a, &spec.within).as_bytes(),
            )?;
        }
    }
    if emit_r {
        write_file(&out.join("report.R"), r_script(protocol, report).as_bytes())?;
    }
    for m in &report.confusion {
        let mut header = vec![
            protocol
                .factor(&m.target_factor)
                .map_or_else(|| m.target_factor.clone(), |f| f.column.clone()),
        ];
        header.extend(m.columns.iter().cloned());
        header.push("n".into());
        let header: Vec<&str> = header.iter().map(String::as_str).collect();
        let rows = m.rows.iter().enumerate().map(|(i, target)| {
            let mut row = vec![target.clone()];
            row.extend(m.percent[i].iter().map(|p| exact(*p)));
            row.push(m.counts[i].iter().sum::<u64>().to_string());
            row
        });
        write_file(
            &tables.join(format!("{}.csv", m.file_stem())),
            csv_text(&header, rows).as_bytes(),
        )?;
        if let Some(r) = &m.recognition {
            let stem = m.file_stem().replacen("confusion_", "recognition_", 1);
            write_file(
                &tables.join(format!("{stem}.csv")),
                recognition_table(r).as_bytes(),
            )?;
            let mut header = vec!["participant_id".to_owned()];
            header.extend(m.rows.iter().cloned());
            let header: Vec<&str> = header.iter().map(String::as_str).collect();
            let rows = r.differences.iter().map(|(participant, values)| {
                std::iter::once(participant.clone())
                    .chain(values.iter().map(|v| exact(*v)))
                    .collect()
            });
            write_file(
                &data.join(format!("{stem}.csv")),
                csv_text(&header, rows).as_bytes(),
            )?;
        }
    }
    if !report.stimuli.is_empty() {
        write_file(
            &tables.join("stimuli.csv"),
            stimulus_table(report).as_bytes(),
        )?;
    }
    let mut figure_files = plots::write_figures(protocol, report, &figures)?;
    if let Some(preferences) = &report.preferences {
        figure_files.extend(super::preference_plots::write(
            protocol,
            preferences,
            &figures,
        )?);
    }
    let markdown = render_markdown(protocol, report, &figure_files);
    write_file(&out.join("report.md"), markdown.as_bytes())?;
    let html = render_html(report, &markdown, &figures)?;
    write_file(&out.join("report.html"), html.as_bytes())?;
    Ok(())
}

fn plan_text(protocol: &Protocol, report: &Report) -> String {
    let mut md = String::new();
    let plan = &report.plan;
    let _ = writeln!(
        md,
        "## Analysis plan\n\n{}\n",
        if plan.declared {
            "As the protocol declares (`[[analyses]]`)."
        } else {
            "The protocol declares no `[[analyses]]`; these are the defaults derived from its design."
        }
    );
    for a in &plan.analyses {
        let between = match (a.between, &protocol.between) {
            (_, None) | (BetweenUse::None, _) => "none".to_owned(),
            (BetweenUse::Separate, Some(b)) => format!("one ANOVA per level of `{}`", b.name),
            (BetweenUse::Mixed, Some(b)) => format!("the mixed ANOVA with `{}`", b.name),
            (BetweenUse::Both, Some(b)) => {
                format!("one ANOVA per level of `{}`, and the mixed ANOVA", b.name)
            }
        };
        let sphericity = match a.sphericity {
            Sphericity::MauchlyThenGg => {
                "Greenhouse-Geisser where Mauchly's test rejects sphericity (p < .05) or is undefined"
            }
            Sphericity::Gg => "Greenhouse-Geisser for every effect with df1 > 1",
            Sphericity::Hf => "Huynh-Feldt for every effect with df1 > 1",
        };
        let _ = writeln!(
            md,
            "- `{}`: sets {}; within {}; measures {}; between: {between}; sphericity: {sphericity}; post-hoc: {}.",
            a.id,
            a.sets
                .iter()
                .map(|s| format!("`{s}`"))
                .collect::<Vec<_>>()
                .join(", "),
            a.within
                .iter()
                .map(|s| format!("`{s}`"))
                .collect::<Vec<_>>()
                .join(" × "),
            a.measures
                .iter()
                .map(|s| format!("`{s}`"))
                .collect::<Vec<_>>()
                .join(", "),
            a.adjust.name()
        );
    }
    for c in &plan.confusions {
        let _ = writeln!(
            md,
            "- Confusion matrices of `{}`: panels {}{}.",
            c.question,
            c.rows
                .as_ref()
                .map_or("per stimulus set".to_owned(), |r| format!("by `{r}`")),
            c.per
                .as_ref()
                .map_or(String::new(), |p| format!(", and per level of `{p}`"))
        );
    }
    md.push('\n');
    md
}

fn exclusions_text(report: &Report) -> String {
    let rules = &report.plan.exclusions;
    if rules.is_empty() {
        return String::new();
    }
    let mut md = String::from("## Exclusions\n\n");
    let mut declared = Vec::new();
    if let Some(a) = &rules.attention {
        declared.push(format!(
            "attention checks (sets {}, `{}`) at least {:.0} % correct",
            a.sets.join(", "),
            a.question,
            100.0 * a.min_accuracy
        ));
    }
    if let Some(r) = &rules.response_time {
        declared.push(format!(
            "first answers within {}–{} s (trials outside left out; participants with more than {:.0} % outside excluded)",
            r.min_s,
            r.max_s,
            100.0 * r.max_share_outside
        ));
    }
    if let Some(m) = rules.min_answered_share {
        declared.push(format!(
            "at least {:.0} % of main trials answered",
            100.0 * m
        ));
    }
    if let Some(m) = rules.straight_lining_max_share {
        declared.push(format!(
            "no scale answered with one point on more than {:.0} % of trials",
            100.0 * m
        ));
    }
    let _ = writeln!(md, "Rules (`[exclusions]`): {}.\n", declared.join("; "));
    let summary = &report.exclusions;
    if !summary.applied {
        md.push_str("Not applied (`--no-exclusions`): every participant and trial is analysed; the rules would exclude:\n\n");
    } else {
        let _ = writeln!(
            md,
            "{} participant(s) excluded; {} main trial(s) of the others outside the response-time bounds left out.\n",
            summary.participants.len(),
            summary.response_time_trials
        );
    }
    if summary.participants.is_empty() {
        md.push_str("No participant meets an exclusion rule.\n\n");
    } else {
        md.push_str("| participant | reasons |\n|---|---|\n");
        for p in &summary.participants {
            let _ = writeln!(md, "| {} | {} |", p.participant, p.reasons.join("; "));
        }
        md.push('\n');
    }
    md
}

fn analysis_title(protocol: &Protocol, report: &Report, a: &Analysis) -> String {
    let prefix = if report.plan.analyses.len() > 1 {
        format!("{}: ", a.analysis)
    } else {
        String::new()
    };
    let between = protocol.between.as_ref().map(|b| b.name.as_str());
    match (a.mixed, between) {
        (true, Some(b)) => format!(
            "{prefix}{} — mixed ANOVA ({b} between participants)",
            a.measure.title
        ),
        (_, Some(_)) if a.group != ALL => format!(
            "{prefix}{} — {}",
            a.measure.title,
            group_label(protocol, &a.group)
        ),
        _ => format!("{prefix}{} — all participants", a.measure.title),
    }
}

fn render_markdown(protocol: &Protocol, report: &Report, figures: &[String]) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# {} — results report\n", protocol.study.title);
    let _ = writeln!(
        md,
        "Study `{}` v{}, protocol SHA-256 `{}`.\n",
        protocol.study.id, protocol.study.version, protocol.sha256
    );
    if let Some(hash) = report
        .collected_with
        .as_ref()
        .filter(|h| **h != protocol.sha256)
    {
        let _ = writeln!(
            md,
            "The sessions were collected with protocol SHA-256 `{hash}`; the protocol file has changed since. Every row was checked against it (levels, options, scales, stimulus sets).\n"
        );
    }
    let groups: Vec<String> = report
        .participants_by_group
        .iter()
        .filter(|(g, _)| g.as_str() != ALL)
        .map(|(g, n)| format!("{}: {n}", group_label(protocol, g)))
        .collect();
    let _ = writeln!(
        md,
        "{} participants{}, {} main trials from {} file(s); {} practice rows excluded{}.\n",
        report.participants,
        if groups.is_empty() {
            String::new()
        } else {
            format!(" ({})", groups.join(", "))
        },
        report.main_rows,
        report.files.len(),
        report.practice_rows_excluded,
        if report.pilot_rows_excluded > 0 {
            format!(
                "; {} rows of pilot sessions (participant `pilot`) excluded",
                report.pilot_rows_excluded
            )
        } else {
            String::new()
        }
    );
    for shared in &report.shared_numbers {
        let sessions: Vec<String> = shared
            .sessions
            .iter()
            .map(|(id, file)| format!("{id} (`{file}`)"))
            .collect();
        let _ = writeln!(
            md,
            "**Warning:** participant number {} was used by sessions of different participants: {}. They got the same condition and trial order; two computers probably counted numbers on their own (hand out numbers from `study-app plan --csv`).\n",
            shared.number,
            sessions.join(", ")
        );
    }
    if !report.withdrawn.is_empty() {
        let _ = writeln!(
            md,
            "{} participant(s) withdrew and are left out (`withdrawn/withdrawals.tsv`): {}.\n",
            report.withdrawn.len(),
            report.withdrawn.join(", ")
        );
    }
    md.push_str(&plan_text(protocol, report));
    md.push_str(&exclusions_text(report));
    if let Some(preferences) = &report.preferences {
        md.push_str(&super::preferences::markdown(protocol, preferences));
    }
    for a in &report.analyses {
        let _ = writeln!(md, "## {}\n", analysis_title(protocol, report, a));
        let _ = writeln!(
            md,
            "n = {}.{}\n",
            a.n,
            if a.excluded.is_empty() {
                String::new()
            } else {
                format!(
                    " Excluded: {}.",
                    a.excluded
                        .iter()
                        .map(|e| format!("{} ({})", e.participant, e.reason))
                        .collect::<Vec<_>>()
                        .join("; ")
                )
            }
        );
        let stat = |x: f64| {
            if a.measure.is_proportion() {
                numbers::bounded(x, 3)
            } else {
                numbers::decimal(x, 2)
            }
        };
        for table in &a.descriptives {
            let _ = writeln!(
                md,
                "| {} | M | SD |\n|---|---|---|",
                table.factors.join(" × ")
            );
            for d in &table.rows {
                let cell: Vec<&str> = table
                    .factors
                    .iter()
                    .map(|f| d.levels.get(f).map_or("", |l| label_of(protocol, f, l)))
                    .collect();
                let _ = writeln!(
                    md,
                    "| {} | {} | {} |",
                    cell.join(" × "),
                    stat(d.mean),
                    stat(d.sd)
                );
            }
            md.push('\n');
        }
        let _ = writeln!(
            md,
            "| effect | df | F | p | ηp² | ηG² | Mauchly W (p) | ε GG | ε HF |\n|---|---|---|---|---|---|---|---|---|"
        );
        for (e, &c) in a.effects.iter().zip(&a.corrections) {
            let mauchly = match (&e.mauchly, &e.mauchly_note) {
                (Some(m), _) => format!("{} ({})", numbers::bounded(m.w, 3), numbers::p_cell(m.p)),
                (None, Some(_)) => "undefined".into(),
                _ => "—".into(),
            };
            let _ = writeln!(
                md,
                "| {}{} | {} | {} | {} | {} | {} | {} | {} | {} |",
                e.effect,
                if c == Correction::None { "" } else { "\\*" },
                apa::df_text(e, c),
                numbers::decimal(e.f, 3),
                numbers::p_cell(apa::reported_p(e, c)),
                numbers::bounded(e.partial_eta_sq, 3),
                numbers::bounded(e.generalized_eta_sq, 3),
                mauchly,
                e.epsilon
                    .as_ref()
                    .map_or("—".into(), |x| numbers::bounded(x.gg, 3)),
                e.epsilon
                    .as_ref()
                    .map_or("—".into(), |x| numbers::bounded(x.hf, 3))
            );
        }
        let note = match a.sphericity {
            Sphericity::MauchlyThenGg => {
                "Greenhouse-Geisser corrected (sphericity violated, or untestable because the covariance is singular)"
            }
            Sphericity::Gg => {
                "Greenhouse-Geisser corrected (the plan corrects every effect with df1 > 1)"
            }
            Sphericity::Hf => "Huynh-Feldt corrected (the plan corrects every effect with df1 > 1)",
        };
        let _ = writeln!(md, "\n\\* {note}.\n");
        for s in &a.sentences {
            let _ = writeln!(md, "{s}");
        }
        if let Some(np) = &a.nonparametric {
            let adjustment = super::adjustment(a.adjust);
            let _ = writeln!(
                md,
                "\nNonparametric tests ({}): Friedman per factor on the participants' marginal means; Wilcoxon signed-rank pairs, {}-adjusted.\n",
                np.reason,
                a.adjust.name()
            );
            let _ = writeln!(
                md,
                "| factor | n | χ² | df | p | Kendall's W |\n|---|---|---|---|---|---|"
            );
            for f in &np.friedman {
                let _ = writeln!(
                    md,
                    "| {} | {} | {} | {} | {} | {} |",
                    f.factor,
                    f.n,
                    numbers::decimal(f.chi2, 2),
                    f.df,
                    numbers::p_cell(f.p),
                    numbers::bounded(f.kendall_w, 3)
                );
            }
            let _ = writeln!(
                md,
                "\n| factor | pair | n | W | p | p adj. |\n|---|---|---|---|---|---|"
            );
            for s in &np.signed_rank {
                let _ = writeln!(
                    md,
                    "| {} | {} – {} | {} | {} | {} | {} |",
                    s.factor,
                    label_of(protocol, &s.factor, &s.a),
                    label_of(protocol, &s.factor, &s.b),
                    s.n,
                    numbers::decimal(s.statistic, 1),
                    numbers::p_cell(s.p),
                    numbers::p_cell(s.p_adjusted(adjustment))
                );
            }
        }
        let tested: Vec<_> = a.shapiro_wilk.iter().filter(|s| s.p.is_some()).collect();
        let violations = tested
            .iter()
            .filter(|s| s.p.is_some_and(|p| p < 0.05))
            .count();
        let outliers: usize = a
            .outliers
            .iter()
            .map(|o| o.outliers.len() + o.extreme.len())
            .sum();
        let _ = writeln!(
            md,
            "\nAssumptions: Shapiro-Wilk p < .05 in {violations} of {} cells ({} undefined); {outliers} boxplot outlier value(s) across cells.\n",
            tested.len(),
            a.shapiro_wilk.len() - tested.len()
        );
    }
    md.push_str(&recognition_text(protocol, report));
    md.push_str(&super::mixed::markdown(
        &report.mixed_models,
        &report.mixed_model_failures,
    ));
    if !report.stimuli.is_empty() {
        let _ = writeln!(
            md,
            "## Stimuli\n\nAccuracy and mean answers per stimulus: `tables/stimuli.csv` ({} rows).\n",
            report.stimuli.len()
        );
    }
    let _ = writeln!(md, "## Figures\n");
    for f in figures {
        let _ = writeln!(md, "![{f}](figures/{f})\n");
    }
    md
}

/// The Markdown as HTML (pulldown-cmark, tables on), each figure inlined as a data URL so the
/// file stands alone.
fn render_html(report: &Report, markdown: &str, figure_dir: &Path) -> Result<String, ReportError> {
    use base64::Engine as _;
    use pulldown_cmark::{CowStr, Event, Options, Parser, Tag};
    let mut failure = None;
    let events = Parser::new_ext(markdown, Options::ENABLE_TABLES).map(|event| match event {
        Event::Start(Tag::Image {
            link_type,
            dest_url,
            title,
            id,
        }) => {
            let path = figure_dir.join(dest_url.trim_start_matches("figures/"));
            let url = match std::fs::read(&path) {
                Ok(bytes) => format!(
                    "data:image/png;base64,{}",
                    base64::engine::general_purpose::STANDARD.encode(bytes)
                ),
                Err(e) => {
                    failure.get_or_insert(ReportError::Write {
                        path,
                        message: e.to_string(),
                    });
                    String::new()
                }
            };
            Event::Start(Tag::Image {
                link_type,
                dest_url: CowStr::from(url),
                title,
                id,
            })
        }
        other => other,
    });
    let mut body = String::new();
    pulldown_cmark::html::push_html(&mut body, events);
    if let Some(e) = failure {
        return Err(e);
    }
    Ok(format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{} report</title>\n<style>body{{font-family:sans-serif;max-width:60em;margin:2em auto;line-height:1.4}}table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #ccc;padding:.2em .6em}}th{{background:#f4f4f4}}img{{max-width:100%}}</style></head><body>\n{body}</body></html>\n",
        report.study_id
    ))
}
