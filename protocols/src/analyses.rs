//! What the study report analyses, as data: the `[[analyses]]` and `[[confusions]]` tables
//! (format 2), or the defaults derived from the design when a protocol declares none.
//!
//! An *analysis* is one repeated-measures design: the main-phase stimulus sets whose trials
//! enter, the within factors (every set must cross each one), the measures (question ids: a
//! scale or slider is its mean answer, a choice with `correct_factor` its proportion correct),
//! how the between factor enters (one ANOVA per level, the mixed ANOVA, both, or none), the
//! sphericity rule, the post-hoc adjustment, the marginal tables and the bar chart's layout.
//! A *confusion* is the matrix figure of one scored choice: panels down by the levels of
//! `rows` (trials of a set without that factor get a panel of their own), across by the
//! between levels, and optionally one more figure per level of `per`.
//!
//! Defaults (written into the report, so a reader sees what ran): the main sets crossing the
//! most factors, those factors as within factors in the protocol's order, every measure, the
//! between factor both ways when there is one, Mauchly then Greenhouse-Geisser (SPSS),
//! Bonferroni, each within factor's marginal means, bars of the last factor grouped by the
//! first; one confusion figure per scored choice with a panel per main set.

use serde::Serialize;
use toml::Spanned;

use crate::format::{RawAnalysis, RawConfusion, RawExclusions, Str};
use crate::load::Validator;
use crate::model::{Protocol, QuestionKind};

/// How the between factor enters an analysis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BetweenUse {
    /// No between factor (the protocol has none, or the analysis pools everyone).
    None,
    /// One within-participants ANOVA per between level.
    Separate,
    /// The mixed ANOVA, the between factor as a factor.
    Mixed,
    /// Both.
    Both,
}

impl BetweenUse {
    pub fn separate(self) -> bool {
        matches!(self, Self::Separate | Self::Both)
    }
    pub fn mixed(self) -> bool {
        matches!(self, Self::Mixed | Self::Both)
    }
}

/// Which sphericity correction the reported test uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Sphericity {
    /// Greenhouse-Geisser where Mauchly's test rejects sphericity (p < .05) or cannot be
    /// computed; uncorrected otherwise (SPSS's usual reading).
    MauchlyThenGg,
    /// Greenhouse-Geisser for every effect with more than one df.
    Gg,
    /// Huynh-Feldt for every effect with more than one df.
    Hf,
}

/// The adjustment of post-hoc p-values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Adjust {
    Bonferroni,
    Holm,
}

impl Adjust {
    pub fn name(self) -> &'static str {
        match self {
            Self::Bonferroni => "Bonferroni",
            Self::Holm => "Holm",
        }
    }
}

/// When the nonparametric tests (Friedman per within factor, Wilcoxon signed-rank pairs) run
/// beside the ANOVA of a within-participants analysis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Nonparametric {
    Never,
    Always,
    /// When more than this share of the cells has Shapiro-Wilk p < .05.
    WhenNotNormal {
        max_share: f64,
    },
}

/// Bars of one within factor, grouped by another (or one group).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Bars {
    pub groups: Option<String>,
    pub bars: String,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AnalysisSpec {
    pub id: String,
    pub sets: Vec<String>,
    pub within: Vec<String>,
    /// Question ids.
    pub measures: Vec<String>,
    pub between: BetweenUse,
    pub sphericity: Sphericity,
    pub adjust: Adjust,
    /// Marginal tables: each a list of within factors.
    pub descriptives: Vec<Vec<String>>,
    pub bars: Bars,
    pub nonparametric: Nonparametric,
    /// Trial-level mixed models fitted beside the ANOVAs.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub mixed_models: Vec<MixedModelSpec>,
}

/// The column of a mixed model's trial table that holds the participant.
pub const MIXED_PARTICIPANT: &str = "participant";
/// The column of a mixed model's trial table that holds the stimulus (the item).
pub const MIXED_STIMULUS: &str = "stimulus";

