//! Simulated participants as data: the planted effects of a protocol's `[simulation]` table,
//! and the pure answer generator that `study-app simulate` (and a power analysis) drives.
//!
//! Per question a *measure*: for a choice scored against a factor, the probability of the
//! correct option; for a scale or slider, the mean answer. Each is `mean` plus the `shift` of
//! every effect whose cell (`where = { factor = level, … }`, also `stimulus_set` and
//! `stimulus_id`) matches the trial, plus a per-participant offset (`participant_noise`) and,
//! for ratings, per-trial noise (`trial_noise`); noise is `{ uniform = w }` (on `[-w, w)`) or
//! `{ normal = sd }`. A rating may instead give `sd` and `correlation`: normal noises whose
//! single answers have that SD and correlate that much within a participant (with one trial
//! per cell, G*Power's and Superpower's σ and ρ of the cell means). A wrong choice goes to the option `confusions` names for the target, or
//! to any other option. Scales round half away from zero and clamp to their ends; sliders
//! clamp. Without a measure a question is answered uniformly at random. `[[inattentive]]`
//! participants answer choices at random, give constant or random ratings, and/or answer too
//! fast.
//!
//! Draws come from one [`Stream`] per participant, in a fixed order: participant offsets (in
//! question order), then the inattentive participant's constants; per trial each question's
//! draws in question order, then the time of the first answer.

use std::collections::{BTreeMap, BTreeSet};

use serde::Serialize;
use toml::Spanned;

use crate::ScheduledTrial;
use crate::diagnostic::suggestion_help;
use crate::format::{RawInattentive, RawMeasure, RawNoise, RawSimulation};
use crate::load::Validator;
use crate::model::{Level, Protocol, QuestionKind, STIMULUS_ID_ATTRIBUTE, STIMULUS_SET_ATTRIBUTE};
use crate::record::ResponseValue;
use crate::rng::Stream;

/// Random variation added to a measure.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Noise {
    None,
    /// Uniform on `[-w, w)`.
    Uniform(f64),
    /// Normal with this standard deviation.
    Normal(f64),
}

impl Noise {
    fn draw(self, stream: &mut Stream) -> f64 {
        match self {
            Self::None => 0.0,
            Self::Uniform(w) => stream.uniform(-w, w),
            Self::Normal(sd) => stream.normal(sd),
        }
    }
}

/// A shift of a measure on the trials of one cell.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Effect {
    /// Attribute (a factor, `stimulus_set` or `stimulus_id`) → value; every one must match.
    pub cell: BTreeMap<String, String>,
    pub shift: f64,
}

/// What simulated participants answer to one question.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Measure {
    /// Index of the question in the protocol.
    pub question: usize,
    /// Probability of the correct option (scored choice) or mean answer (scale, slider);
    /// `None`: uniformly random answers.
    pub mean: Option<f64>,
    pub effects: Vec<Effect>,
    pub participant_noise: Noise,
    pub trial_noise: Noise,
    /// Target level → the option wrong answers to it go to.
    pub confusions: BTreeMap<String, String>,
    /// Seconds after the first answer of the trial that this question is answered.
    pub answer_s: f64,
}

/// How an inattentive participant answers choices.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum InattentiveChoices {
    Random,
    Attentive,
}

/// How an inattentive participant answers scales and sliders.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum InattentiveRatings {
    /// One value per participant and question, drawn once, given on every trial.
    Constant,
    Random,
    Attentive,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Inattentive {
    /// 1-based participant numbers.
    pub participants: BTreeSet<u32>,
    pub choices: InattentiveChoices,
    pub ratings: InattentiveRatings,
    /// Replaces [`SimulationSpec::rt_s`] for these participants.
    pub rt_s: Option<(f64, f64)>,
}

