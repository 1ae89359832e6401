//! `[stimulus_sets.pairs]`: what a paired set compares (a crossed factor's levels, or each
//! stimulus against itself), its layout and positions; and, over the whole protocol, that
//! paired and single trials are not mixed and that paired trials have a preference question.

use toml::Spanned;

use crate::diagnostic::{short_list, suggestion_help};
use crate::format::{RawMeasure, RawPairs, RawProtocol, Str};
use crate::model::{Factor, Protocol, Question, StimulusSet};
use crate::pairs::{Comparison, Layout, Pairs, Positions};
use crate::simulation::spec::{Measure, Noise, PreferenceModel, default_answer_s};

use super::Validator;

/// The blank between a sequential pair's members when the protocol names none.
pub const DEFAULT_GAP_MS: f64 = 500.0;
/// The longest blank between a sequential pair's members.
pub const MAX_GAP_MS: f64 = 10_000.0;

impl Validator<'_> {
    /// The pairs of a set that crosses `cross`; `None` after a reported problem.
    pub(crate) fn pairs(
        &mut self,
        raw: &Spanned<RawPairs>,
        cross: &[String],
        factors: &[Factor],
        context: &str,
    ) -> Option<Pairs> {
        self.needs_format_2_at(Some(raw.span()), "[stimulus_sets.pairs]");
        let p = raw.get_ref();
        let identical = p.identical.as_ref().is_some_and(|i| *i.get_ref());
        let comparison = if identical {
            for (field, name) in [
                (p.compare.as_ref().map(Spanned::span), "compare"),
                (p.levels.as_ref().map(Spanned::span), "levels"),
                (p.against.as_ref().map(Spanned::span), "against"),
                (p.better.as_ref().map(Spanned::span), "better"),
            ] {
                if let Some(span) = field {
                    self.error(
                        span,
                        format!("{context}: identical pairs compare nothing, so `{name}` does not apply"),
                        Some("identical = true shows each stimulus against itself; compare levels in another set".to_owned()),
                    );
                }
            }
            Comparison::Identical
        } else {
            self.compared_levels(raw, cross, factors, context)?
        };
        let layout = match p.layout.as_ref().map(|l| (l.get_ref().as_str(), l.span())) {
            None | Some(("side_by_side", _)) => {
                if let Some(gap) = &p.gap_ms {
                    self.error(
                        gap.span(),
                        "gap_ms applies to layout = \"sequential\"",
                        Some("side-by-side members are shown at once".to_owned()),
                    );
                }
                Layout::SideBySide
            }
            Some(("sequential", _)) => {
                let gap_ms = p.gap_ms.as_ref().map_or(DEFAULT_GAP_MS, |g| *g.get_ref());
                if !(0.0..=MAX_GAP_MS).contains(&gap_ms) {
                    let span = p.gap_ms.as_ref().map_or(raw.span(), Spanned::span);
                    self.error(
                        span,
                        format!("gap_ms = {gap_ms}: the blank between the members is 0 to {MAX_GAP_MS} ms"),
                        None,
                    );
                }
                Layout::Sequential {
                    gap_s: gap_ms / 1000.0,
                }
            }
            Some((other, span)) => {
                self.error(
                    span,
                    format!("unknown pair layout `{other}`"),
                    Some(suggestion_help(other, &["side_by_side", "sequential"])),
                );
                return None;
            }
        };
        let positions = match p
            .positions
            .as_ref()
            .map(|l| (l.get_ref().as_str(), l.span()))
        {
            None | Some(("random", _)) => Positions::Random,
            Some(("counterbalanced", _)) => Positions::Counterbalanced,
            Some((other, span)) => {
                self.error(
                    span,
                    format!("unknown pair positions `{other}`"),
                    Some(suggestion_help(other, &["random", "counterbalanced"])),
                );
                return None;
            }
        };
        Some(Pairs {
            comparison,
            layout,
            positions,
        })
    }

    /// `compare`, `levels`, `against`, `better` of a set comparing levels.
    fn compared_levels(
        &mut self,
        raw: &Spanned<RawPairs>,
        cross: &[String],
        factors: &[Factor],
        context: &str,
    ) -> Option<Comparison> {
        let p = raw.get_ref();
        let Some(compare) = &p.compare else {
            self.error(
                raw.span(),
                format!("{context} presents pairs but names no factor to `compare`"),
                Some("e.g. compare = \"method\" (a factor the set crosses), or identical = true for catch trials of each stimulus against itself".to_owned()),
            );
            return None;
        };
        let factor = self.factor_ref(compare, factors, context)?;
        if !cross.contains(&factor.name) {
            self.error(
                compare.span(),
                format!(
                    "{context} compares `{}`, which it does not cross",
                    factor.name
                ),
                Some(format!(
                    "add `{}` to the set's `cross`: its levels make the pairs' members",
                    factor.name
                )),
            );
            return None;
        }
        let declared: Vec<&str> = factor.level_names().collect();
        let mut levels: Vec<String> = Vec::new();
        match &p.levels {
            None => levels = declared.iter().map(|l| (*l).to_owned()).collect(),
            Some(list) => {
                for level in list.get_ref() {
                    if !declared.contains(&level.get_ref().as_str()) {
                        self.undeclared(level, "level", &factor.name, &declared);
                    } else if levels.contains(level.get_ref()) {
                        self.error(
                            level.span(),
                            format!("level `{}` is compared twice", level.get_ref()),
                            None,
                        );
                    } else {
                        levels.push(level.get_ref().clone());
                    }
                }
                // The factor's order, whatever the list's.
                levels.sort_by_key(|l| declared.iter().position(|d| d == l));
            }
        }
        if levels.len() < 2 {
            let span = p.levels.as_ref().map_or(compare.span(), Spanned::span);
            self.error(
                span,
                format!(
                    "{context} compares {} level(s) of `{}`; a pair needs two",
                    levels.len(),
                    factor.name
                ),
                Some(format!("name at least two of: {}", short_list(&declared))),
            );
            return None;
        }
        let member = |v: &mut Self, value: &Option<Str>, what: &str| -> Option<Option<String>> {
            let Some(value) = value else {
                return Some(None);
            };
            if levels.contains(value.get_ref()) {
                return Some(Some(value.get_ref().clone()));
            }
            let names: Vec<&str> = levels.iter().map(String::as_str).collect();
            v.error(
                value.span(),
                format!(
                    "{context}: `{what}` is `{}`, which is not a compared level of `{}`",
                    value.get_ref(),
                    factor.name
                ),
                Some(suggestion_help(value.get_ref(), &names)),
            );
            None
        };
        let against = member(self, &p.against, "against")?;
        let better = member(self, &p.better, "better")?;
        if let (Some(better_level), false) = (&better, levels.len() == 2 || against.is_some()) {
            let span = p.better.as_ref().map_or(raw.span(), Spanned::span);
            self.error(
                span,
                format!(
                    "{context}: `better = \"{better_level}\"` needs every pair to hold it: compare two levels, or each against `{better_level}`"
                ),
                None,
            );
            return None;
        }
        if let (Some(better), Some(against)) = (&better, &against)
            && better != against
        {
            let span = p.better.as_ref().map_or(raw.span(), Spanned::span);
            self.error(
                span,
                format!("{context}: the known-better level `{better}` is not `{against}`, the level every pair holds"),
                Some(format!("set better = \"{against}\", or compare only two levels")),
            );
            return None;
        }
        Some(Comparison::Levels {
            factor: factor.name.clone(),
            levels,
            against,
            better,
        })
    }

    /// Over the protocol: its sets are all paired or all single; paired trials have a
    /// preference question and single ones none; sequential pairs' images have a duration
    /// (`stimulus_ms`) and their clips play once; a protocol of sequential pairs labels the
    /// places A and B unless the question names them.
    pub(crate) fn pairs_and_preferences(
        &mut self,
        raw: &RawProtocol,
        sets: &[StimulusSet],
        questions: &mut [Question],
        timeline: &crate::texts::Timeline,
    ) {
        let paired: Vec<&StimulusSet> = sets.iter().filter(|s| s.pairs.is_some()).collect();
        let preference = questions.iter().position(|q| q.preference.is_some());
        let raw_question = |id: &str| {
            raw.questions
                .get_ref()
                .iter()
                .find(|q| q.id.get_ref() == id)
        };
        match (paired.first(), preference) {
            (None, None) => return,
            (None, Some(q)) => {
                if let Some(rq) = raw_question(&questions[q].id) {
                    self.error(
                        rq.kind.span(),
                        format!("question `{}` is a preference, but no stimulus set presents pairs", questions[q].id),
                        Some("add [stimulus_sets.pairs] to the sets it compares, or make it another kind".to_owned()),
                    );
                }
                return;
            }
            (Some(set), None) => {
                if let Some(rs) = raw
                    .stimulus_sets
                    .get_ref()
                    .iter()
                    .find(|r| r.id.get_ref() == &set.id)
                    && let Some(pairs) = &rs.pairs
                {
                    self.error(
                        pairs.span(),
                        format!("stimulus set `{}` presents pairs, but no question asks which member is preferred", set.id),
                        Some("add a [[questions]] table with kind = \"preference\"".to_owned()),
                    );
                }
                return;
            }
            (Some(_), Some(_)) => {}
        }
        let single: Vec<&str> = sets
            .iter()
            .filter(|s| s.pairs.is_none())
            .map(|s| s.id.as_str())
            .collect();
        if !single.is_empty()
            && let Some(rs) = raw
                .stimulus_sets
                .get_ref()
                .iter()
                .find(|r| r.id.get_ref() == single[0])
        {
            self.error(
                rs.id.span(),
                format!(
                    "stimulus set `{}` shows one stimulus, but the protocol's other sets present pairs (a session is paired or single throughout)",
                    single[0]
                ),
                Some("give it [stimulus_sets.pairs] (identical = true for catch trials of a stimulus against itself), or run it as a study of its own".to_owned()),
            );
        }
        for set in &paired {
            let Some(Layout::Sequential { .. }) = set.pairs.as_ref().map(|p| p.layout) else {
                continue;
            };
            let Some(span) = raw
                .stimulus_sets
                .get_ref()
                .iter()
                .find(|r| r.id.get_ref() == &set.id)
                .and_then(|r| r.pairs.as_ref())
                .map(Spanned::span)
            else {
                continue;
            };
            let clips = set.files.values().any(|t| crate::model::is_clip_path(&t.0));
            if !clips && timeline.stimulus_s.is_none() {
                self.error(
                    span.clone(),
                    format!("stimulus set `{}` shows its image pairs one after the other, but an image has no length of its own", set.id),
                    Some("set [timeline] stimulus_ms, how long each member shows".to_owned()),
                );
            }
            if clips && timeline.clip == crate::texts::ClipPlayback::Loop {
                self.error(
                    span,
                    format!("stimulus set `{}` shows its clips one after the other, so they cannot loop", set.id),
                    Some("remove [timeline] clip = \"loop\", or show the pairs side by side".to_owned()),
                );
            }
        }
        let sequential = paired.iter().all(|s| {
            s.pairs
                .as_ref()
                .is_some_and(|p| matches!(p.layout, Layout::Sequential { .. }))
        });
        for question in questions.iter_mut().filter(|q| q.preference.is_some()) {
            let named = raw_question(&question.id).and_then(|r| r.labels.as_ref());
            if let (true, crate::model::QuestionKind::Choice { options, .. }) =
                (sequential, &mut question.kind)
            {
                for (option, label) in options.iter_mut().zip(["A", "B"]) {
                    let given = named.is_some_and(|labels| {
                        labels.get_ref().keys().any(|k| k.get_ref() == &option.name)
                    });
                    if !given {
                        label.clone_into(&mut option.label);
                    }
                }
            }
        }
    }
}