/// A trial-level mixed model of an analysis (`mixed_models = ["…"]`): fitted on every main
/// trial of the analysis's sets (after the exclusions), one row per trial; the response is a
/// question: a choice scored against a factor as its 0/1 correctness (a binomial GLMM), a
/// scale or slider as its answer (a linear mixed model by REML).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MixedModelSpec {
    pub formula: String,
    /// The question id of the response.
    pub response: String,
    pub binomial: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConfusionSpec {
    /// A choice question with `correct_factor`.
    pub question: String,
    /// Panels down the figure by this factor's levels.
    pub rows: Option<String>,
    /// Panels across the figure by this factor's levels (one figure per between level);
    /// default: across by the between levels.
    pub columns: Option<String>,
    /// One more figure per level of this factor.
    pub per: Option<String>,
}

/// Participants who failed the attention checks: their accuracy on the check sets (trials
/// with a known answer) below the threshold.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AttentionRule {
    pub sets: Vec<String>,
    /// A choice with `correct_factor`.
    pub question: String,
    pub min_accuracy: f64,
}

/// Trials answered faster than `min_s` or slower than `max_s` (the first answer, from the
/// onset) are left out; a participant with more than `max_share_outside` of their answered
/// trials outside is excluded.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ResponseTimeRule {
    pub min_s: f64,
    pub max_s: f64,
    pub max_share_outside: f64,
}

/// `[exclusions]`: which participants and trials the report leaves out. Applied in this order
/// and listed with every reason that applies; `analysis report --no-exclusions` shows the data
/// without them.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct Exclusions {
    pub attention: Option<AttentionRule>,
    pub response_time: Option<ResponseTimeRule>,
    /// A participant who answered fewer than this share of the main trials (every required
    /// question answered) is excluded.
    pub min_answered_share: Option<f64>,
    /// A participant who gave one point of a scale question on more than this share of the
    /// trials they answered it on is excluded.
    pub straight_lining_max_share: Option<f64>,
}

impl Exclusions {
    pub fn is_empty(&self) -> bool {
        self == &Self::default()
    }
}

/// Everything `analysis report` runs.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct ReportPlan {
    pub analyses: Vec<AnalysisSpec>,
    pub confusions: Vec<ConfusionSpec>,
    pub exclusions: Exclusions,
    /// Whether the protocol declared `[[analyses]]` (otherwise they are the defaults).
    pub declared: bool,
}

/// The questions that are measures: scales, sliders and choices scored against a factor.
fn is_measure(kind: &QuestionKind) -> bool {
    match kind {
        QuestionKind::Scale { .. } | QuestionKind::Slider { .. } => true,
        QuestionKind::Choice { correct_factor, .. } => correct_factor.is_some(),
    }
}

