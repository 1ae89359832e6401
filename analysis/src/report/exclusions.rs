//! The `[exclusions]` rules on each participant's main trials — attention checks (a scored
//! choice, or a paired protocol's catch pairs), response-time bounds, the answered share,
//! straight-lining — for the report's trials and a power analysis's simulated ones alike.

use std::collections::BTreeMap;

use protocols::Protocol;

use super::ExcludedParticipant;
use super::trials::Trial;

fn percent(x: f64) -> String {
    format!("{:.0} %", 100.0 * x)
}

/// What the `[exclusions]` rules read of one main trial: a report's [`Trial`], or a power
/// analysis's simulated trial (which has no strings to spare).
pub(crate) trait ExclusionFacts {
    fn stimulus_set(&self) -> &str;
    /// 1/0 for a choice scored against a factor, `None` when unanswered or unscored.
    fn correct(&self, question: usize) -> Option<f64>;
    /// A scale's or slider's answer.
    fn value(&self, question: usize) -> Option<f64>;
    fn first_rt_s(&self) -> Option<f64>;
    /// Every required question answered.
    fn answered(&self) -> bool;
}

impl ExclusionFacts for &Trial {
    fn stimulus_set(&self) -> &str {
        &self.stimulus_set
    }
    fn correct(&self, question: usize) -> Option<f64> {
        self.correct[question]
    }
    fn value(&self, question: usize) -> Option<f64> {
        self.values[question]
    }
    fn first_rt_s(&self) -> Option<f64> {
        self.first_rt_s
    }
    fn answered(&self) -> bool {
        self.answered
    }
}

/// The protocol's `[exclusions]` over the main trials: who is left out and why (every reason
/// that applies, in the rules' order), and which trials fall outside the response-time bounds.
pub(super) fn exclusions(
    protocol: &Protocol,
    main: &[&Trial],
) -> (Vec<ExcludedParticipant>, Vec<bool>) {
    let mut by_participant: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
    for (i, t) in main.iter().enumerate() {
        by_participant
            .entry(t.participant.as_str())
            .or_default()
            .push(i);
    }
    let mut rt_outside = vec![false; main.len()];
    let mut excluded = Vec::new();
    for (participant, rows) in &by_participant {
        let trials: Vec<&Trial> = rows.iter().map(|&i| main[i]).collect();
        let (reasons, outside) = participant_exclusion(protocol, &trials);
        for (&i, outside) in rows.iter().zip(outside) {
            rt_outside[i] = outside;
        }
        if !reasons.is_empty() {
            excluded.push(ExcludedParticipant {
                participant: (*participant).to_owned(),
                reasons,
            });
        }
    }
    (excluded, rt_outside)
}

/// The `[exclusions]` rules on one participant's main trials: every reason that applies (none:
/// kept), and per trial whether its response time falls outside the bounds.
pub(crate) fn participant_exclusion<T: ExclusionFacts>(
    protocol: &Protocol,
    rows: &[T],
) -> (Vec<String>, Vec<bool>) {
    let rules = &protocol.report.exclusions;
    let mut rt_outside = vec![false; rows.len()];
    let mut why = Vec::new();
    if let Some(rule) = &rules.attention
        && let Some(q) = protocol
            .questions
            .iter()
            .position(|q| q.id == rule.question)
    {
        let checks: Vec<&T> = rows
            .iter()
            .filter(|t| rule.sets.iter().any(|s| s == t.stimulus_set()))
            .collect();
        // An unanswered check counts as failed: attention is what it checks.
        let right = checks.iter().filter(|t| t.correct(q) == Some(1.0)).count();
        if !checks.is_empty() {
            let accuracy = right as f64 / checks.len() as f64;
            if accuracy < rule.min_accuracy {
                why.push(format!(
                    "attention checks: {right} of {} correct ({}), below {}",
                    checks.len(),
                    percent(accuracy),
                    percent(rule.min_accuracy)
                ));
            }
        }
    }
    if let Some(rule) = &rules.response_time {
        let mut timed = 0;
        let mut outside = 0;
        for (t, flag) in rows.iter().zip(&mut rt_outside) {
            if let Some(rt) = t.first_rt_s() {
                timed += 1;
                if rt < rule.min_s || rt > rule.max_s {
                    outside += 1;
                    *flag = true;
                }
            }
        }
        if timed > 0 {
            let share = outside as f64 / timed as f64;
            if share > rule.max_share_outside {
                why.push(format!(
                    "response times: {outside} of {timed} answered trials outside {}–{} s ({}), more than {}",
                    rule.min_s,
                    rule.max_s,
                    percent(share),
                    percent(rule.max_share_outside)
                ));
            }
        }
    }
    if let Some(min) = rules.min_answered_share {
        let answered = rows.iter().filter(|t| t.answered()).count();
        let share = answered as f64 / rows.len() as f64;
        if share < min {
            why.push(format!(
                "answered {answered} of {} main trials ({}), fewer than {}",
                rows.len(),
                percent(share),
                percent(min)
            ));
        }
    }
    if let Some(max) = rules.straight_lining_max_share {
        for (q, question) in protocol.questions.iter().enumerate() {
            if !matches!(question.kind, protocols::model::QuestionKind::Scale { .. }) {
                continue;
            }
            let mut points: BTreeMap<i64, usize> = BTreeMap::new();
            let mut answered = 0;
            for t in rows {
                if let Some(v) = t.value(q) {
                    *points.entry(v as i64).or_default() += 1;
                    answered += 1;
                }
            }
            if let Some((point, count)) = points.iter().max_by_key(|(_, c)| **c)
                && answered > 0
            {
                let share = *count as f64 / answered as f64;
                if share > max {
                    why.push(format!(
                        "straight-lining: `{}` = {point} on {count} of {answered} trials ({}), more than {}",
                        question.id,
                        percent(share),
                        percent(max)
                    ));
                }
            }
        }
    }
    (why, rt_outside)
}