impl Validator<'_> {
    /// A preference question's `[[simulation.measures]]`: `worth` per compared level,
    /// `position_bias`, `tie_share` (only where no preference is offered), `answer_s`.
    pub(crate) fn preference_measure(
        &mut self,
        raw: &Spanned<RawMeasure>,
        question: usize,
        protocol: &Protocol,
        continue_s: f64,
        context: &str,
    ) -> Option<Measure> {
        let m = raw.get_ref();
        for (field, name) in [
            (m.mean.as_ref().map(Spanned::span), "mean"),
            (m.effects.as_ref().map(Spanned::span), "effects"),
            (
                m.participant_noise.as_ref().map(Spanned::span),
                "participant_noise",
            ),
            (m.trial_noise.as_ref().map(Spanned::span), "trial_noise"),
            (m.sd.as_ref().map(Spanned::span), "sd"),
            (m.correlation.as_ref().map(Spanned::span), "correlation"),
            (m.confusions.as_ref().map(Spanned::span), "confusions"),
        ] {
            if let Some(span) = field {
                self.error(
                    span,
                    format!("{context}: a preference is simulated by `worth`, `position_bias` and `tie_share`, not `{name}`"),
                    Some("worth = { <level> = <Bradley–Terry scale value> } per compared level (0 where not named)".to_owned()),
                );
            }
        }
        // The compared levels of every paired set.
        let mut levels: Vec<&str> = Vec::new();
        for set in &protocol.stimulus_sets {
            if let Some(Comparison::Levels { levels: l, .. }) =
                set.pairs.as_ref().map(|p| &p.comparison)
            {
                for level in l {
                    if !levels.contains(&level.as_str()) {
                        levels.push(level);
                    }
                }
            }
        }
        let mut worth = std::collections::BTreeMap::new();
        for (level, value) in m.worth.iter().flat_map(|w| w.get_ref()) {
            if !levels.contains(&level.get_ref().as_str()) {
                self.undeclared(level, "compared level", "the paired sets", &levels);
                continue;
            }
            if !value.get_ref().is_finite() || value.get_ref().abs() > 50.0 {
                self.error(
                    value.span(),
                    format!(
                        "{context}: worth {} is not a log-odds value within ±50",
                        value.get_ref()
                    ),
                    None,
                );
                continue;
            }
            worth.insert(level.get_ref().clone(), *value.get_ref());
        }
        let position_bias = m.position_bias.as_ref().map_or(0.0, |b| *b.get_ref());
        if !position_bias.is_finite() || position_bias.abs() > 50.0 {
            let span = m.position_bias.as_ref().map_or(raw.span(), Spanned::span);
            self.error(
                span,
                format!(
                    "{context}: position_bias {position_bias} is not a log-odds value within ±50"
                ),
                None,
            );
        }
        let offers_tie = protocol.questions[question]
            .preference
            .as_ref()
            .is_some_and(|p| p.tie);
        let tie_share = match &m.tie_share {
            None => 0.0,
            Some(share) if !offers_tie => {
                self.error(
                    share.span(),
                    format!("{context}: tie_share, but the question offers no \"no preference\""),
                    Some("set tie = true on the question, or remove tie_share".to_owned()),
                );
                0.0
            }
            Some(share) if !(0.0..1.0).contains(share.get_ref()) => {
                self.error(
                    share.span(),
                    format!(
                        "{context}: tie_share is a probability below 1, found {}",
                        share.get_ref()
                    ),
                    None,
                );
                0.0
            }
            Some(share) => *share.get_ref(),
        };
        let default_at = default_answer_s(question, protocol.questions.len(), continue_s);
        let answer_s = self.seconds(&m.answer_s, "answer_s", default_at);
        Some(Measure {
            question,
            mean: None,
            effects: Vec::new(),
            participant_noise: Noise::None,
            trial_noise: Noise::None,
            confusions: std::collections::BTreeMap::new(),
            answer_s,
            preference: Some(PreferenceModel {
                worth,
                position_bias,
                tie_share,
            }),
        })
    }
}