/// The protocol's `[simulation]` table, validated.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimulationSpec {
    /// Whether the protocol declares one (otherwise these are the neutral defaults).
    pub declared: bool,
    /// Seconds from onset to the first answer, uniform on `[low, high)`.
    pub rt_s: (f64, f64),
    /// Seconds from the first answer to Continue.
    pub continue_s: f64,
    /// Seconds before each stimulus onset.
    pub iti_s: f64,
    pub break_s: f64,
    /// In question order; questions without a measure are answered at random.
    pub measures: Vec<Measure>,
    pub inattentive: Vec<Inattentive>,
}

impl Default for SimulationSpec {
    fn default() -> Self {
        Self {
            declared: false,
            rt_s: (1.2, 3.5),
            continue_s: 2.0,
            iti_s: 1.0,
            break_s: 30.0,
            measures: Vec::new(),
            inattentive: Vec::new(),
        }
    }
}

/// When question `question` of `count` is answered, after the first answer, if its measure
/// names no `answer_s`: the questions spread evenly before Continue.
pub fn default_answer_s(question: usize, count: usize, continue_s: f64) -> f64 {
    continue_s * question as f64 / count.max(1) as f64
}

/// One simulated trial. Times add up left to right from the onset: question `q` is answered
/// at `onset + first_answer_s + answers[q].1`, Continue comes at `onset + (first_answer_s +
/// continue_s)` (the order of the additions is part of the value-stable output).
#[derive(Debug, Clone, PartialEq)]
pub struct SimulatedTrial {
    /// Per question: the answer and its delay after the first answer; `None` if unanswered.
    pub answers: Vec<Option<(ResponseValue, f64)>>,
    /// Seconds from onset to the first answer.
    pub first_answer_s: f64,
    /// Seconds from the first answer to Continue.
    pub continue_s: f64,
}

/// An answer as numbers: a choice's option index (into the question's `options`), a scale's
/// point, a slider's position. What a power analysis aggregates without making strings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NumericAnswer {
    Option(usize),
    Point(i64),
    Position(f64),
}

impl NumericAnswer {
    /// The answer as a results row holds it; `options` are the question's (an option index
    /// comes from them, so it is in range).
    pub fn to_response(self, options: &[Level]) -> ResponseValue {
        match self {
            Self::Option(i) => {
                ResponseValue::Option(options.get(i).map(|o| o.name.clone()).unwrap_or_default())
            }
            Self::Point(p) => ResponseValue::Point(p),
            Self::Position(x) => ResponseValue::Position(x),
        }
    }
}

/// How an attentive participant answers one question on one trial: the measure with every
/// matching effect already added (computed once per trial of the design, so answering does no
/// string matching).
#[derive(Debug, Clone, Copy, PartialEq)]
enum QuestionPlan {
    /// No measure, no mean, or a scored choice on a trial without the scored factor.
    Random,
    Choice {
        /// P(correct) before the participant's offset.
        p_correct: f64,
        /// Index of the correct option.
        target: usize,
        /// Index of the option a wrong answer goes to (`confusions`), if any.
        confused_with: Option<usize>,
    },
    Rating {
        mean: f64,
        trial_noise: Noise,
    },
}

/// Per question, how a trial is answered; see [`TrialPlan::new`].
#[derive(Debug, Clone, PartialEq)]
pub struct TrialPlan {
    questions: Vec<QuestionPlan>,
}

