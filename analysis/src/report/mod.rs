//! `analysis report`: from a folder of session CSVs to everything the reference paper shows —
//! per media and dependent variable the within-participants ANOVA (character × emotion ×
//! method), the mixed ANOVA with media between participants, post-hoc tests for significant
//! effects, descriptives, assumption checks, confusion matrices and their heatmaps, bar charts,
//! APA sentences — as Markdown, self-contained HTML, JSON and tidy CSVs.

pub mod apa;
pub mod confusion;
pub mod plots;
pub mod trials;

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use protocols::Protocol;
use serde::Serialize;

use crate::anova::{AnovaError, EffectResult, rm_anova};
use crate::design::{CellMeans, DesignError, Excluded, Observation, WithinFactor};
use crate::normality::{CellNormality, CellOutliers, outliers_by_cell, shapiro_by_cell};
use crate::posthoc::{Pairwise, pairwise, simple_pairwise};
use confusion::ConfusionMatrix;
use trials::{Mapping, Trial, TrialsError};

/// Significance level for choosing which effects get post-hoc tests.
pub const ALPHA: f64 = 0.05;

/// The dependent variables of the reference study.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Measure {
    /// Proportion of trials whose chosen expression matched the intended one.
    Recognition,
    Intensity,
    Appeal,
}

impl Measure {
    pub const ALL: [Measure; 3] = [Measure::Recognition, Measure::Intensity, Measure::Appeal];

    pub fn name(self) -> &'static str {
        match self {
            Self::Recognition => "recognition",
            Self::Intensity => "intensity",
            Self::Appeal => "appeal",
        }
    }

    pub fn title(self) -> &'static str {
        match self {
            Self::Recognition => "Recognition",
            Self::Intensity => "Intensity",
            Self::Appeal => "Appeal",
        }
    }

    fn value(self, trial: &Trial) -> Option<f64> {
        match self {
            Self::Recognition => trial.correct,
            Self::Intensity => trial.intensity,
            Self::Appeal => trial.appeal,
        }
    }

    /// The scale's range, for chart axes.
    pub fn range(self) -> (f64, f64) {
        match self {
            Self::Recognition => (0.0, 1.0),
            _ => (1.0, 7.0),
        }
    }
}

/// M and SD over participants of their mean in one cell of a marginal table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Descriptive {
    /// Factor → level for this row.
    pub levels: BTreeMap<String, String>,
    pub n: usize,
    pub mean: f64,
    pub sd: f64,
}

/// One ANOVA with everything reported about it.
#[derive(Debug, Clone, Serialize)]
pub struct Analysis {
    pub measure: Measure,
    /// The media condition, or `all` for the mixed ANOVA.
    pub media: String,
    pub n: usize,
    pub excluded: Vec<Excluded>,
    pub effects: Vec<EffectResult>,
    /// Bonferroni comparisons for significant main effects, and simple effects for significant
    /// two-way interactions.
    pub pairwise: Vec<Pairwise>,
    pub by_method: Vec<Descriptive>,
    pub by_method_character: Vec<Descriptive>,
    pub shapiro_wilk: Vec<CellNormality>,
    pub outliers: Vec<CellOutliers>,
    /// APA-style sentences, in the paper's manner.
    pub sentences: Vec<String>,
}

