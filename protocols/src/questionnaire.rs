//! Questionnaires: pages of fields a participant fills in once per session, before or after
//! the trials (demographics, a debrief) — `[[questionnaires]]` in the protocol (format 2).
//!
//! ```toml
//! [[questionnaires]]
//! id = "demographics"
//! when = "before"            # or "after" the trials
//! title = "About you"
//! fields = [
//!   { id = "age", kind = "number", prompt = "Age (years)", min = 18, max = 99, integer = true },
//!   { id = "sex", kind = "choice", prompt = "Sex", options = ["female", "male", "other", "not_said"] },
//!   { id = "languages", kind = "multiple", prompt = "Languages you speak", options = ["en", "zh", "de"] },
//!   { id = "comments", kind = "text", prompt = "Anything else?", required = false },
//! ]
//! ```
//!
//! [`Field::check`] is the one validation of an entry, used by the session screen and by
//! simulated participants alike: a required field must be answered, a number must parse and
//! lie in its bounds, a choice must be an option, a text must fit its length. What is wrong is
//! said in the protocol's `[texts]` (`answer_required`, `not_a_number`, `whole_number`,
//! `number_range`, `too_long`), so in the lab's language.

use serde::{Deserialize, Serialize};

use crate::format::{Str, StrMap};
use crate::load::Validator;
use crate::model::Level;
use crate::texts::Texts;

/// `[[questionnaires]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawQuestionnaire {
    pub id: Str,
    pub when: Str,
    pub title: Option<Str>,
    pub fields: toml::Spanned<Vec<RawField>>,
}

/// One field of a questionnaire.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawField {
    pub id: Str,
    pub kind: Str,
    pub prompt: Str,
    pub required: Option<toml::Spanned<bool>>,
    pub options: Option<toml::Spanned<Vec<Str>>>,
    pub labels: Option<StrMap>,
    pub min: Option<toml::Spanned<f64>>,
    pub max: Option<toml::Spanned<f64>>,
    pub integer: Option<toml::Spanned<bool>>,
    pub max_chars: Option<toml::Spanned<i64>>,
}

/// When a questionnaire is shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum When {
    /// After the consent, before the instructions.
    Before,
    /// After the last trial, before the end screen.
    After,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Questionnaire {
    pub id: String,
    pub when: When,
    /// The page's heading.
    pub title: String,
    pub fields: Vec<Field>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Field {
    /// Names its column in the questionnaire CSV and `participants.tsv`; unique across the
    /// protocol's questionnaires.
    pub id: String,
    pub prompt: String,
    pub required: bool,
    pub kind: FieldKind,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum FieldKind {
    /// A number in `min..=max`; whole numbers only with `integer`.
    Number { min: f64, max: f64, integer: bool },
    /// One of the options.
    Choice { options: Vec<Level> },
    /// Any number of the options.
    Multiple { options: Vec<Level> },
    /// Free text of at most `max_chars` characters (one line).
    Text { max_chars: usize },
}

/// The longest free-text answer unless a field says otherwise.
pub const DEFAULT_MAX_CHARS: usize = 1000;
/// Columns of the questionnaire CSV that no field may take.
pub const RESERVED_COLUMNS: &[&str] = &["participant_id", "session_id", "questionnaire_utc"];
/// Between the options of a multiple-choice answer in a CSV cell.
pub const MULTIPLE_SEPARATOR: char = ';';

/// What the participant entered in a field, before it is checked.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Entry {
    /// A number or a text field's text.
    Text(String),
    /// A choice: the option picked, if any.
    Choice(Option<String>),
    /// A multiple choice: the options ticked.
    Multiple(Vec<String>),
}

/// A checked answer.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Answer {
    Number(f64),
    Choice(String),
    Multiple(Vec<String>),
    Text(String),
}

impl Answer {
    /// The CSV cell: a number as written, options by name (several joined with `;`), text.
    pub fn to_cell(&self) -> String {
        match self {
            Answer::Number(x) => x.to_string(),
            Answer::Choice(option) => option.clone(),
            Answer::Multiple(options) => options.join(&MULTIPLE_SEPARATOR.to_string()),
            Answer::Text(text) => text.clone(),
        }
    }
}

