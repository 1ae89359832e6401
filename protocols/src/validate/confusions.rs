//! `[[confusions]]`: the scored question, panels by a factor, figures per level; the default
//! figure per scored choice.

use toml::Spanned;

use crate::analyses::ConfusionSpec;
use crate::format::{RawConfusion, Str};
use crate::model::Protocol;

use super::Validator;

impl Validator<'_> {
    pub(crate) fn confusion(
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

pub(super) fn default_confusions(protocol: &Protocol) -> Vec<ConfusionSpec> {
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