/// Everything the report computed; `results.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub study_id: String,
    pub files: Vec<String>,
    pub participants: usize,
    pub practice_rows_excluded: usize,
    /// Rows of pilot sessions (participant id `pilot`), left out of every analysis.
    pub pilot_rows_excluded: usize,
    pub main_rows: usize,
    pub participants_by_media: BTreeMap<String, usize>,
    pub analyses: Vec<Analysis>,
    pub confusion: Vec<ConfusionMatrix>,
    pub conventions: BTreeMap<&'static str, &'static str>,
}

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error(transparent)]
    Trials(#[from] TrialsError),
    #[error("{context}: {source}")]
    Design {
        context: String,
        source: DesignError,
    },
    #[error("{context}: {source}")]
    Anova { context: String, source: AnovaError },
    #[error(
        "{place}: {what} `{value}` is not a level of the protocol's `{factor}` ({declared})\n  help: map it with --recode {value}=LEVEL, or pass the protocol the data were collected with (--protocol)"
    )]
    UnknownLevel {
        what: &'static str,
        value: String,
        place: String,
        factor: String,
        declared: String,
    },
    #[error(
        "{place}: {column} = {value} is outside the protocol's scale {min}–{max}\n  help: the ratings must be the scale's integers; check the file, or pass the protocol the data were collected with (--protocol)"
    )]
    OutOfScale {
        place: String,
        column: &'static str,
        value: f64,
        min: i64,
        max: i64,
    },
    #[error(
        "participant {participant} ({file}) has no trial for {missing} of the {cells} design cells (first: {first})\n  help: an incomplete session cannot enter a repeated-measures ANOVA; resume the session, or pass --allow-incomplete to exclude incomplete participants listwise (they are listed in the report)"
    )]
    Incomplete {
        participant: String,
        file: String,
        missing: usize,
        cells: usize,
        first: String,
    },
    #[error(
        "the protocol has no factor `{0}`; the report needs the character, emotion and method factors of the reference design"
    )]
    MissingFactor(&'static str),
    #[error("{path}: {message}")]
    Write { path: PathBuf, message: String },
    #[error(
        "the output folder {out} contains input file {input}; the report never writes next to its inputs\n  help: choose another --out"
    )]
    OutputOverlapsInput { out: PathBuf, input: PathBuf },
}

/// What to report and where.
#[derive(Debug, Clone)]
pub struct ReportOptions {
    pub out: PathBuf,
    pub mapping: Mapping,
    /// Also a confusion-matrix figure per character.
    pub per_character: bool,
    /// Print a progress line to stderr.
    pub progress: bool,
    /// Analyse despite participants with missing design cells (excluded listwise from each
    /// ANOVA and listed in the report) instead of refusing.
    pub allow_incomplete: bool,
}

struct Design<'p> {
    character: &'p protocols::model::Factor,
    emotion: &'p protocols::model::Factor,
    method: &'p protocols::model::Factor,
    between_name: String,
    media: Vec<String>,
    responses: Vec<String>,
    /// The (min, max) of the scale questions writing these columns, where the protocol has them.
    intensity_scale: Option<(i64, i64)>,
    appeal_scale: Option<(i64, i64)>,
}

/// The choice question scored against a factor: the one the confusion matrices show.
pub(crate) fn scored_choice(protocol: &Protocol) -> Option<&protocols::model::Question> {
    protocol
        .questions
        .iter()
        .find(|q| q.correct_factor().is_some())
}

fn names(factor: &protocols::model::Factor) -> Vec<String> {
    factor.levels.iter().map(|l| l.name.clone()).collect()
}