impl Field {
    /// The entry as an answer (`None`: left empty, allowed for an optional field), or what is
    /// wrong with it, in the protocol's words for the participant (`texts`).
    pub fn check(&self, entry: &Entry, texts: &Texts) -> Result<Option<Answer>, String> {
        let empty = || {
            if self.required {
                Err(texts.answer_required.clone())
            } else {
                Ok(None)
            }
        };
        match (&self.kind, entry) {
            (FieldKind::Number { min, max, integer }, Entry::Text(text)) => {
                let text = text.trim();
                if text.is_empty() {
                    return empty();
                }
                let Some(x) = text
                    .replace(',', ".")
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                else {
                    return Err(texts.not_a_number.replace("{value}", text));
                };
                if *integer && x.fract() != 0.0 {
                    return Err(texts.whole_number.clone());
                }
                if x < *min || x > *max {
                    return Err(texts
                        .number_range
                        .replace("{min}", &min.to_string())
                        .replace("{max}", &max.to_string()));
                }
                Ok(Some(Answer::Number(x)))
            }
            (FieldKind::Choice { options }, Entry::Choice(choice)) => match choice {
                None => empty(),
                Some(c) if options.iter().any(|o| &o.name == c) => {
                    Ok(Some(Answer::Choice(c.clone())))
                }
                Some(c) => Err(format!("`{c}` is not one of the options.")),
            },
            (FieldKind::Multiple { options }, Entry::Multiple(chosen)) => {
                if chosen.is_empty() {
                    return empty();
                }
                if let Some(c) = chosen
                    .iter()
                    .find(|c| !options.iter().any(|o| &o.name == *c))
                {
                    return Err(format!("`{c}` is not one of the options."));
                }
                // In the declared order, each once.
                let ordered = options
                    .iter()
                    .filter(|o| chosen.contains(&o.name))
                    .map(|o| o.name.clone())
                    .collect();
                Ok(Some(Answer::Multiple(ordered)))
            }
            (FieldKind::Text { max_chars }, Entry::Text(text)) => {
                let text = text.trim();
                if text.is_empty() {
                    return empty();
                }
                let length = text.chars().count();
                if length > *max_chars {
                    return Err(texts
                        .too_long
                        .replace("{max}", &max_chars.to_string())
                        .replace("{length}", &length.to_string()));
                }
                Ok(Some(Answer::Text(text.replace(['\n', '\r', '\t'], " "))))
            }
            _ => Err("This answer does not fit the question.".to_owned()),
        }
    }

    /// An empty entry of the field's kind.
    pub fn empty_entry(&self) -> Entry {
        match &self.kind {
            FieldKind::Number { .. } | FieldKind::Text { .. } => Entry::Text(String::new()),
            FieldKind::Choice { .. } => Entry::Choice(None),
            FieldKind::Multiple { .. } => Entry::Multiple(Vec::new()),
        }
    }
}

impl Questionnaire {
    /// Checks every field's entry: all the answers, or per field (by index) what is wrong.
    pub fn check(
        &self,
        entries: &[Entry],
        texts: &Texts,
    ) -> Result<Vec<Option<Answer>>, Vec<(usize, String)>> {
        let mut answers = Vec::with_capacity(self.fields.len());
        let mut problems = Vec::new();
        for (i, field) in self.fields.iter().enumerate() {
            let entry = entries
                .get(i)
                .cloned()
                .unwrap_or_else(|| field.empty_entry());
            match field.check(&entry, texts) {
                Ok(answer) => answers.push(answer),
                Err(message) => problems.push((i, message)),
            }
        }
        if problems.is_empty() {
            Ok(answers)
        } else {
            Err(problems)
        }
    }
}