impl Validator<'_> {
    pub(crate) fn report_plan(
        &mut self,
        analyses: Option<&Spanned<Vec<Spanned<RawAnalysis>>>>,
        confusions: Option<&Spanned<Vec<Spanned<RawConfusion>>>>,
        exclusions: Option<&Spanned<RawExclusions>>,
        protocol: &Protocol,
    ) -> Option<ReportPlan> {
        self.needs_format_2_at(analyses.map(Spanned::span), "[[analyses]]");
        self.needs_format_2_at(confusions.map(Spanned::span), "[[confusions]]");
        self.needs_format_2_at(exclusions.map(Spanned::span), "[exclusions]");
        let errors_before = self.diagnostics.len();
        let mut plan = ReportPlan {
            declared: analyses.is_some(),
            ..ReportPlan::default()
        };
        match analyses {
            Some(raw) => {
                if raw.get_ref().is_empty() {
                    self.error(
                        raw.span(),
                        "`analyses` is an empty list",
                        Some("declare at least one [[analyses]] table, or leave the key out for the default analysis".to_owned()),
                    );
                }
                for (index, a) in raw.get_ref().iter().enumerate() {
                    if let Some(spec) = self.analysis(a, index, raw.get_ref().len(), protocol) {
                        if let Some(first) = plan.analyses.iter().find(|x| x.id == spec.id) {
                            let span = a.get_ref().id.as_ref().map_or(a.span(), Spanned::span);
                            self.error(
                                span,
                                format!("two analyses have the id `{}`", first.id),
                                Some("give each [[analyses]] table its own `id` (it names the tables and figures)".to_owned()),
                            );
                            continue;
                        }
                        plan.analyses.push(spec);
                    }
                }
            }
            None => plan.analyses.extend(default_analysis(protocol)),
        }
        match confusions {
            Some(raw) => {
                for c in raw.get_ref() {
                    if let Some(spec) = self.confusion(c, protocol) {
                        plan.confusions.push(spec);
                    }
                }
            }
            None => plan.confusions = default_confusions(protocol),
        }
        if let Some(raw) = exclusions {
            plan.exclusions = self.exclusions(raw.get_ref(), protocol);
        }
        (self.diagnostics.len() == errors_before).then_some(plan)
    }

    /// The choice with `correct_factor` a table names, or the protocol's only one.
    fn scored_question(
        &mut self,
        given: Option<&Str>,
        table: std::ops::Range<usize>,
        protocol: &Protocol,
        what: &str,
    ) -> Option<String> {
        let scored: Vec<&str> = protocol
            .questions
            .iter()
            .filter(|q| q.correct_factor().is_some())
            .map(|q| q.id.as_str())
            .collect();
        match given {
            Some(id) if scored.contains(&id.get_ref().as_str()) => Some(id.get_ref().clone()),
            Some(id) => {
                self.undeclared(id, "scored choice question", "[[questions]]", &scored);
                None
            }
            None if scored.len() == 1 => Some(scored[0].to_owned()),
            None => {
                self.error(
                    table,
                    format!(
                        "{what} needs `question` (the protocol has {} scored choices)",
                        scored.len()
                    ),
                    Some("name a choice question with a `correct_factor`".to_owned()),
                );
                None
            }
        }
    }

    /// A share in [0, 1].
    fn share(&mut self, value: &Spanned<f64>, what: &str) -> f64 {
        let x = *value.get_ref();
        if !(0.0..=1.0).contains(&x) {
            self.error(
                value.span(),
                format!("{what} = {x} is not a share between 0 and 1"),
                Some("write a proportion, e.g. 0.75 for 75 %".to_owned()),
            );
        }
        x
    }

    fn exclusions(&mut self, raw: &RawExclusions, protocol: &Protocol) -> Exclusions {
        let mut out = Exclusions::default();
        if let Some(a) = &raw.attention {
            let a_span = a.span();
            let a = a.get_ref();
            let main: Vec<&str> = protocol.main.sets.iter().map(String::as_str).collect();
            let question = self.scored_question(
                a.question.as_ref(),
                a_span.clone(),
                protocol,
                "the attention check",
            );
            let target = question
                .as_deref()
                .and_then(|q| protocol.question(q))
                .and_then(|q| q.correct_factor())
                .map(str::to_owned);
            for set in a.sets.get_ref() {
                match protocol.stimulus_set(set.get_ref()) {
                    Some(s) if main.contains(&s.id.as_str()) => {
                        if let Some(t) = &target
                            && !s.cross.contains(t)
                            && !s.fixed.contains_key(t)
                        {
                            self.error(
                                set.span(),
                                format!("check set `{}` has no level of `{t}`, so its answers are not known", s.id),
                                Some(format!("a check set crosses or fixes `{t}`, the factor the question is scored against")),
                            );
                        }
                    }
                    _ => self.undeclared(set, "stimulus set", "[main] sets", &main),
                }
            }
            if a.sets.get_ref().is_empty() {
                self.error(
                    a.sets.span(),
                    "the attention check names no set",
                    Some("list the stimulus sets whose answers are known".to_owned()),
                );
            }
            let min_accuracy = self.share(&a.min_accuracy, "min_accuracy");
            if let Some(question) = question {
                out.attention = Some(AttentionRule {
                    sets: a
                        .sets
                        .get_ref()
                        .iter()
                        .map(|s| s.get_ref().clone())
                        .collect(),
                    question,
                    min_accuracy,
                });
            }
        }
        if let Some(rt) = &raw.response_time {
            let span = rt.span();
            let rt = rt.get_ref();
            let min_s = rt.min_s.as_ref().map_or(0.0, |v| *v.get_ref());
            let max_s = rt.max_s.as_ref().map_or(f64::INFINITY, |v| *v.get_ref());
            if !(min_s >= 0.0 && min_s < max_s) {
                self.error(
                    span,
                    format!("response_time bounds {min_s}–{max_s} s are not an interval"),
                    Some("give 0 ≤ min_s < max_s, in seconds from the onset".to_owned()),
                );
            }
            let max_share_outside = match &rt.max_share_outside {
                Some(v) => self.share(v, "max_share_outside"),
                None => 1.0,
            };
            out.response_time = Some(ResponseTimeRule {
                min_s,
                max_s,
                max_share_outside,
            });
        }
        if let Some(v) = &raw.min_answered_share {
            out.min_answered_share = Some(self.share(v, "min_answered_share"));
        }
        if let Some(v) = &raw.straight_lining {
            let share = self.share(&v.get_ref().max_share, "straight_lining.max_share");
            if !protocol
                .questions
                .iter()
                .any(|q| matches!(q.kind, QuestionKind::Scale { .. }))
            {
                self.error(
                    v.span(),
                    "a straight-lining rule but the protocol has no scale question",
                    Some("remove the rule, or add a scale".to_owned()),
                );
            }
            out.straight_lining_max_share = Some(share);
        }
        out
    }

    fn analysis(
        &mut self,
        raw: &Spanned<RawAnalysis>,
        index: usize,
        count: usize,
        protocol: &Protocol,
    ) -> Option<AnalysisSpec> {
        let table = raw.span();
        let raw = raw.get_ref();
        let errors_before = self.diagnostics.len();
        let context = format!("[[analyses]] #{}", index + 1);
        let main_sets: Vec<&str> = protocol.main.sets.iter().map(String::as_str).collect();
        let sets: Vec<String> = match &raw.sets {
            Some(list) => {
                for set in list.get_ref() {
                    if !main_sets.contains(&set.get_ref().as_str()) {
                        self.undeclared(set, "stimulus set", "[main] sets", &main_sets);
                    }
                }
                list.get_ref().iter().map(|s| s.get_ref().clone()).collect()
            }
            None => Vec::new(),
        };
        let within: Vec<String> = match &raw.within {
            Some(list) => {
                let names: Vec<&str> = protocol.factors.iter().map(|f| f.name.as_str()).collect();
                let mut out = Vec::new();
                for factor in list.get_ref() {
                    if !names.contains(&factor.get_ref().as_str()) {
                        self.undeclared(factor, "factor", "[[factors]]", &names);
                    } else if out.contains(factor.get_ref()) {
                        self.error(
                            factor.span(),
                            format!("factor `{}` is listed twice", factor.get_ref()),
                            None,
                        );
                    } else {
                        out.push(factor.get_ref().clone());
                    }
                }
                if out.is_empty() && self.diagnostics.len() == errors_before {
                    self.error(
                        list.span(),
                        format!("{context}: `within` is empty"),
                        Some("list at least one within-participants factor".to_owned()),
                    );
                }
                out
            }
            None => crossed_by_all(protocol, &sets),
        };
        if self.diagnostics.len() != errors_before {
            return None;
        }
        // The sets: as given, or every main set crossing all the within factors.
        let sets = if sets.is_empty() {
            main_sets_crossing(protocol, &within)
        } else {
            sets
        };
        if sets.is_empty() {
            let span = raw
                .within
                .as_ref()
                .map_or_else(|| table.clone(), Spanned::span);
            self.error(
                span,
                format!(
                    "{context}: no main-phase stimulus set crosses every one of {}",
                    within.join(", ")
                ),
                Some("an analysis needs trials in every cell of its within factors; name sets that `cross` them all".to_owned()),
            );
            return None;
        }
        let crossed = crossed_by_all(protocol, &sets);
        let uncrossed: Vec<&String> = within.iter().filter(|f| !crossed.contains(f)).collect();
        if let Some(first) = uncrossed.first() {
            let span = raw
                .within
                .as_ref()
                .and_then(|w| w.get_ref().iter().find(|f| f.get_ref() == *first))
                .map_or_else(|| table.clone(), Spanned::span);
            let names: Vec<String> = uncrossed.iter().map(|f| format!("`{f}`")).collect();
            self.error(
                span,
                format!(
                    "{context}: {} {} not crossed by every set of the analysis ({})",
                    if names.len() == 1 { "factor" } else { "factors" },
                    names.join(", ") + if names.len() == 1 { " is" } else { " are" },
                    sets.join(", ")
                ),
                Some("a within factor must vary inside each set (`cross`, not `fixed`); drop the factor or the set".to_owned()),
            );
        }
        let measures = match &raw.measures {
            Some(list) => {
                let ids: Vec<&str> = protocol.questions.iter().map(|q| q.id.as_str()).collect();
                let mut out = Vec::new();
                for id in list.get_ref() {
                    match protocol.question(id.get_ref()) {
                        None => self.undeclared(id, "question", "[[questions]]", &ids),
                        Some(q) if !is_measure(&q.kind) => self.error(
                            id.span(),
                            format!("question `{}` is a choice without `correct_factor`, so it has no accuracy to analyse", q.id),
                            Some("give the question a `correct_factor`, or leave it out of `measures`".to_owned()),
                        ),
                        Some(q) if out.contains(&q.id) => self.error(
                            id.span(),
                            format!("question `{}` is listed twice", q.id),
                            None,
                        ),
                        Some(q) => out.push(q.id.clone()),
                    }
                }
                out
            }
            None => default_measures(protocol),
        };
        if measures.is_empty() && self.diagnostics.len() == errors_before {
            let span = raw
                .measures
                .as_ref()
                .map_or_else(|| table.clone(), Spanned::span);
            self.error(
                span,
                format!(
                    "{context} has no measure: the protocol has no scale, slider or scored choice"
                ),
                Some("add a question to analyse, or give a choice a `correct_factor`".to_owned()),
            );
        }
        let between = match &raw.between {
            None => default_between(protocol),
            Some(value) => {
                let chosen = match value.get_ref().as_str() {
                    "none" => Some(BetweenUse::None),
                    "separate" => Some(BetweenUse::Separate),
                    "mixed" => Some(BetweenUse::Mixed),
                    "both" => Some(BetweenUse::Both),
                    _ => {
                        self.error(
                            value.span(),
                            format!("unknown between `{}`", value.get_ref()),
                            Some(
                                "use `separate` (one ANOVA per level), `mixed`, `both` or `none`"
                                    .to_owned(),
                            ),
                        );
                        None
                    }
                };
                if let Some(b) = chosen
                    && b != BetweenUse::None
                    && protocol.between.is_none()
                {
                    self.error(
                        value.span(),
                        format!(
                            "between = \"{}\" but the protocol has no [between] factor",
                            value.get_ref()
                        ),
                        Some("use between = \"none\", or declare a [between] table".to_owned()),
                    );
                }
                if chosen.is_some_and(BetweenUse::mixed)
                    && protocol
                        .between
                        .as_ref()
                        .is_some_and(|b| b.levels.len() < 2)
                {
                    self.error(
                        value.span(),
                        "a mixed ANOVA needs a between factor with at least two levels",
                        Some("use between = \"separate\"".to_owned()),
                    );
                }
                chosen.unwrap_or(BetweenUse::None)
            }
        };
        let sphericity = match &raw.sphericity {
            None => Sphericity::MauchlyThenGg,
            Some(value) => match value.get_ref().as_str() {
                "mauchly" => Sphericity::MauchlyThenGg,
                "greenhouse-geisser" => Sphericity::Gg,
                "huynh-feldt" => Sphericity::Hf,
                _ => {
                    self.error(
                        value.span(),
                        format!("unknown sphericity rule `{}`", value.get_ref()),
                        Some("use `mauchly` (Greenhouse-Geisser where Mauchly's test rejects, as SPSS is usually read), `greenhouse-geisser` or `huynh-feldt` (always)".to_owned()),
                    );
                    Sphericity::MauchlyThenGg
                }
            },
        };
        let adjust = match &raw.adjust {
            None => Adjust::Bonferroni,
            Some(value) => match value.get_ref().as_str() {
                "bonferroni" => Adjust::Bonferroni,
                "holm" => Adjust::Holm,
                _ => {
                    self.error(
                        value.span(),
                        format!("unknown adjustment `{}`", value.get_ref()),
                        Some("use `bonferroni` or `holm`".to_owned()),
                    );
                    Adjust::Bonferroni
                }
            },
        };
        let within_factor = |v: &mut Self, name: &Str| -> Option<String> {
            if within.contains(name.get_ref()) {
                Some(name.get_ref().clone())
            } else {
                let declared: Vec<&str> = within.iter().map(String::as_str).collect();
                v.error(
                    name.span(),
                    format!(
                        "factor `{}` is not a within factor of this analysis ({})",
                        name.get_ref(),
                        within.join(", ")
                    ),
                    Some(crate::diagnostic::suggestion_help(
                        name.get_ref(),
                        &declared,
                    )),
                );
                None
            }
        };
        let descriptives = match &raw.descriptives {
            None => default_descriptives(&within),
            Some(tables) => {
                let mut out = Vec::new();
                for table in tables.get_ref() {
                    let factors: Vec<String> = table
                        .get_ref()
                        .iter()
                        .filter_map(|f| within_factor(self, f))
                        .collect();
                    if table.get_ref().is_empty() {
                        self.error(
                            table.span(),
                            "an empty marginal table",
                            Some("list the factors of the table, e.g. [\"a\", \"b\"]".to_owned()),
                        );
                    }
                    out.push(factors);
                }
                out
            }
        };
        let bars = match &raw.bars {
            None => default_bars(&within),
            Some(b) => {
                let bars = within_factor(self, &b.get_ref().bars);
                let groups = b
                    .get_ref()
                    .groups
                    .as_ref()
                    .and_then(|g| within_factor(self, g));
                if groups.is_some() && groups == bars {
                    self.error(
                        b.span(),
                        "the bars and their groups are the same factor",
                        Some(
                            "group the bars by another within factor, or leave `groups` out"
                                .to_owned(),
                        ),
                    );
                }
                Bars {
                    groups,
                    bars: bars.unwrap_or_default(),
                }
            }
        };
        let nonparametric = match &raw.nonparametric {
            None => {
                if let Some(share) = &raw.non_normal_share {
                    self.error(
                        share.span(),
                        "`non_normal_share` without nonparametric = \"when-not-normal\"",
                        Some(
                            "add nonparametric = \"when-not-normal\", or remove the key".to_owned(),
                        ),
                    );
                }
                Nonparametric::Never
            }
            Some(value) => match value.get_ref().as_str() {
                "never" => Nonparametric::Never,
                "always" => Nonparametric::Always,
                "when-not-normal" => Nonparametric::WhenNotNormal {
                    max_share: match &raw.non_normal_share {
                        Some(share) => self.share(share, "non_normal_share"),
                        None => 0.25,
                    },
                },
                _ => {
                    self.error(
                        value.span(),
                        format!("unknown nonparametric rule `{}`", value.get_ref()),
                        Some("use `never`, `always` or `when-not-normal` (Shapiro-Wilk p < .05 in more than `non_normal_share` of the cells, default 0.25)".to_owned()),
                    );
                    Nonparametric::Never
                }
            },
        };
        let mixed_models = self.mixed_models(raw.mixed_models.as_ref(), &within, protocol);
        let id = match &raw.id {
            Some(id) => {
                self.identifier(id, "analysis id");
                id.get_ref().clone()
            }
            None if count == 1 => "main".to_owned(),
            None => {
                self.error(
                    table.clone(),
                    format!("{context} has no `id`; with several analyses each needs one"),
                    Some("add id = \"…\" (it names the analysis's tables and figures)".to_owned()),
                );
                String::new()
            }
        };
        (self.diagnostics.len() == errors_before).then_some(AnalysisSpec {
            id,
            sets,
            within,
            measures,
            between,
            sphericity,
            adjust,
            descriptives,
            bars,
            nonparametric,
            mixed_models,
        })
    }

    /// The `mixed_models` formulas of an analysis: parsed (a mistake located at its column in
    /// the file), every variable one the trial table has.
    fn mixed_models(
        &mut self,
        raw: Option<&Spanned<Vec<Str>>>,
        within: &[String],
        protocol: &Protocol,
    ) -> Vec<MixedModelSpec> {
        let Some(list) = raw else {
            return Vec::new();
        };
        let mut out = Vec::new();
        for text in list.get_ref() {
            let span = text.span();
            let formula = match crate::formula::parse(text.get_ref()) {
                Ok(f) => f,
                Err(e) => {
                    // The string's first character follows its opening quote.
                    let offset: usize = text
                        .get_ref()
                        .chars()
                        .take(e.column.saturating_sub(1))
                        .map(char::len_utf8)
                        .sum();
                    let at = span.start + 1 + offset;
                    self.error(at..at + 1, e.message, None);
                    continue;
                }
            };
            let mut known: Vec<String> =
                vec![MIXED_PARTICIPANT.to_owned(), MIXED_STIMULUS.to_owned()];
            known.extend(within.iter().cloned());
            if let Some(b) = &protocol.between {
                known.push(b.name.clone());
            }
            known.extend(
                protocol
                    .questions
                    .iter()
                    .filter(|q| is_measure(&q.kind))
                    .map(|q| q.id.clone()),
            );
            let unknown: Vec<String> = formula
                .columns()
                .into_iter()
                .filter(|c| !known.contains(c))
                .collect();
            if let Some(first) = unknown.first() {
                let names: Vec<&str> = known.iter().map(String::as_str).collect();
                self.error(
                    span.clone(),
                    format!("mixed model `{}`: `{first}` is not a column of the analysis's trials", formula.text),
                    Some(format!(
                        "a mixed model reads `participant`, `stimulus`, the analysis's within factors, the between factor and the measured questions; {}",
                        crate::diagnostic::suggestion_help(first, &names)
                    )),
                );
                continue;
            }
            if formula.random.is_empty() {
                self.error(
                    span.clone(),
                    format!("mixed model `{}` has no random-effects term", formula.text),
                    Some("add one, e.g. + (1 | participant) + (1 | stimulus)".to_owned()),
                );
                continue;
            }
            let response = match &formula.response {
                crate::formula::Response::Column(c) => c.clone(),
                crate::formula::Response::Counts { .. } => {
                    self.error(
                        span.clone(),
                        "a mixed model of trials has a question as its response, not cbind(…)",
                        Some("write the choice question's id: its trials are modelled as 0/1 correct".to_owned()),
                    );
                    continue;
                }
            };
            let Some(question) = protocol.question(&response).filter(|q| is_measure(&q.kind))
            else {
                self.error(
                    span.clone(),
                    format!(
                        "the response of mixed model `{}` is `{response}`, not a measured question",
                        formula.text
                    ),
                    Some(
                        "the response is a scale, a slider or a choice with `correct_factor`"
                            .to_owned(),
                    ),
                );
                continue;
            };
            out.push(MixedModelSpec {
                formula: formula.text.clone(),
                response,
                binomial: matches!(question.kind, QuestionKind::Choice { .. }),
            });
        }
        out
    }

    fn confusion(
        &mut self,
        raw: &Spanned<RawConfusion>,
        protocol: &Protocol,
    ) -> Option<ConfusionSpec> {
        let table = raw.span();
        let raw = raw.get_ref();
        let errors_before = self.diagnostics.len();
        let question = self.scored_question(
            raw.question.as_ref(),
            table.clone(),
            protocol,
            "a [[confusions]] table",
        )?;
        let target = protocol
            .question(&question)
            .and_then(|q| q.correct_factor())
            .unwrap_or_default()
            .to_owned();
        let names: Vec<&str> = protocol.factors.iter().map(|f| f.name.as_str()).collect();
        let factor = |v: &mut Self, name: &Option<Str>, key: &str| -> Option<String> {
            let name = name.as_ref()?;
            if !names.contains(&name.get_ref().as_str()) {
                v.undeclared(name, "factor", "[[factors]]", &names);
                return None;
            }
            if name.get_ref() == &target {
                v.error(
                    name.span(),
                    format!("`{key}` is `{target}`, the factor the answers are scored against (already the matrix's rows)"),
                    Some("split the panels by another factor".to_owned()),
                );
                return None;
            }
            Some(name.get_ref().clone())
        };
        let rows = factor(self, &raw.rows, "rows");
        let columns = factor(self, &raw.columns, "columns");
        let per = factor(self, &raw.per, "per");
        let keys = [
            ("rows", &rows, &raw.rows),
            ("columns", &columns, &raw.columns),
            ("per", &per, &raw.per),
        ];
        for (i, (a, value_a, _)) in keys.iter().enumerate() {
            for (b, value_b, raw_b) in &keys[i + 1..] {
                if value_a.is_some()
                    && value_a == value_b
                    && let Some(span) = raw_b.as_ref().map(Spanned::span)
                {
                    self.error(
                        span,
                        format!("`{b}` and `{a}` are the same factor"),
                        Some(
                            "split the panels by two different factors, or leave one out"
                                .to_owned(),
                        ),
                    );
                }
            }
        }
        (self.diagnostics.len() == errors_before).then_some(ConfusionSpec {
            question,
            rows,
            columns,
            per,
        })
    }
}