impl<'p> Design<'p> {
    fn of(protocol: &'p Protocol) -> Result<Self, ReportError> {
        let factor = |name: &'static str| {
            protocol
                .factor(name)
                .ok_or(ReportError::MissingFactor(name))
        };
        let emotion = factor("emotion")?;
        let responses = scored_choice(protocol)
            .map(protocols::model::Question::option_names)
            .filter(|o| !o.is_empty())
            .unwrap_or_else(|| names(emotion));
        let scale_of = |column: &str| {
            protocol.questions.iter().find_map(|q| match &q.kind {
                protocols::model::QuestionKind::Scale { min, max, .. } if q.column == column => {
                    Some((*min, *max))
                }
                _ => None,
            })
        };
        Ok(Self {
            intensity_scale: scale_of("rating_intensity"),
            appeal_scale: scale_of("rating_appeal"),
            character: factor("character")?,
            emotion,
            method: factor("method")?,
            between_name: protocol
                .between
                .as_ref()
                .map_or_else(|| "condition".to_owned(), |b| b.name.clone()),
            media: protocol
                .between
                .as_ref()
                .map(|b| b.levels.iter().map(|l| l.name.clone()).collect())
                .unwrap_or_default(),
            responses,
        })
    }

    fn within(&self) -> Vec<WithinFactor> {
        [self.character, self.emotion, self.method]
            .iter()
            .map(|f| WithinFactor {
                name: f.name.clone(),
                levels: names(f),
            })
            .collect()
    }

    /// Checks that every level in the data is declared, so no trial is silently dropped.
    fn check_levels(&self, trials: &[Trial]) -> Result<(), ReportError> {
        let check = |what: &'static str,
                     value: Option<&str>,
                     factor: &protocols::model::Factor,
                     t: &Trial|
         -> Result<(), ReportError> {
            match value {
                Some(v) if !factor.levels.iter().any(|l| l.name == v) => {
                    Err(ReportError::UnknownLevel {
                        what,
                        value: v.to_owned(),
                        place: t.place(),
                        factor: factor.name.clone(),
                        declared: names(factor).join(", "),
                    })
                }
                _ => Ok(()),
            }
        };
        for t in trials.iter().filter(|t| !t.is_practice) {
            check("target emotion", Some(&t.target), self.emotion, t)?;
            if !t.is_human {
                check("character", t.character.as_deref(), self.character, t)?;
                check("method", t.method.as_deref(), self.method, t)?;
            }
        }
        Ok(())
    }

    /// Ratings must lie on the protocol's scales (a value of 55 on a 1–7 scale is a typo, and
    /// averaging it in would move a cell mean by a whole scale point per 8 trials).
    fn check_ratings(&self, trials: &[Trial]) -> Result<(), ReportError> {
        for t in trials {
            for (column, value, scale) in [
                ("rating_intensity", t.intensity, self.intensity_scale),
                ("rating_appeal", t.appeal, self.appeal_scale),
            ] {
                if let (Some(value), Some((min, max))) = (value, scale)
                    && !(value >= min as f64 && value <= max as f64)
                {
                    return Err(ReportError::OutOfScale {
                        place: t.place(),
                        column,
                        value,
                        min,
                        max,
                    });
                }
            }
        }
        Ok(())
    }

    /// Every participant has at least one main trial in every character × emotion × method
    /// cell (a session ended early does not).
    fn check_complete(&self, main: &[&Trial]) -> Result<(), ReportError> {
        let cells: Vec<(String, String, String)> = self
            .character
            .levels
            .iter()
            .flat_map(|c| {
                self.emotion.levels.iter().flat_map(move |e| {
                    self.method
                        .levels
                        .iter()
                        .map(move |m| (c.name.clone(), e.name.clone(), m.name.clone()))
                })
            })
            .collect();
        // Participant → the (character, emotion, method) cells present, and a row to name.
        type Cells<'t> = BTreeSet<(&'t str, &'t str, &'t str)>;
        let mut by_participant: BTreeMap<&str, (Cells, &Trial)> = BTreeMap::new();
        for t in main {
            let entry = by_participant
                .entry(t.participant.as_str())
                .or_insert_with(|| (BTreeSet::new(), t));
            if let (Some(c), Some(m)) = (&t.character, &t.method) {
                entry.0.insert((c.as_str(), t.target.as_str(), m.as_str()));
            }
        }
        for (participant, (present, first_row)) in by_participant {
            let missing: Vec<&(String, String, String)> = cells
                .iter()
                .filter(|(c, e, m)| !present.contains(&(c.as_str(), e.as_str(), m.as_str())))
                .collect();
            if let Some((c, e, m)) = missing.first() {
                return Err(ReportError::Incomplete {
                    participant: participant.to_owned(),
                    file: first_row.file.display().to_string(),
                    missing: missing.len(),
                    cells: cells.len(),
                    first: format!(
                        "{}={c}, {}={e}, {}={m}",
                        self.character.name, self.emotion.name, self.method.name
                    ),
                });
            }
        }
        Ok(())
    }
}

