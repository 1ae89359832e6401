//! `[simulation]`: every measure's question, effects' cells, noises, confusions and the
//! inattentive participants checked against the design.

use std::collections::{BTreeMap, BTreeSet};

use toml::Spanned;

use crate::diagnostic::suggestion_help;
use crate::format::{RawInattentive, RawMeasure, RawNoise, RawSimulation};
use crate::model::{Protocol, QuestionKind, STIMULUS_ID_ATTRIBUTE, STIMULUS_SET_ATTRIBUTE};
use crate::simulation::spec::{
    Effect, Inattentive, InattentiveChoices, InattentiveRatings, Measure, Noise, SimulationSpec,
    default_answer_s,
};

use super::Validator;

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

    pub(crate) fn seconds(
        &mut self,
        value: &Option<Spanned<f64>>,
        what: &str,
        default: f64,
    ) -> f64 {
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

    pub(crate) fn time_range(
        &mut self,
        pair: &Spanned<Vec<Spanned<f64>>>,
        what: &str,
    ) -> Option<(f64, f64)> {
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
    pub(crate) fn sd_and_correlation(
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

    pub(crate) fn noise(&mut self, raw: &Option<Spanned<RawNoise>>, what: &str) -> Noise {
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

    pub(crate) fn measure(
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
        if protocol.questions[question].preference.is_some() {
            return self.preference_measure(raw, question, protocol, continue_s, &context);
        }
        for (field, name) in [
            (m.worth.as_ref().map(Spanned::span), "worth"),
            (m.position_bias.as_ref().map(Spanned::span), "position_bias"),
            (m.tie_share.as_ref().map(Spanned::span), "tie_share"),
        ] {
            if let Some(span) = field {
                self.error(
                    span,
                    format!("{context}: `{name}` applies to a preference question"),
                    None,
                );
            }
        }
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
            // Every participant of a between level sees the design's trials, so a between
            // level in the cell matches any trial.
            let between = protocol.between.as_ref().map(|b| b.name.as_str());
            let matches = trials
                .filter(|t| {
                    cell.iter().all(|(k, v)| {
                        Some(k.as_str()) == between || t.attribute(k) == Some(v.as_str())
                    })
                })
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
            preference: None,
        })
    }

    /// A `where` entry: a factor (within or between) and one of its levels, or a stimulus set
    /// / stimulus id.
    pub(crate) fn cell_value(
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
            between if protocol.between.as_ref().is_some_and(|b| b.name == between) => {
                let factor = protocol.between.as_ref()?;
                let levels: Vec<&str> = factor.levels.iter().map(|l| l.name.as_str()).collect();
                if !levels.contains(&level.get_ref().as_str()) {
                    self.undeclared(level, "level", &factor.name, &levels);
                    return None;
                }
            }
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

    pub(crate) fn inattentive(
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