/// The main-phase sets that cross every one of `within`.
fn main_sets_crossing(protocol: &Protocol, within: &[String]) -> Vec<String> {
    protocol
        .main
        .sets
        .iter()
        .filter(|s| {
            protocol
                .stimulus_set(s)
                .is_some_and(|set| within.iter().all(|f| set.cross.contains(f)))
        })
        .cloned()
        .collect()
}

/// The factors crossed by every given set, or (no sets given) by the main sets that cross
/// the most factors; in the protocol's factor order.
fn crossed_by_all(protocol: &Protocol, sets: &[String]) -> Vec<String> {
    let crossed = |id: &str| -> Vec<&str> {
        protocol
            .stimulus_set(id)
            .map(|s| s.cross.iter().map(String::as_str).collect())
            .unwrap_or_default()
    };
    let chosen: Vec<&str> = if sets.is_empty() {
        let most = protocol
            .main
            .sets
            .iter()
            .map(|s| crossed(s).len())
            .max()
            .unwrap_or(0);
        protocol
            .main
            .sets
            .iter()
            .filter(|s| crossed(s).len() == most)
            .map(String::as_str)
            .collect()
    } else {
        sets.iter().map(String::as_str).collect()
    };
    protocol
        .factors
        .iter()
        .filter(|f| {
            !chosen.is_empty() && chosen.iter().all(|s| crossed(s).contains(&f.name.as_str()))
        })
        .map(|f| f.name.clone())
        .collect()
}