impl Validator<'_> {
    /// The attention check's sets of a paired protocol: catch pairs whose answer is known — a
    /// known-better level (`better`), or a stimulus against itself where "no preference" is
    /// offered.
    pub(crate) fn catch_sets(&mut self, sets: &[Str], protocol: &Protocol, question: &str) {
        let offers_tie = protocol
            .question(question)
            .and_then(|q| q.preference.as_ref())
            .is_some_and(|p| p.tie);
        for set in sets {
            let Some(pairs) = protocol
                .stimulus_set(set.get_ref())
                .and_then(|s| s.pairs.as_ref())
            else {
                continue; // an undeclared set is reported with the main sets
            };
            match &pairs.comparison {
                Comparison::Levels { better: Some(_), .. } => {}
                Comparison::Identical if offers_tie => {}
                Comparison::Identical => self.error(
                    set.span(),
                    format!("check set `{}` shows each stimulus against itself, but `{question}` offers no \"no preference\", so no answer is known right", set.get_ref()),
                    Some(format!("set tie = true on question `{question}`")),
                ),
                Comparison::Levels { .. } => self.error(
                    set.span(),
                    format!("check set `{}` compares levels with no known-better one, so its answers are not known", set.get_ref()),
                    Some("give its pairs better = \"<level>\", or check with a set of identical pairs".to_owned()),
                ),
            }
        }
    }
}