fn index_of(factor: &protocols::model::Factor, level: &str) -> Option<usize> {
    factor.levels.iter().position(|l| l.name == level)
}

fn observations(
    design: &Design,
    trials: &[&Trial],
    measure: Measure,
    with_group: bool,
) -> Vec<Observation> {
    trials
        .iter()
        .filter(|t| !t.is_human)
        .filter_map(|t| {
            let levels = vec![
                index_of(design.character, t.character.as_deref()?)?,
                index_of(design.emotion, &t.target)?,
                index_of(design.method, t.method.as_deref()?)?,
            ];
            Some(Observation {
                subject: t.participant.clone(),
                group: with_group.then(|| t.condition.clone()),
                levels,
                value: measure.value(t)?,
            })
        })
        .collect()
}

fn descriptives(data: &CellMeans, keep: &[usize]) -> Vec<Descriptive> {
    let marginal = data.marginal(keep);
    let n = marginal.nrows();
    (0..marginal.ncols())
        .map(|combo| {
            let column = marginal.column(combo);
            let mean = column.mean();
            let sd = (column.iter().map(|x| (x - mean).powi(2)).sum::<f64>()
                / (n.saturating_sub(1)) as f64)
                .sqrt();
            let mut rest = combo;
            let mut levels = BTreeMap::new();
            for &f in keep.iter().rev() {
                let count = data.factors[f].levels.len();
                levels.insert(
                    data.factors[f].name.clone(),
                    data.factors[f].levels[rest % count].clone(),
                );
                rest /= count;
            }
            Descriptive {
                levels,
                n,
                mean,
                sd,
            }
        })
        .collect()
}

fn analyse(
    design: &Design,
    trials: &[&Trial],
    measure: Measure,
    media: Option<&str>,
) -> Result<Analysis, ReportError> {
    let context = format!(
        "{} ANOVA, {}",
        measure.name(),
        media.unwrap_or("mixed (media between participants)")
    );
    let obs = observations(design, trials, measure, media.is_none());
    let between = media
        .is_none()
        .then_some((design.between_name.as_str(), design.media.as_slice()));
    let (data, excluded) =
        CellMeans::from_observations(design.within(), between, &obs).map_err(|source| {
            ReportError::Design {
                context: context.clone(),
                source,
            }
        })?;
    let effects = rm_anova(&data).map_err(|source| ReportError::Anova {
        context: context.clone(),
        source,
    })?;
    let significant = |name: &str| {
        effects
            .iter()
            .find(|e| e.effect == name)
            .is_some_and(|e| apa::reported_p(e) < ALPHA)
    };
    let mut comparisons = Vec::new();
    for (index, factor) in data.factors.iter().enumerate() {
        if significant(&factor.name) {
            comparisons.extend(pairwise(&data, index));
        }
    }
    // Simple effects for significant two-way interactions: each factor within the other.
    for a in 0..data.factors.len() {
        for b in a + 1..data.factors.len() {
            if significant(&format!(
                "{}:{}",
                data.factors[a].name, data.factors[b].name
            )) {
                comparisons.extend(simple_pairwise(&data, a, b));
                comparisons.extend(simple_pairwise(&data, b, a));
            }
        }
    }
    let sentences = apa::sentences(&effects, &comparisons, &data, design.method, measure);
    Ok(Analysis {
        measure,
        media: media.unwrap_or("all").to_owned(),
        n: data.subjects.len(),
        excluded,
        by_method: descriptives(&data, &[2]),
        by_method_character: descriptives(&data, &[2, 0]),
        shapiro_wilk: shapiro_by_cell(&data),
        outliers: outliers_by_cell(&data),
        effects,
        pairwise: comparisons,
        sentences,
    })
}