impl TrialPlan {
    /// The plan of a trial whose attributes (factor levels, `stimulus_set`, `stimulus_id`)
    /// `attribute` reads, e.g. [`ScheduledTrial::attribute`] or
    /// [`TrialSpec::attribute`](crate::TrialSpec::attribute).
    pub fn new<'t>(protocol: &Protocol, attribute: impl Fn(&str) -> Option<&'t str>) -> Self {
        let spec = &protocol.simulation;
        let questions = protocol
            .questions
            .iter()
            .enumerate()
            .map(|(q, question)| {
                let Some(measure) = spec.measures.iter().find(|m| m.question == q) else {
                    return QuestionPlan::Random;
                };
                let Some(mean) = measure.mean else {
                    return QuestionPlan::Random;
                };
                let shifted = measure
                    .effects
                    .iter()
                    .filter(|e| e.cell.iter().all(|(k, v)| attribute(k) == Some(v.as_str())))
                    .fold(mean, |acc, e| acc + e.shift);
                match &question.kind {
                    QuestionKind::Choice {
                        options,
                        correct_factor,
                        ..
                    } => {
                        let index = |name: &str| options.iter().position(|o| o.name == name);
                        // A trial without a level of the scored factor has no correct option.
                        let target = correct_factor
                            .as_deref()
                            .and_then(&attribute)
                            .and_then(|level| Some((level, index(level)?)));
                        match target {
                            Some((level, target)) => QuestionPlan::Choice {
                                p_correct: shifted,
                                target,
                                confused_with: measure
                                    .confusions
                                    .get(level)
                                    .and_then(|to| index(to)),
                            },
                            None => QuestionPlan::Random,
                        }
                    }
                    QuestionKind::Scale { .. } | QuestionKind::Slider { .. } => {
                        QuestionPlan::Rating {
                            mean: shifted,
                            trial_noise: measure.trial_noise,
                        }
                    }
                }
            })
            .collect();
        Self { questions }
    }
}

/// One simulated trial as numbers; see [`SimulatedTrial`] for the times.
#[derive(Debug, Clone, PartialEq)]
pub struct NumericTrial {
    /// Per question: the answer and its delay after the first answer.
    pub answers: Vec<(NumericAnswer, f64)>,
    pub first_answer_s: f64,
    pub continue_s: f64,
}

/// One simulated participant's answers, trial after trial.
#[derive(Debug)]
pub struct Participant<'p> {
    protocol: &'p Protocol,
    stream: Stream,
    offsets: Vec<f64>,
    inattentive: Option<&'p Inattentive>,
    /// Per question: the constant answer of an inattentive participant.
    constants: Vec<Option<NumericAnswer>>,
    /// Per question: when it is answered after the first answer.
    answer_s: Vec<f64>,
}

impl<'p> Participant<'p> {
    /// Participant `index` (0-based) of a simulated study with `seed`.
    pub fn new(protocol: &'p Protocol, seed: u64, index: u32) -> Self {
        let spec = &protocol.simulation;
        let mut stream = Stream::simulated_participant(seed, index);
        let offsets = (0..protocol.questions.len())
            .map(|q| {
                spec.measures
                    .iter()
                    .find(|m| m.question == q)
                    .map_or(0.0, |m| m.participant_noise.draw(&mut stream))
            })
            .collect();
        let number = index.saturating_add(1);
        let inattentive = spec
            .inattentive
            .iter()
            .find(|i| i.participants.contains(&number));
        let constants = protocol
            .questions
            .iter()
            .map(|q| match (&q.kind, inattentive.map(|i| i.ratings)) {
                (QuestionKind::Choice { .. }, _) => None,
                (kind, Some(InattentiveRatings::Constant)) => {
                    Some(random_answer(kind, &mut stream))
                }
                _ => None,
            })
            .collect();
        let count = protocol.questions.len();
        let answer_s = (0..count)
            .map(|q| {
                spec.measures
                    .iter()
                    .find(|m| m.question == q)
                    .map_or(default_answer_s(q, count, spec.continue_s), |m| m.answer_s)
            })
            .collect();
        Self {
            protocol,
            stream,
            offsets,
            inattentive,
            constants,
            answer_s,
        }
    }

    /// The answers to one trial.
    pub fn trial(&mut self, trial: &ScheduledTrial) -> SimulatedTrial {
        let plan = TrialPlan::new(self.protocol, |name| trial.attribute(name));
        let numeric = self.answer(&plan);
        SimulatedTrial {
            answers: numeric
                .answers
                .into_iter()
                .zip(&self.protocol.questions)
                .map(|((value, at), q)| {
                    let options = match &q.kind {
                        QuestionKind::Choice { options, .. } => options.as_slice(),
                        _ => &[],
                    };
                    Some((value.to_response(options), at))
                })
                .collect(),
            first_answer_s: numeric.first_answer_s,
            continue_s: numeric.continue_s,
        }
    }