impl Validator<'_> {
    /// `[[questionnaires]]`: ids unique (field ids across every questionnaire, since each
    /// names a column), kinds known, each kind's keys and no others.
    pub(crate) fn questionnaires(
        &mut self,
        raw: Option<&toml::Spanned<Vec<RawQuestionnaire>>>,
    ) -> Vec<Questionnaire> {
        let Some(raw) = raw else {
            return Vec::new();
        };
        self.needs_format_2_at(Some(raw.span()), "[[questionnaires]]");
        let mut out: Vec<Questionnaire> = Vec::new();
        let mut field_ids: Vec<String> = Vec::new();
        for q in raw.get_ref() {
            if !self.identifier(&q.id, "questionnaire id") {
                continue;
            }
            if out.iter().any(|o| &o.id == q.id.get_ref()) {
                self.error(
                    q.id.span(),
                    format!("duplicate questionnaire `{}`", q.id.get_ref()),
                    None,
                );
                continue;
            }
            let when = match q.when.get_ref().as_str() {
                "before" => When::Before,
                "after" => When::After,
                other => {
                    self.error(
                        q.when.span(),
                        format!("unknown `when` = \"{other}\""),
                        Some("use \"before\" (after the consent) or \"after\" (after the last trial)".to_owned()),
                    );
                    continue;
                }
            };
            if q.fields.get_ref().is_empty() {
                self.error(
                    q.fields.span(),
                    format!("questionnaire `{}` has no fields", q.id.get_ref()),
                    Some("add fields = [{ id = …, kind = …, prompt = … }]".to_owned()),
                );
            }
            let mut fields = Vec::new();
            for f in q.fields.get_ref() {
                if !self.identifier(&f.id, "field id") {
                    continue;
                }
                let id = f.id.get_ref();
                if RESERVED_COLUMNS.contains(&id.as_str()) {
                    self.error(
                        f.id.span(),
                        format!(
                            "field id `{id}` names a column the questionnaire file has already"
                        ),
                        Some("choose another id".to_owned()),
                    );
                    continue;
                }
                if field_ids.contains(id) {
                    self.error(
                        f.id.span(),
                        format!("field `{id}` is declared twice"),
                        Some(
                            "field ids name columns: each is unique across the questionnaires"
                                .to_owned(),
                        ),
                    );
                    continue;
                }
                field_ids.push(id.clone());
                if let Some(field) = self.field(f) {
                    fields.push(field);
                }
            }
            out.push(Questionnaire {
                id: q.id.get_ref().clone(),
                when,
                title: q
                    .title
                    .as_ref()
                    .map_or_else(|| q.id.get_ref().clone(), |t| t.get_ref().clone()),
                fields,
            });
        }
        out
    }

    fn field(&mut self, f: &RawField) -> Option<Field> {
        let kind_name = f.kind.get_ref().as_str();
        let forbid = |this: &mut Self, present: Option<std::ops::Range<usize>>, key: &str| {
            if let Some(span) = present {
                this.error(
                    span,
                    format!("`{key}` does not apply to a {kind_name} field"),
                    None,
                );
            }
        };
        let options_span = f.options.as_ref().map(toml::Spanned::span);
        let labels_span = f.labels.as_ref().map(toml::Spanned::span);
        let number_spans = [
            (f.min.as_ref().map(toml::Spanned::span), "min"),
            (f.max.as_ref().map(toml::Spanned::span), "max"),
            (f.integer.as_ref().map(toml::Spanned::span), "integer"),
        ];
        let max_chars_span = f.max_chars.as_ref().map(toml::Spanned::span);
        let kind = match kind_name {
            "number" => {
                forbid(self, options_span, "options");
                forbid(self, labels_span, "labels");
                forbid(self, max_chars_span, "max_chars");
                let (Some(min), Some(max)) = (&f.min, &f.max) else {
                    self.error(
                        f.kind.span(),
                        format!("number field `{}` needs `min` and `max`", f.id.get_ref()),
                        Some("e.g. min = 18, max = 99".to_owned()),
                    );
                    return None;
                };
                if min.get_ref() >= max.get_ref() {
                    self.error(
                        max.span(),
                        format!(
                            "max = {} is not above min = {}",
                            max.get_ref(),
                            min.get_ref()
                        ),
                        None,
                    );
                    return None;
                }
                FieldKind::Number {
                    min: *min.get_ref(),
                    max: *max.get_ref(),
                    integer: f.integer.as_ref().is_some_and(|i| *i.get_ref()),
                }
            }
            "choice" | "multiple" => {
                for (span, key) in number_spans {
                    forbid(self, span, key);
                }
                forbid(self, max_chars_span, "max_chars");
                let Some(raw_options) = &f.options else {
                    self.error(
                        f.kind.span(),
                        format!("{kind_name} field `{}` needs `options`", f.id.get_ref()),
                        Some("e.g. options = [\"female\", \"male\", \"other\"]".to_owned()),
                    );
                    return None;
                };
                if raw_options.get_ref().len() < 2 {
                    self.error(
                        raw_options.span(),
                        "a choice needs at least two options",
                        None,
                    );
                    return None;
                }
                let mut options: Vec<Level> = Vec::new();
                for o in raw_options.get_ref() {
                    if !self.identifier(o, "option") {
                        return None;
                    }
                    if options.iter().any(|x| &x.name == o.get_ref()) {
                        self.error(
                            o.span(),
                            format!("option `{}` is listed twice", o.get_ref()),
                            None,
                        );
                        return None;
                    }
                    options.push(Level {
                        name: o.get_ref().clone(),
                        label: o.get_ref().clone(),
                    });
                }
                if let Some(labels) = &f.labels {
                    for (key, label) in labels.get_ref() {
                        match options.iter_mut().find(|o| &o.name == key.get_ref()) {
                            Some(option) => option.label = label.get_ref().clone(),
                            None => self.error(
                                key.span(),
                                format!("label for `{}`, which is not an option", key.get_ref()),
                                None,
                            ),
                        }
                    }
                }
                if kind_name == "choice" {
                    FieldKind::Choice { options }
                } else {
                    FieldKind::Multiple { options }
                }
            }
            "text" => {
                for (span, key) in number_spans {
                    forbid(self, span, key);
                }
                forbid(self, options_span, "options");
                forbid(self, labels_span, "labels");
                let max_chars = match &f.max_chars {
                    None => DEFAULT_MAX_CHARS,
                    Some(m) if (1..=100_000).contains(m.get_ref()) => *m.get_ref() as usize,
                    Some(m) => {
                        self.error(
                            m.span(),
                            format!("max_chars = {} is outside 1–100000", m.get_ref()),
                            None,
                        );
                        return None;
                    }
                };
                FieldKind::Text { max_chars }
            }
            other => {
                self.error(
                    f.kind.span(),
                    format!("unknown field kind `{other}`"),
                    Some("use number, choice, multiple or text".to_owned()),
                );
                return None;
            }
        };
        Some(Field {
            id: f.id.get_ref().clone(),
            prompt: f.prompt.get_ref().clone(),
            required: f.required.as_ref().is_none_or(|r| *r.get_ref()),
            kind,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn options(names: &[&str]) -> Vec<Level> {
        names
            .iter()
            .map(|n| Level {
                name: (*n).to_owned(),
                label: (*n).to_owned(),
            })
            .collect()
    }

    impl Field {
        fn check_default(&self, entry: &Entry) -> Result<Option<Answer>, String> {
            self.check(entry, &Texts::default())
        }
    }

    fn field(kind: FieldKind, required: bool) -> Field {
        Field {
            id: "f".into(),
            prompt: "?".into(),
            required,
            kind,
        }
    }

    #[test]
    fn each_kind_accepts_its_answers_and_refuses_bad_ones_with_a_reason() {
        let age = field(
            FieldKind::Number {
                min: 18.0,
                max: 99.0,
                integer: true,
            },
            true,
        );
        let text = |t: &str| Entry::Text(t.to_owned());
        assert_eq!(
            age.check_default(&text(" 34 ")),
            Ok(Some(Answer::Number(34.0)))
        );
        assert_eq!(
            age.check_default(&text("")),
            Err("Please answer this question.".into())
        );
        assert_eq!(
            age.check_default(&text("abc")),
            Err("“abc” is not a number.".into())
        );
        assert_eq!(
            age.check_default(&text("34.5")),
            Err("Please enter a whole number.".into())
        );
        assert_eq!(
            age.check_default(&text("12")),
            Err("Please enter a number from 18 to 99.".into())
        );
        let height = field(
            FieldKind::Number {
                min: 0.5,
                max: 2.5,
                integer: false,
            },
            false,
        );
        assert_eq!(
            height.check_default(&text("1,72")),
            Ok(Some(Answer::Number(1.72)))
        );
        assert_eq!(height.check_default(&text("")), Ok(None), "optional");

        let sex = field(
            FieldKind::Choice {
                options: options(&["female", "male", "other"]),
            },
            true,
        );
        assert_eq!(
            sex.check_default(&Entry::Choice(Some("male".into()))),
            Ok(Some(Answer::Choice("male".into())))
        );
        assert!(sex.check_default(&Entry::Choice(None)).is_err());
        assert!(sex.check_default(&Entry::Choice(Some("x".into()))).is_err());

        let languages = field(
            FieldKind::Multiple {
                options: options(&["en", "zh", "de"]),
            },
            false,
        );
        let answer = languages
            .check_default(&Entry::Multiple(vec!["de".into(), "en".into()]))
            .unwrap()
            .unwrap();
        assert_eq!(answer.to_cell(), "en;de", "declared order");
        assert_eq!(languages.check_default(&Entry::Multiple(vec![])), Ok(None));

        let comments = field(FieldKind::Text { max_chars: 5 }, false);
        assert_eq!(
            comments.check_default(&text("a\tb")),
            Ok(Some(Answer::Text("a b".into())))
        );
        assert_eq!(
            comments.check_default(&text("toolong")),
            Err("Please shorten this to 5 characters (it has 7).".into())
        );
        assert!(
            comments.check_default(&Entry::Choice(None)).is_err(),
            "wrong entry kind"
        );
    }
}
