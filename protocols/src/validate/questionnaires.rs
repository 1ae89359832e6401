//! `[[questionnaires]]`: ids unique across questionnaires and columns, each field's kind and
//! its settings.

use crate::format::{RawField, RawQuestionnaire};
use crate::level::Level;
use crate::questionnaire::{
    DEFAULT_MAX_CHARS, Field, FieldKind, Questionnaire, RESERVED_COLUMNS, When,
};

use super::Validator;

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

    pub(crate) fn field(&mut self, f: &RawField) -> Option<Field> {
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
