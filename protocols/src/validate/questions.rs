//! `[[questions]]`: choices (options, labels, order, keys, scoring), scales and sliders, the
//! keys no two questions share.

use std::collections::BTreeMap;
use std::ops::Range;

use toml::Spanned;

use crate::diagnostic::{short_list, suggestion_help};
use crate::format::{RawQuestion, Str};
use crate::level::Level;
use crate::model::{Factor, KEY_NAMES, OptionOrder, Question, QuestionKind};
use crate::pairs::{PLACES, Preference, TIE};

use super::{MAX_SCALE_POINTS, Validator};

impl Validator<'_> {
    pub(crate) fn questions(
        &mut self,
        raw: &Spanned<Vec<RawQuestion>>,
        factors: &[Factor],
    ) -> Vec<Question> {
        if raw.get_ref().is_empty() {
            self.error(
                raw.span(),
                "the protocol asks no questions",
                Some("add [[questions]] tables".to_owned()),
            );
        }
        let mut out: Vec<Question> = Vec::new();
        for q in raw.get_ref() {
            if !self.identifier(&q.id, "question id") {
                continue;
            }
            if out.iter().any(|o| &o.id == q.id.get_ref()) {
                self.error(
                    q.id.span(),
                    format!("duplicate question `{}`", q.id.get_ref()),
                    None,
                );
                continue;
            }
            if let Some(question) = self.question(q, factors) {
                out.push(question);
            }
        }
        self.keys_across_questions(raw.get_ref(), &out);
        out
    }

    /// A key answers one question: no key bound in two questions, and no digit 1–9 bound by
    /// one question while another takes the default digits.
    pub(crate) fn keys_across_questions(&mut self, raw: &[RawQuestion], questions: &[Question]) {
        let digits_taken = questions.iter().find(|q| q.takes_default_digits());
        let mut bound: BTreeMap<String, String> = BTreeMap::new();
        for q in questions {
            let Some(keys) = raw
                .iter()
                .find(|r| r.id.get_ref() == &q.id)
                .and_then(|r| r.keys.as_ref())
            else {
                continue;
            };
            for key in keys.get_ref().values() {
                let name = key.get_ref().to_lowercase();
                if let Some(other) = bound.get(&name).filter(|other| **other != q.id) {
                    self.error(
                        key.span(),
                        format!(
                            "key `{name}` is bound by questions `{other}` and `{}`",
                            q.id
                        ),
                        Some("each key answers one question".to_owned()),
                    );
                    continue;
                }
                let digit = name.len() == 1 && ("1"..="9").contains(&name.as_str());
                if let Some(taker) = digits_taken.filter(|taker| digit && taker.id != q.id) {
                    self.error(
                        key.span(),
                        format!(
                            "key `{name}` is bound by question `{}`, but question `{}` answers digits 1–9 by default",
                            q.id, taker.id
                        ),
                        Some(format!("give `{}` keys of its own, or bind `{}` to a letter", taker.id, q.id)),
                    );
                    continue;
                }
                bound.insert(name, q.id.clone());
            }
        }
    }

    pub(crate) fn forbid<T>(&mut self, field: &Option<Spanned<T>>, name: &str, kind: &str) {
        if let Some(v) = field {
            self.error(
                v.span(),
                format!("`{name}` does not apply to a {kind} question"),
                None,
            );
        }
    }

    pub(crate) fn question(&mut self, q: &RawQuestion, factors: &[Factor]) -> Option<Question> {
        let context = format!("question `{}`", q.id.get_ref());
        let kind_name = q.kind.get_ref().as_str();
        const KINDS: [&str; 4] = ["choice", "scale", "slider", "preference"];
        if !KINDS.contains(&kind_name) {
            self.error(
                q.kind.span(),
                format!("unknown question kind `{kind_name}`"),
                Some(suggestion_help(kind_name, &KINDS)),
            );
            return None;
        }
        if kind_name == "preference" {
            self.needs_format_2(&Some(q.kind.clone()), "kind = \"preference\"");
        } else {
            self.forbid(&q.tie, "tie", kind_name);
            self.forbid(&q.level_column, "level_column", kind_name);
        }
        if kind_name == "slider" && self.format_version < 2 {
            self.needs_format_2(&Some(q.kind.clone()), "kind = \"slider\"");
        }
        self.needs_format_2(&q.rt_column, "rt_column");
        self.needs_format_2(&q.required, "required");
        self.needs_format_2(&q.order, "order");
        self.needs_format_2(&q.correct_column, "correct_column");
        self.needs_format_2(&q.keys, "keys");
        let id = q.id.get_ref().clone();
        let mut preference = None;
        let kind = match kind_name {
            "choice" => self.choice(q, factors, &context)?,
            "scale" => self.scale(q, &context)?,
            "preference" => {
                let (kind, spec) = self.preference(q, &context)?;
                preference = Some(spec);
                kind
            }
            _ => self.slider(q, &context)?,
        };
        Some(Question {
            column: q
                .column
                .as_ref()
                .map_or_else(|| id.clone(), |c| c.get_ref().clone()),
            rt_column: q.rt_column.as_ref().map_or_else(
                || self.default_rt_column(&id, &kind, q.column.as_ref()),
                |c| c.get_ref().clone(),
            ),
            required: q.required.as_ref().is_none_or(|r| *r.get_ref()),
            prompt: q.prompt.get_ref().clone(),
            preference,
            id,
            kind,
        })
    }

    /// A preference: a choice among the pair's places `a`, `b` (and `tie` with `tie = true`),
    /// in that order, labelled "Left" / "Right" / "No preference" unless `labels` say
    /// otherwise (sequential pairs default to "A" / "B" once the sets are known), answered by
    /// ← → (↓ for no preference) and by 1 2 (3) unless `keys` say otherwise.
    pub(crate) fn preference(
        &mut self,
        q: &RawQuestion,
        context: &str,
    ) -> Option<(QuestionKind, Preference)> {
        self.forbid(&q.min, "min", "preference");
        self.forbid(&q.max, "max", "preference");
        self.forbid(&q.min_label, "min_label", "preference");
        self.forbid(&q.max_label, "max_label", "preference");
        self.forbid(&q.correct_factor, "correct_factor", "preference");
        self.forbid(&q.correct_column, "correct_column", "preference");
        self.forbid(&q.order, "order", "preference");
        if let Some(options) = &q.options {
            self.error(
                options.span(),
                format!("{context} is a preference: its options are the pair's places"),
                Some("remove `options`; `tie = true` adds \"no preference\", `labels = { a = \"…\", b = \"…\", tie = \"…\" }` names them".to_owned()),
            );
        }
        let tie = q.tie.as_ref().is_some_and(|t| *t.get_ref());
        let mut names: Vec<&str> = PLACES.to_vec();
        if tie {
            names.push(TIE);
        }
        let mut options: Vec<Level> = names
            .iter()
            .zip(["Left", "Right", "No preference"])
            .map(|(name, label)| Level {
                name: (*name).to_owned(),
                label: label.to_owned(),
            })
            .collect();
        if let Some(labels) = &q.labels {
            for (key, value) in labels.get_ref() {
                match options.iter_mut().find(|o| &o.name == key.get_ref()) {
                    Some(option) => option.label = value.get_ref().clone(),
                    None => self.undeclared(key, "option", q.id.get_ref(), &names),
                }
            }
        }
        let mut keys = self.keys(q, context, |name| {
            names.contains(&name).then(|| name.to_owned())
        });
        if q.keys.is_none() {
            keys = names
                .iter()
                .zip(["left", "right", "down"])
                .map(|(name, key)| ((*name).to_owned(), key.to_owned()))
                .collect();
        }
        let level_column = q.level_column.as_ref().map_or_else(
            || format!("{}_level", q.id.get_ref()),
            |c| c.get_ref().clone(),
        );
        Some((
            QuestionKind::Choice {
                options,
                order: OptionOrder::Fixed,
                correct_factor: None,
                correct_column: None,
                keys,
            },
            Preference { tie, level_column },
        ))
    }

    /// `rt_<id>_s`; in format 1, whose record had fixed columns, the names it wrote:
    /// `rt_choice_s` for the choice, `rt_<column without "rating_">_s` for a scale.
    pub(crate) fn default_rt_column(
        &self,
        id: &str,
        kind: &QuestionKind,
        column: Option<&Str>,
    ) -> String {
        if self.format_version >= 2 {
            return format!("rt_{id}_s");
        }
        match (kind, column) {
            (QuestionKind::Choice { .. }, _) => "rt_choice_s".to_owned(),
            (_, Some(column)) => {
                let column = column.get_ref();
                format!("rt_{}_s", column.strip_prefix("rating_").unwrap_or(column))
            }
            _ => format!("rt_{id}_s"),
        }
    }

    pub(crate) fn choice(
        &mut self,
        q: &RawQuestion,
        factors: &[Factor],
        context: &str,
    ) -> Option<QuestionKind> {
        self.forbid(&q.min, "min", "choice");
        self.forbid(&q.max, "max", "choice");
        self.forbid(&q.min_label, "min_label", "choice");
        self.forbid(&q.max_label, "max_label", "choice");
        let Some(options) = &q.options else {
            self.error(
                q.kind.span(),
                format!("{context} is a choice but has no `options`"),
                Some("e.g. options = [\"yes\", \"no\"]".to_owned()),
            );
            return None;
        };
        let options_levels = self.levels(q.id.get_ref(), options, q.labels.as_ref(), 2);
        let correct_factor = match &q.correct_factor {
            None => None,
            Some(name) => {
                let factor = self.factor_ref(name, factors, context)?;
                let missing: Vec<&str> = factor
                    .level_names()
                    .filter(|l| !options_levels.iter().any(|o| o.name == *l))
                    .collect();
                if !missing.is_empty() {
                    self.error(options.span(), format!("{context} is scored against `{}`, but its options lack the level(s) {}", factor.name, short_list(&missing)), Some("every level of the scored factor must be an option".to_owned()));
                }
                Some(factor.name.clone())
            }
        };
        if correct_factor.is_none()
            && let Some(column) = &q.correct_column
        {
            self.error(
                column.span(),
                format!("{context} has a correct_column but no correct_factor to score against"),
                Some("add correct_factor = \"<factor>\", or remove correct_column".to_owned()),
            );
        }
        let order = match q.order.as_ref().map(|o| (o.get_ref().as_str(), o.span())) {
            None | Some(("fixed", _)) => OptionOrder::Fixed,
            Some(("shuffle", _)) => OptionOrder::Shuffle,
            Some((other, span)) => {
                self.error(
                    span,
                    format!("unknown option order `{other}`"),
                    Some(suggestion_help(other, &["fixed", "shuffle"])),
                );
                OptionOrder::Fixed
            }
        };
        let names: Vec<String> = options_levels.iter().map(|o| o.name.clone()).collect();
        let keys = self.keys(q, context, |name| {
            names.iter().any(|n| n == name).then(|| name.to_owned())
        });
        Some(QuestionKind::Choice {
            correct_column: correct_factor.as_ref().map(|_| {
                q.correct_column.as_ref().map_or_else(
                    // Format 1 had one scored choice and one correctness column.
                    || match self.format_version {
                        1 => "correct".to_owned(),
                        _ => format!("{}_correct", q.id.get_ref()),
                    },
                    |c| c.get_ref().clone(),
                )
            }),
            options: options_levels,
            order,
            correct_factor,
            keys,
        })
    }

    /// `keys = { <option or point> = "<key>" }`: each target known (`parse` gives its stored
    /// form), each key a known key name, no key twice in the question.
    pub(crate) fn keys<T: Ord>(
        &mut self,
        q: &RawQuestion,
        context: &str,
        parse: impl Fn(&str) -> Option<T>,
    ) -> BTreeMap<T, String> {
        let mut out = BTreeMap::new();
        let Some(keys) = &q.keys else {
            return out;
        };
        let mut used: BTreeMap<String, Range<usize>> = BTreeMap::new();
        for (target, key) in keys.get_ref() {
            let Some(parsed) = parse(target.get_ref()) else {
                self.error(
                    target.span(),
                    format!(
                        "{context} gives a key to `{}`, which is not one of its answers",
                        target.get_ref()
                    ),
                    Some("name an option (choice) or a point of the scale".to_owned()),
                );
                continue;
            };
            let name = key.get_ref().to_lowercase();
            if !KEY_NAMES.contains(&name.as_str()) {
                self.error(
                    key.span(),
                    format!("unknown key `{}`", key.get_ref()),
                    Some(format!(
                        "{} (letters, digits, space, f1–f12, arrows; Enter and Escape belong to the session)",
                        suggestion_help(&name, KEY_NAMES)
                    )),
                );
                continue;
            }
            if let Some(first) = used.get(&name) {
                let line = self.line_of(first);
                self.error(
                    key.span(),
                    format!("key `{name}` answers two things in {context}"),
                    Some(format!("it is already given on line {line}")),
                );
                continue;
            }
            if out.contains_key(&parsed) {
                self.error(
                    target.span(),
                    format!("{context} gives `{}` a second key", target.get_ref()),
                    Some("each option or point gets one key".to_owned()),
                );
                continue;
            }
            used.insert(name.clone(), key.span());
            out.insert(parsed, name);
        }
        out
    }

    /// The `min`/`max`/anchor labels a scale and a slider share.
    pub(crate) fn range(
        &mut self,
        q: &RawQuestion,
        context: &str,
    ) -> Option<(f64, f64, String, String)> {
        self.forbid(&q.options, "options", q.kind.get_ref());
        self.forbid(&q.correct_factor, "correct_factor", q.kind.get_ref());
        self.forbid(&q.correct_column, "correct_column", q.kind.get_ref());
        self.forbid(&q.labels, "labels", q.kind.get_ref());
        self.forbid(&q.order, "order", q.kind.get_ref());
        let (Some(min), Some(max)) = (&q.min, &q.max) else {
            self.error(
                q.kind.span(),
                format!(
                    "{context} is a {} and needs both `min` and `max`",
                    q.kind.get_ref()
                ),
                Some("e.g. min = 1, max = 7".to_owned()),
            );
            return None;
        };
        for bound in [min, max] {
            if !bound.get_ref().is_finite() {
                self.error(
                    bound.span(),
                    format!("{context}: `{}` is not a finite number", bound.get_ref()),
                    None,
                );
                return None;
            }
        }
        if min.get_ref() >= max.get_ref() {
            self.error(
                min.span(),
                format!(
                    "{} min ({}) must be less than max ({})",
                    q.kind.get_ref(),
                    min.get_ref(),
                    max.get_ref()
                ),
                Some("e.g. min = 1, max = 7".to_owned()),
            );
            return None;
        }
        let label = |l: &Option<Str>| l.as_ref().map(|s| s.get_ref().clone());
        let (Some(min_label), Some(max_label)) = (label(&q.min_label), label(&q.max_label)) else {
            self.error(
                q.kind.span(),
                format!("{context} needs anchor labels `min_label` and `max_label`"),
                Some("e.g. min_label = \"Not at all\", max_label = \"Extremely\"".to_owned()),
            );
            return None;
        };
        Some((*min.get_ref(), *max.get_ref(), min_label, max_label))
    }

    pub(crate) fn scale(&mut self, q: &RawQuestion, context: &str) -> Option<QuestionKind> {
        let (min, max, min_label, max_label) = self.range(q, context)?;
        let mut integers = Vec::new();
        for (value, bound) in [(min, &q.min), (max, &q.max)] {
            // Points are whole numbers small enough to be buttons; f64 holds them exactly.
            if value.fract() != 0.0 || value.abs() > 1e9 {
                let span = bound.as_ref().map_or(0..0, Spanned::span);
                self.error(
                    span,
                    format!("{context}: a scale's ends are whole numbers, found {value}"),
                    Some("use kind = \"slider\" for a continuous answer".to_owned()),
                );
                return None;
            }
            integers.push(value as i64);
        }
        let (min, max) = (integers[0], integers[1]);
        if max - min + 1 > MAX_SCALE_POINTS {
            self.error(
                q.max.as_ref().map_or(0..0, Spanned::span),
                format!(
                    "{context} has {} points; a scale has at most {MAX_SCALE_POINTS} (each is a button)",
                    max - min + 1
                ),
                Some("use kind = \"slider\" for a fine-grained answer".to_owned()),
            );
            return None;
        }
        let keys = self.keys(q, context, |point| {
            point
                .trim()
                .parse::<i64>()
                .ok()
                .filter(|p| (min..=max).contains(p))
        });
        Some(QuestionKind::Scale {
            min,
            max,
            min_label,
            max_label,
            keys,
        })
    }

    pub(crate) fn slider(&mut self, q: &RawQuestion, context: &str) -> Option<QuestionKind> {
        self.forbid(&q.keys, "keys", "slider");
        let (min, max, min_label, max_label) = self.range(q, context)?;
        for (value, bound) in [(min, &q.min), (max, &q.max)] {
            // Within ±1e9 the positions a pointer gives are finite and distinct.
            if value.abs() > 1e9 {
                self.error(
                    bound.as_ref().map_or(0..0, Spanned::span),
                    format!("{context}: a slider's ends must lie within ±1e9, found {value}"),
                    Some("rescale the slider, e.g. min = 0, max = 100".to_owned()),
                );
                return None;
            }
        }
        Some(QuestionKind::Slider {
            min,
            max,
            min_label,
            max_label,
        })
    }
}
