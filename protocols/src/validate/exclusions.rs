//! `[exclusions]`: attention checks, response-time bounds, the answered share, straight-lining.

use toml::Spanned;

use crate::analyses::{AttentionRule, Exclusions, ResponseTimeRule};
use crate::format::RawExclusions;
use crate::model::{Protocol, QuestionKind};

use super::Validator;

impl Validator<'_> {
    /// A share in [0, 1].
    pub(crate) fn share(&mut self, value: &Spanned<f64>, what: &str) -> f64 {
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

    pub(crate) fn exclusions(&mut self, raw: &RawExclusions, protocol: &Protocol) -> Exclusions {
        let mut out = Exclusions::default();
        if let Some(a) = &raw.attention {
            let a_span = a.span();
            let a = a.get_ref();
            let main: Vec<&str> = protocol.main.sets.iter().map(String::as_str).collect();
            // Paired trials are checked by their preference: catch pairs' answers are known.
            let preference = protocol
                .questions
                .iter()
                .find(|q| {
                    q.preference.is_some()
                        && a.question
                            .as_ref()
                            .is_none_or(|given| given.get_ref() == &q.id)
                })
                .map(|q| q.id.clone());
            let question = match preference {
                Some(id) => {
                    self.catch_sets(a.sets.get_ref(), protocol, &id);
                    Some(id)
                }
                None => self.scored_question(
                    a.question.as_ref(),
                    a_span.clone(),
                    protocol,
                    "the attention check",
                ),
            };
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
}
