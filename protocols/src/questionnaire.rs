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

use serde::Serialize;

use crate::level::Level;
use crate::texts::Texts;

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