    /// The answers to a trial with this plan, as numbers; the same draws as
    /// [`Participant::trial`] on that trial.
    pub fn answer(&mut self, plan: &TrialPlan) -> NumericTrial {
        let spec = &self.protocol.simulation;
        let mut answers = Vec::with_capacity(plan.questions.len());
        for (q, (question, question_plan)) in self
            .protocol
            .questions
            .iter()
            .zip(&plan.questions)
            .enumerate()
        {
            let value = self.answer_question(q, &question.kind, *question_plan);
            answers.push((value, self.answer_s[q]));
        }
        let (low, high) = self.inattentive.and_then(|i| i.rt_s).unwrap_or(spec.rt_s);
        NumericTrial {
            answers,
            first_answer_s: self.stream.uniform(low, high),
            continue_s: spec.continue_s,
        }
    }

    fn answer_question(
        &mut self,
        q: usize,
        kind: &QuestionKind,
        plan: QuestionPlan,
    ) -> NumericAnswer {
        if let Some(constant) = self.constants[q] {
            return constant;
        }
        let careless = self.inattentive.map(|i| (i.choices, i.ratings));
        let attentive = match (kind, careless) {
            (QuestionKind::Choice { .. }, Some((InattentiveChoices::Random, _))) => false,
            (QuestionKind::Choice { .. }, _) => true,
            (_, Some((_, InattentiveRatings::Random))) => false,
            _ => true,
        };
        if !attentive {
            return random_answer(kind, &mut self.stream);
        }
        let offset = self.offsets[q];
        match (plan, kind) {
            (
                QuestionPlan::Choice {
                    p_correct,
                    target,
                    confused_with,
                },
                QuestionKind::Choice { options, .. },
            ) => {
                if self.stream.unit() < p_correct + offset {
                    return NumericAnswer::Option(target);
                }
                if let Some(to) = confused_with {
                    return NumericAnswer::Option(to);
                }
                // Any other option: the pick among the options without the target.
                let pick = self.stream.pick(options.len() - 1);
                NumericAnswer::Option(if pick < target { pick } else { pick + 1 })
            }
            (QuestionPlan::Rating { mean, trial_noise }, QuestionKind::Scale { min, max, .. }) => {
                let value = mean + offset + trial_noise.draw(&mut self.stream);
                NumericAnswer::Point(value.round().clamp(*min as f64, *max as f64) as i64)
            }
            (QuestionPlan::Rating { mean, trial_noise }, QuestionKind::Slider { min, max, .. }) => {
                let value = mean + offset + trial_noise.draw(&mut self.stream);
                NumericAnswer::Position(value.clamp(*min, *max))
            }
            _ => random_answer(kind, &mut self.stream),
        }
    }
}

fn random_answer(kind: &QuestionKind, stream: &mut Stream) -> NumericAnswer {
    match kind {
        QuestionKind::Choice { options, .. } => NumericAnswer::Option(stream.pick(options.len())),
        QuestionKind::Scale { min, max, .. } => {
            let points = usize::try_from(max - min + 1).unwrap_or(1);
            NumericAnswer::Point(min + stream.pick(points) as i64)
        }
        QuestionKind::Slider { min, max, .. } => {
            NumericAnswer::Position(stream.uniform(*min, *max))
        }
    }
}