/// Computes the whole report from trials (no files written).
pub fn compute(
    protocol: &Protocol,
    files: &[PathBuf],
    trials: &[Trial],
    options: &ReportOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<Report, ReportError> {
    let per_character = options.per_character;
    let design = Design::of(protocol)?;
    design.check_levels(trials)?;
    design.check_ratings(trials)?;
    let is_pilot = |t: &Trial| t.participant == protocols::record::PILOT_PARTICIPANT_ID;
    let pilot_rows = trials.iter().filter(|t| is_pilot(t)).count();
    let main: Vec<&Trial> = trials
        .iter()
        .filter(|t| !t.is_practice && !is_pilot(t))
        .collect();
    if !options.allow_incomplete {
        design.check_complete(&main)?;
    }
    let mut media = design.media.clone();
    for t in &main {
        if !media.contains(&t.condition) {
            media.push(t.condition.clone());
        }
    }
    let mut analyses = Vec::new();
    let mut participants_by_media = BTreeMap::new();
    for m in &media {
        let subset: Vec<&Trial> = main.iter().copied().filter(|t| &t.condition == m).collect();
        let mut ids: Vec<&str> = subset.iter().map(|t| t.participant.as_str()).collect();
        ids.sort_unstable();
        ids.dedup();
        participants_by_media.insert(m.clone(), ids.len());
        if ids.is_empty() {
            continue;
        }
        for measure in Measure::ALL {
            progress(&format!("{} ANOVA, {m}", measure.name()));
            analyses.push(analyse(&design, &subset, measure, Some(m))?);
        }
    }
    if participants_by_media.values().filter(|&&n| n > 0).count() > 1 {
        for measure in Measure::ALL {
            progress(&format!("{} mixed ANOVA", measure.name()));
            analyses.push(analyse(&design, &main, measure, None)?);
        }
    }
    progress("confusion matrices");
    let targets = names(design.emotion);
    let mut matrices = Vec::new();
    for m in &media {
        let in_media = |t: &&&Trial| &t.condition == m;
        let human: Vec<&Trial> = main
            .iter()
            .filter(in_media)
            .filter(|t| t.is_human)
            .copied()
            .collect();
        matrices.push(ConfusionMatrix::of(
            m,
            "human",
            "Human",
            None,
            &human,
            &targets,
            &design.responses,
        ));
        for method in &design.method.levels {
            let rows: Vec<&Trial> = main
                .iter()
                .filter(in_media)
                .filter(|t| !t.is_human && t.method.as_deref() == Some(&method.name))
                .copied()
                .collect();
            matrices.push(ConfusionMatrix::of(
                m,
                &method.name,
                &method.label,
                None,
                &rows,
                &targets,
                &design.responses,
            ));
            if per_character {
                for character in &design.character.levels {
                    let rows: Vec<&Trial> = rows
                        .iter()
                        .copied()
                        .filter(|t| t.character.as_deref() == Some(&character.name))
                        .collect();
                    matrices.push(ConfusionMatrix::of(
                        m,
                        &method.name,
                        &method.label,
                        Some(&character.name),
                        &rows,
                        &targets,
                        &design.responses,
                    ));
                }
            }
        }
    }
    let mut participants: Vec<&str> = main.iter().map(|t| t.participant.as_str()).collect();
    participants.sort_unstable();
    participants.dedup();
    Ok(Report {
        study_id: protocol.study.id.clone(),
        files: files.iter().map(|f| f.display().to_string()).collect(),
        participants: participants.len(),
        practice_rows_excluded: trials.len() - pilot_rows - main.len(),
        pilot_rows_excluded: pilot_rows,
        main_rows: main.len(),
        participants_by_media,
        analyses,
        confusion: matrices,
        conventions: crate::conventions(),
    })
}

/// Reads the inputs, computes the report and writes every file into `options.out`.
pub fn run(
    protocol: &Protocol,
    inputs: &[PathBuf],
    options: &ReportOptions,
) -> Result<Report, ReportError> {
    let files = trials::find_trial_files(inputs)?;
    let out = &options.out;
    let out_abs = std::path::absolute(out).unwrap_or_else(|_| out.clone());
    for file in &files {
        let file_abs = std::path::absolute(file).unwrap_or_else(|_| file.clone());
        if file_abs.starts_with(&out_abs) {
            return Err(ReportError::OutputOverlapsInput {
                out: out.clone(),
                input: file.clone(),
            });
        }
    }
    let bar = options.progress.then(|| {
        let bar = indicatif::ProgressBar::new_spinner();
        bar.set_style(
            indicatif::ProgressStyle::with_template("{spinner} {elapsed_precise} {msg}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
        );
        bar
    });
    let mut progress = |message: &str| {
        if let Some(bar) = &bar {
            bar.set_message(message.to_owned());
            bar.tick();
        }
    };
    progress(&format!("reading {} file(s)", files.len()));
    let trials = trials::read_trials(&files, &options.mapping)?;
    let report = compute(protocol, &files, &trials, options, &mut progress)?;
    progress("writing tables, figures and the report");
    write_outputs(protocol, &report, out)?;
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    Ok(report)
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    // Write to a temporary name and rename, so an interrupted report leaves no half file.
    let temporary = path.with_extension(format!(
        "{}.partial",
        path.extension().and_then(|e| e.to_str()).unwrap_or("tmp")
    ));
    let fail = |e: std::io::Error| ReportError::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    std::fs::write(&temporary, bytes).map_err(fail)?;
    std::fs::rename(&temporary, path).map_err(fail)
}

fn csv_text(header: &[&str], rows: impl Iterator<Item = Vec<String>>) -> String {
    let mut writer = csv::Writer::from_writer(Vec::new());
    let _ = writer.write_record(header);
    for row in rows {
        let _ = writer.write_record(&row);
    }
    String::from_utf8(writer.into_inner().unwrap_or_default()).unwrap_or_default()
}

fn number(x: f64) -> String {
    if x.is_finite() {
        format!("{x}")
    } else {
        "n/a".into()
    }
}

fn write_outputs(protocol: &Protocol, report: &Report, out: &Path) -> Result<(), ReportError> {
    let mkdir = |p: &Path| {
        std::fs::create_dir_all(p).map_err(|e| ReportError::Write {
            path: p.to_path_buf(),
            message: e.to_string(),
        })
    };
    let tables = out.join("tables");
    let figures = out.join("figures");
    mkdir(&tables)?;
    mkdir(&figures)?;
    let json = serde_json::to_string_pretty(report).map_err(|e| ReportError::Write {
        path: out.join("results.json"),
        message: e.to_string(),
    })?;
    write_file(&out.join("results.json"), json.as_bytes())?;

    for a in &report.analyses {
        let stem = format!("{}_{}", a.media, a.measure.name());
        let effects = a.effects.iter().map(|e| {
            let gg = e.corrected.as_ref().map(|c| &c.gg);
            vec![
                e.effect.clone(),
                e.df1.to_string(),
                e.df2.to_string(),
                number(e.ss_effect),
                number(e.ss_error),
                number(e.f),
                number(e.p),
                number(e.partial_eta_sq),
                number(e.generalized_eta_sq),
                e.mauchly.as_ref().map_or("n/a".into(), |m| number(m.w)),
                e.mauchly.as_ref().map_or("n/a".into(), |m| number(m.p)),
                e.epsilon.as_ref().map_or("n/a".into(), |x| number(x.gg)),
                e.epsilon.as_ref().map_or("n/a".into(), |x| number(x.hf)),
                gg.map_or("n/a".into(), |g| number(g.df1)),
                gg.map_or("n/a".into(), |g| number(g.df2)),
                gg.map_or("n/a".into(), |g| number(g.p)),
                e.gg_applied.to_string(),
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
        ];
        write_file(
            &tables.join(format!("anova_{stem}.csv")),
            csv_text(&header, effects).as_bytes(),
        )?;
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
                number(p.mean_diff),
                number(p.se),
                number(p.t),
                p.df.to_string(),
                number(p.p_unc),
                number(p.p_bonf),
                number(p.p_holm),
                number(p.ci_low),
                number(p.ci_high),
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
        write_file(
            &tables.join(format!("pairwise_{stem}.csv")),
            csv_text(&header, pairs).as_bytes(),
        )?;
        let desc = a.by_method.iter().chain(&a.by_method_character).map(|d| {
            vec![
                d.levels.get("method").cloned().unwrap_or_default(),
                d.levels
                    .get("character")
                    .cloned()
                    .unwrap_or_else(|| "all".into()),
                d.n.to_string(),
                number(d.mean),
                number(d.sd),
            ]
        });
        write_file(
            &tables.join(format!("descriptives_{stem}.csv")),
            csv_text(&["method", "character", "n", "mean", "sd"], desc).as_bytes(),
        )?;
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
                s.w.map_or("n/a".into(), number),
                s.p.map_or("n/a".into(), number),
                s.note.clone().unwrap_or_else(|| "n/a".into()),
            ]
        });
        write_file(
            &tables.join(format!("shapiro_{stem}.csv")),
            csv_text(&["cell", "n", "W", "p", "note"], sw).as_bytes(),
        )?;
    }
    for m in &report.confusion {
        let mut header = vec!["target_emotion".to_owned()];
        header.extend(m.columns.iter().cloned());
        header.push("n".into());
        let header: Vec<&str> = header.iter().map(String::as_str).collect();
        let rows = m.rows.iter().enumerate().map(|(i, target)| {
            let mut row = vec![target.clone()];
            row.extend(m.percent[i].iter().map(|p| number(*p)));
            row.push(m.counts[i].iter().sum::<u64>().to_string());
            row
        });
        write_file(
            &tables.join(format!("{}.csv", m.file_stem())),
            csv_text(&header, rows).as_bytes(),
        )?;
    }
    let figure_files = plots::write_figures(protocol, report, &figures)?;
    let markdown = render_markdown(protocol, report, &figure_files);
    write_file(&out.join("report.md"), markdown.as_bytes())?;
    let html = render_html(report, &markdown, &figures, &figure_files)?;
    write_file(&out.join("report.html"), html.as_bytes())?;
    Ok(())
}

fn render_markdown(protocol: &Protocol, report: &Report, figures: &[String]) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# {} — results report\n", protocol.study.title);
    let _ = writeln!(
        md,
        "Study `{}` v{}, protocol SHA-256 `{}`.\n",
        protocol.study.id, protocol.study.version, protocol.sha256
    );
    let media: Vec<String> = report
        .participants_by_media
        .iter()
        .map(|(m, n)| format!("{m}: {n}"))
        .collect();
    let _ = writeln!(
        md,
        "{} participants ({}), {} main trials from {} file(s); {} practice rows excluded{}.\n",
        report.participants,
        media.join(", "),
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
    for a in &report.analyses {
        let title = if a.media == "all" {
            format!(
                "{} — mixed ANOVA (media between participants)",
                a.measure.title()
            )
        } else {
            format!("{} — {}", a.measure.title(), a.media)
        };
        let _ = writeln!(md, "## {title}\n");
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
        let _ = writeln!(md, "| method | M | SD |\n|---|---|---|");
        let stat = |x: f64| {
            if a.measure == Measure::Recognition {
                apa::bounded(x, 3)
            } else {
                apa::decimal(x, 2)
            }
        };
        for d in &a.by_method {
            let _ = writeln!(
                md,
                "| {} | {} | {} |",
                d.levels["method"],
                stat(d.mean),
                stat(d.sd)
            );
        }
        let _ = writeln!(md, "\n| method × character | M | SD |\n|---|---|---|");
        for d in &a.by_method_character {
            let _ = writeln!(
                md,
                "| {} × {} | {} | {} |",
                d.levels["method"],
                d.levels["character"],
                stat(d.mean),
                stat(d.sd)
            );
        }
        let _ = writeln!(
            md,
            "\n| effect | df | F | p | ηp² | ηG² | Mauchly W (p) | ε GG |\n|---|---|---|---|---|---|---|---|"
        );
        for e in &a.effects {
            let mauchly = match (&e.mauchly, &e.mauchly_note) {
                (Some(m), _) => format!("{} ({})", apa::bounded(m.w, 3), apa::p_cell(m.p)),
                (None, Some(_)) => "undefined".into(),
                _ => "—".into(),
            };
            let _ = writeln!(
                md,
                "| {}{} | {} | {} | {} | {} | {} | {} | {} |",
                e.effect,
                if e.gg_applied { "*" } else { "" },
                apa::df_text(e),
                apa::decimal(e.f, 3),
                apa::p_cell(apa::reported_p(e)),
                apa::bounded(e.partial_eta_sq, 3),
                apa::bounded(e.generalized_eta_sq, 3),
                mauchly,
                e.epsilon
                    .as_ref()
                    .map_or("—".into(), |x| apa::bounded(x.gg, 3))
            );
        }
        let _ = writeln!(
            md,
            "\n\\* Greenhouse-Geisser corrected (sphericity violated, or untestable because the covariance is singular).\n"
        );
        for s in &a.sentences {
            let _ = writeln!(md, "{s}");
        }
        let tested: Vec<&CellNormality> = a.shapiro_wilk.iter().filter(|s| s.p.is_some()).collect();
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
    let _ = writeln!(md, "## Figures\n");
    for f in figures {
        let _ = writeln!(md, "![{f}](figures/{f})\n");
    }
    md
}

fn render_html(
    report: &Report,
    markdown: &str,
    figure_dir: &Path,
    figures: &[String],
) -> Result<String, ReportError> {
    use base64::Engine as _;
    let mut body = String::new();
    let mut in_table = false;
    for line in markdown.lines() {
        let escaped = line
            .replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;");
        if let Some(rest) = line.strip_prefix("![") {
            let name = rest.split(']').next().unwrap_or_default();
            let bytes = std::fs::read(figure_dir.join(name)).map_err(|e| ReportError::Write {
                path: figure_dir.join(name),
                message: e.to_string(),
            })?;
            let data = base64::engine::general_purpose::STANDARD.encode(bytes);
            let _ = writeln!(
                body,
                "<figure><img alt=\"{name}\" src=\"data:image/png;base64,{data}\"><figcaption>{name}</figcaption></figure>"
            );
            continue;
        }
        if line.starts_with('|') {
            if line.starts_with("|---") {
                continue;
            }
            if !in_table {
                body.push_str("<table>\n");
                in_table = true;
            }
            let cells: Vec<&str> = escaped
                .trim_matches('|')
                .split('|')
                .map(str::trim)
                .collect();
            let _ = writeln!(
                body,
                "<tr>{}</tr>",
                cells
                    .iter()
                    .map(|c| format!("<td>{c}</td>"))
                    .collect::<String>()
            );
            continue;
        }
        if in_table {
            body.push_str("</table>\n");
            in_table = false;
        }
        if let Some(h) = escaped.strip_prefix("## ") {
            let _ = writeln!(body, "<h2>{h}</h2>");
        } else if let Some(h) = escaped.strip_prefix("# ") {
            let _ = writeln!(body, "<h1>{h}</h1>");
        } else if !escaped.trim().is_empty() {
            let _ = writeln!(body, "<p>{}</p>", escaped.replace("\\*", "*"));
        }
    }
    let _ = figures;
    Ok(format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{} report</title>\n<style>body{{font-family:sans-serif;max-width:60em;margin:2em auto;line-height:1.4}}table{{border-collapse:collapse;margin:1em 0}}td{{border:1px solid #ccc;padding:.2em .6em}}tr:first-child td{{font-weight:bold;background:#f4f4f4}}img{{max-width:100%}}</style></head><body>\n{body}</body></html>\n",
        report.study_id
    ))
}