fn default_measures(protocol: &Protocol) -> Vec<String> {
    protocol
        .questions
        .iter()
        .filter(|q| is_measure(&q.kind))
        .map(|q| q.id.clone())
        .collect()
}

fn default_between(protocol: &Protocol) -> BetweenUse {
    match &protocol.between {
        None => BetweenUse::None,
        Some(b) if b.levels.len() < 2 => BetweenUse::Separate,
        Some(_) => BetweenUse::Both,
    }
}

fn default_descriptives(within: &[String]) -> Vec<Vec<String>> {
    let mut out: Vec<Vec<String>> = within.iter().map(|f| vec![f.clone()]).collect();
    if let (Some(first), Some(last)) = (within.first(), within.last())
        && first != last
    {
        out.push(vec![last.clone(), first.clone()]);
    }
    out
}

fn default_bars(within: &[String]) -> Bars {
    match within {
        [] => Bars {
            groups: None,
            bars: String::new(),
        },
        [only] => Bars {
            groups: None,
            bars: only.clone(),
        },
        [first, .., last] => Bars {
            groups: Some(first.clone()),
            bars: last.clone(),
        },
    }
}

fn default_analysis(protocol: &Protocol) -> Option<AnalysisSpec> {
    let within = crossed_by_all(protocol, &[]);
    if within.is_empty() {
        return None;
    }
    let measures = default_measures(protocol);
    if measures.is_empty() {
        return None;
    }
    let sets = main_sets_crossing(protocol, &within);
    Some(AnalysisSpec {
        id: "main".to_owned(),
        sets,
        descriptives: default_descriptives(&within),
        bars: default_bars(&within),
        within,
        measures,
        between: default_between(protocol),
        sphericity: Sphericity::MauchlyThenGg,
        adjust: Adjust::Bonferroni,
        nonparametric: Nonparametric::Never,
        mixed_models: Vec::new(),
    })
}

fn default_confusions(protocol: &Protocol) -> Vec<ConfusionSpec> {
    protocol
        .questions
        .iter()
        .filter(|q| q.correct_factor().is_some())
        .map(|q| ConfusionSpec {
            question: q.id.clone(),
            rows: None,
            columns: None,
            per: None,
        })
        .collect()
}