impl Validator<'_> {
    /// `[simulation]` against the loaded protocol.
    pub(crate) fn simulation(
        &mut self,
        raw: &Spanned<RawSimulation>,
        protocol: &Protocol,
    ) -> Option<SimulationSpec> {
        let errors_before = self.diagnostics.len();
        let raw_spec = raw.get_ref();
        let defaults = SimulationSpec::default();
        let rt_s = match &raw_spec.rt_s {
            Some(pair) => self.time_range(pair, "[simulation] rt_s")?,
            None => defaults.rt_s,
        };
        let continue_s = self.seconds(&raw_spec.continue_s, "continue_s", defaults.continue_s);
        let iti_s = self.seconds(&raw_spec.iti_s, "iti_s", defaults.iti_s);
        let break_s = self.seconds(&raw_spec.break_s, "break_s", defaults.break_s);
        let mut measures: Vec<Measure> = Vec::new();
        for raw_measure in raw_spec.measures.iter().flat_map(|m| m.get_ref()) {
            if let Some(measure) = self.measure(raw_measure, protocol, continue_s) {
                if measures.iter().any(|m| m.question == measure.question) {
                    self.error(
                        raw_measure.get_ref().question.span(),
                        format!(
                            "question `{}` has two [[simulation.measures]]",
                            raw_measure.get_ref().question.get_ref()
                        ),
                        Some("one measure per question".to_owned()),
                    );
                    continue;
                }
                measures.push(measure);
            }
        }
        measures.sort_by_key(|m| m.question);
        let mut inattentive = Vec::new();
        let mut numbered: BTreeSet<u32> = BTreeSet::new();
        for raw_group in raw_spec.inattentive.iter().flat_map(|i| i.get_ref()) {
            if let Some(group) = self.inattentive(raw_group.get_ref(), &mut numbered) {
                inattentive.push(group);
            }
        }
        (self.diagnostics.len() == errors_before).then_some(SimulationSpec {
            declared: true,
            rt_s,
            continue_s,
            iti_s,
            break_s,
            measures,
            inattentive,
        })
    }

    fn seconds(&mut self, value: &Option<Spanned<f64>>, what: &str, default: f64) -> f64 {
        let Some(value) = value else { return default };
        let v = *value.get_ref();
        if !(v.is_finite() && v >= 0.0) {
            self.error(
                value.span(),
                format!("{what} must be a non-negative number of seconds, found {v}"),
                None,
            );
            return default;
        }
        v
    }

    fn time_range(&mut self, pair: &Spanned<Vec<Spanned<f64>>>, what: &str) -> Option<(f64, f64)> {
        let values: Vec<f64> = pair.get_ref().iter().map(|v| *v.get_ref()).collect();
        match values.as_slice() {
            [low, high] if low.is_finite() && high.is_finite() && 0.0 <= *low && low < high => {
                Some((*low, *high))
            }
            _ => {
                self.error(
                    pair.span(),
                    format!("{what} must be [low, high] seconds with 0 <= low < high"),
                    Some("e.g. rt_s = [1.2, 3.5]".to_owned()),
                );
                None
            }
        }
    }

    /// `sd` and `correlation` as the two normal noises they are: a participant offset with
    /// SD sd·√r and trial noise with SD sd·√(1 − r), so one answer has SD sd and two answers
    /// of one participant correlate r (compound symmetry, as G*Power and Superpower take it
    /// for the cell means; with k trials per cell the means' ρ is r / (r + (1 − r)/k)).
    fn sd_and_correlation(
        &mut self,
        m: &RawMeasure,
        kind: &QuestionKind,
        context: &str,
    ) -> Option<(Noise, Noise)> {
        let (sd, correlation) = match (&m.sd, &m.correlation) {
            (None, None) => return None,
            (Some(sd), correlation) => (sd, correlation),
            (None, Some(r)) => {
                self.error(
                    r.span(),
                    format!("{context} gives a `correlation` without the `sd` it applies to"),
                    Some("e.g. sd = 1.2, correlation = 0.5".to_owned()),
                );
                return None;
            }
        };
        if matches!(kind, QuestionKind::Choice { .. }) {
            self.error(
                sd.span(),
                format!("{context}: `sd` and `correlation` apply to scales and sliders"),
                Some("a choice's variation is its probability; use participant_noise for differences between participants".to_owned()),
            );
            return None;
        }
        if let Some(noise) = m.participant_noise.as_ref().or(m.trial_noise.as_ref()) {
            self.error(
                noise.span(),
                format!("{context} gives both `sd` and a noise"),
                Some(
                    "either sd (and correlation), or participant_noise and trial_noise".to_owned(),
                ),
            );
            return None;
        }
        let sd_value = *sd.get_ref();
        if !(sd_value.is_finite() && sd_value > 0.0) {
            self.error(
                sd.span(),
                format!("{context}: `sd` must be a positive number, found {sd_value}"),
                None,
            );
            return None;
        }
        let r = correlation.as_ref().map_or(0.0, |r| *r.get_ref());
        if !(0.0..1.0).contains(&r) {
            self.error(
                correlation.as_ref().map_or(sd.span(), Spanned::span),
                format!("{context}: `correlation` must lie in [0, 1), found {r}"),
                Some("a participant offset makes answers correlate positively; a negative correlation is not simulated".to_owned()),
            );
            return None;
        }
        Some((
            Noise::Normal(sd_value * r.sqrt()),
            Noise::Normal(sd_value * (1.0 - r).sqrt()),
        ))
    }

    fn noise(&mut self, raw: &Option<Spanned<RawNoise>>, what: &str) -> Noise {
        let Some(raw) = raw else { return Noise::None };
        let (uniform, normal) = (&raw.get_ref().uniform, &raw.get_ref().normal);
        let (value, noise): (&Spanned<f64>, fn(f64) -> Noise) = match (uniform, normal) {
            (Some(w), None) => (w, Noise::Uniform),
            (None, Some(sd)) => (sd, Noise::Normal),
            _ => {
                self.error(
                    raw.span(),
                    format!("{what} is either {{ uniform = half-width }} or {{ normal = sd }}"),
                    Some("e.g. trial_noise = { normal = 0.8 }".to_owned()),
                );
                return Noise::None;
            }
        };
        let v = *value.get_ref();
        if !(v.is_finite() && v >= 0.0) {
            self.error(
                value.span(),
                format!("{what} must be a non-negative number, found {v}"),
                None,
            );
            return Noise::None;
        }
        noise(v)
    }

    fn measure(
        &mut self,
        raw: &Spanned<RawMeasure>,
        protocol: &Protocol,
        continue_s: f64,
    ) -> Option<Measure> {
        let m = raw.get_ref();
        let ids: Vec<&str> = protocol.questions.iter().map(|q| q.id.as_str()).collect();
        let Some(question) = protocol
            .questions
            .iter()
            .position(|q| &q.id == m.question.get_ref())
        else {
            self.error(
                m.question.span(),
                format!(
                    "[simulation] measure for question `{}`, which is not declared",
                    m.question.get_ref()
                ),
                Some(suggestion_help(m.question.get_ref(), &ids)),
            );
            return None;
        };
        let kind = &protocol.questions[question].kind;
        let context = format!(
            "the simulated measure of question `{}`",
            m.question.get_ref()
        );
        let mean = m.mean.as_ref().map(|mean| (*mean.get_ref(), mean.span()));
        match (kind, &mean) {
            (
                QuestionKind::Choice {
                    correct_factor: None,
                    ..
                },
                Some((_, span)),
            ) => {
                self.error(
                    span.clone(),
                    format!("{context} gives a `mean`, but the question has no correct_factor to be correct about"),
                    Some("without correct_factor a choice is simulated uniformly at random; remove `mean`".to_owned()),
                );
            }
            (QuestionKind::Choice { .. }, Some((p, span))) if !(0.0..=1.0).contains(p) => {
                self.error(
                    span.clone(),
                    format!("{context}: a choice's `mean` is the probability of the correct option, so 0 to 1, found {p}"),
                    None,
                );
            }
            (_, Some((v, span))) if !v.is_finite() => {
                self.error(
                    span.clone(),
                    format!("{context}: `mean` is not a finite number"),
                    None,
                );
            }
            _ => {}
        }
        if mean.is_none() {
            let given = [
                m.effects.as_ref().map(Spanned::span),
                m.participant_noise.as_ref().map(Spanned::span),
                m.trial_noise.as_ref().map(Spanned::span),
                m.sd.as_ref().map(Spanned::span),
                m.correlation.as_ref().map(Spanned::span),
                m.confusions.as_ref().map(Spanned::span),
            ];
            if let Some(span) = given.into_iter().flatten().next() {
                self.error(
                    span,
                    format!("{context} has effects, noise or confusions but no `mean` to apply them to"),
                    Some("add mean = … (a scored choice: the probability of the correct option; a scale or slider: the mean answer)".to_owned()),
                );
            }
        }
        let (mut participant_noise, mut trial_noise) = (
            self.noise(&m.participant_noise, "participant_noise"),
            self.noise(&m.trial_noise, "trial_noise"),
        );
        if let Some((p, t)) = self.sd_and_correlation(m, kind, &context) {
            (participant_noise, trial_noise) = (p, t);
        }
        if let (QuestionKind::Choice { .. }, Some(noise)) = (kind, &m.trial_noise) {
            self.error(
                noise.span(),
                format!("{context}: trial_noise applies to scales and sliders"),
                Some("a choice's trial-to-trial variation is its probability; use participant_noise for differences between participants".to_owned()),
            );
        }
        let mut effects = Vec::new();
        for raw_effect in m.effects.iter().flat_map(|e| e.get_ref()) {
            let effect = raw_effect.get_ref();
            let mut cell = BTreeMap::new();
            for (name, level) in effect.cell.get_ref() {
                if let Some(value) = self.cell_value(name, level, protocol) {
                    cell.insert(name.get_ref().clone(), value);
                }
            }
            let trials = crate::design::phase_trials(protocol, &protocol.practice)
                .into_iter()
                .chain(crate::design::phase_trials(protocol, &protocol.main));
            let matches = trials
                .filter(|t| cell.iter().all(|(k, v)| t.attribute(k) == Some(v.as_str())))
                .count();
            if matches == 0 && cell.len() == effect.cell.get_ref().len() && !cell.is_empty() {
                self.error(
                    effect.cell.span(),
                    format!("an effect of {context} matches no trial of the design"),
                    Some("name levels that occur together in one stimulus set (and a stimulus_id the design has)".to_owned()),
                );
            }
            if effect.cell.get_ref().is_empty() {
                self.error(
                    effect.cell.span(),
                    format!("an effect of {context} has an empty `where`"),
                    Some("name the cell, e.g. where = { method = \"blendshape\" }; a shift everywhere belongs in `mean`".to_owned()),
                );
            }
            if !effect.shift.get_ref().is_finite() {
                self.error(effect.shift.span(), "`shift` is not a finite number", None);
            }
            effects.push(Effect {
                cell,
                shift: *effect.shift.get_ref(),
            });
        }
        let mut confusions = BTreeMap::new();
        if let Some(raw_confusions) = &m.confusions {
            let options = protocol.questions[question].option_names();
            if options.is_empty() {
                self.error(
                    raw_confusions.span(),
                    format!("{context}: confusions apply to a choice"),
                    None,
                );
            }
            let names: Vec<&str> = options.iter().map(String::as_str).collect();
            for (from, to) in raw_confusions.get_ref() {
                let mut ok = true;
                for name in [from, to] {
                    if !options.is_empty() && !names.contains(&name.get_ref().as_str()) {
                        self.undeclared(name, "option", &protocol.questions[question].id, &names);
                        ok = false;
                    }
                }
                if ok && from.get_ref() == to.get_ref() {
                    self.error(
                        to.span(),
                        format!(
                            "a confusion of `{}` with itself is a correct answer",
                            from.get_ref()
                        ),
                        Some("name the option wrong answers go to".to_owned()),
                    );
                    ok = false;
                }
                if ok {
                    confusions.insert(from.get_ref().clone(), to.get_ref().clone());
                }
            }
        }
        let default_at = default_answer_s(question, protocol.questions.len(), continue_s);
        let answer_s = self.seconds(&m.answer_s, "answer_s", default_at);
        if answer_s > continue_s {
            let span = m.answer_s.as_ref().map_or(m.question.span(), Spanned::span);
            self.error(
                span,
                format!("{context} is answered {answer_s} s after the first answer, after Continue ({continue_s} s)"),
                Some("make answer_s at most [simulation] continue_s".to_owned()),
            );
        }
        Some(Measure {
            question,
            mean: mean.map(|(v, _)| v),
            effects,
            participant_noise,
            trial_noise,
            confusions,
            answer_s,
        })
    }

    /// A `where` entry: a factor and one of its levels, or a stimulus set / stimulus id.
    fn cell_value(
        &mut self,
        name: &crate::format::Str,
        level: &crate::format::Str,
        protocol: &Protocol,
    ) -> Option<String> {
        match name.get_ref().as_str() {
            STIMULUS_SET_ATTRIBUTE => {
                let ids: Vec<&str> = protocol
                    .stimulus_sets
                    .iter()
                    .map(|s| s.id.as_str())
                    .collect();
                if !ids.contains(&level.get_ref().as_str()) {
                    self.undeclared(level, "stimulus set", "stimulus_sets", &ids);
                    return None;
                }
            }
            STIMULUS_ID_ATTRIBUTE => {}
            _ => {
                let factor = self.factor_ref(name, &protocol.factors, "a simulated effect")?;
                let levels: Vec<&str> = factor.level_names().collect();
                if !levels.contains(&level.get_ref().as_str()) {
                    let owner = factor.name.clone();
                    self.undeclared(level, "level", &owner, &levels);
                    return None;
                }
            }
        }
        Some(level.get_ref().clone())
    }

    fn inattentive(
        &mut self,
        raw: &RawInattentive,
        numbered: &mut BTreeSet<u32>,
    ) -> Option<Inattentive> {
        let mut participants = BTreeSet::new();
        for number in raw.participants.get_ref() {
            match u32::try_from(*number.get_ref()) {
                Ok(n) if n >= 1 => {
                    if !numbered.insert(n) {
                        self.error(
                            number.span(),
                            format!("participant {n} is listed as inattentive twice"),
                            None,
                        );
                    }
                    participants.insert(n);
                }
                _ => self.error(
                    number.span(),
                    format!(
                        "participant numbers count from 1, found {}",
                        number.get_ref()
                    ),
                    None,
                ),
            }
        }
        if raw.participants.get_ref().is_empty() {
            self.error(
                raw.participants.span(),
                "an [[simulation.inattentive]] group lists no participants",
                Some("e.g. participants = [3, 11]".to_owned()),
            );
        }
        let choices = match raw
            .choices
            .as_ref()
            .map(|c| (c.get_ref().as_str(), c.span()))
        {
            None | Some(("random", _)) => InattentiveChoices::Random,
            Some(("attentive", _)) => InattentiveChoices::Attentive,
            Some((other, span)) => {
                self.error(
                    span,
                    format!("unknown choices behaviour `{other}`"),
                    Some(suggestion_help(other, &["random", "attentive"])),
                );
                return None;
            }
        };
        let ratings = match raw
            .ratings
            .as_ref()
            .map(|c| (c.get_ref().as_str(), c.span()))
        {
            None | Some(("constant", _)) => InattentiveRatings::Constant,
            Some(("random", _)) => InattentiveRatings::Random,
            Some(("attentive", _)) => InattentiveRatings::Attentive,
            Some((other, span)) => {
                self.error(
                    span,
                    format!("unknown ratings behaviour `{other}`"),
                    Some(suggestion_help(other, &["constant", "random", "attentive"])),
                );
                return None;
            }
        };
        let rt_s = match &raw.rt_s {
            Some(pair) => Some(self.time_range(pair, "inattentive rt_s")?),
            None => None,
        };
        Some(Inattentive {
            participants,
            choices,
            ratings,
            rt_s,
        })
    }
}
