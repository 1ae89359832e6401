//! The results columns: valid names, none twice, none a metadata column.

use std::collections::BTreeMap;
use std::ops::Range;

use toml::Spanned;

use crate::format::RawProtocol;
use crate::model::{Between, Factor, Question, QuestionKind};
use crate::names::is_identifier;

use super::Validator;

impl Validator<'_> {
    /// Every results column (metadata, the between factor, each factor and its roles, each
    /// question's answer, correctness and response time) is a valid name and unique.
    pub(crate) fn results_columns(
        &mut self,
        raw: &RawProtocol,
        factors: &[Factor],
        between: Option<&Between>,
        questions: &[Question],
    ) {
        let mut seen: BTreeMap<String, String> = crate::columns::metadata_columns()
            .map(|c| (c.to_owned(), "a column Mien writes on every row".to_owned()))
            .chain(
                crate::columns::PAIR
                    .iter()
                    .chain(&[crate::columns::PAIR_TIMING])
                    .map(|c| ((*c).to_owned(), "a column of paired trials".to_owned())),
            )
            .collect();
        // (column, what writes it, where the file says so or what it defaults from)
        let mut wanted: Vec<(String, String, Range<usize>)> = Vec::new();
        if let (Some(b), Some(rb)) = (between, &raw.between) {
            let span = rb.column.as_ref().map_or(rb.name.span(), Spanned::span);
            wanted.push((
                b.column.clone(),
                format!("between factor `{}`", b.name),
                span,
            ));
        }
        for (f, rf) in factors.iter().zip(raw.factors.get_ref()) {
            let span = rf.column.as_ref().map_or(rf.name.span(), Spanned::span);
            wanted.push((
                f.column.clone(),
                format!("factor `{}`", f.name),
                span.clone(),
            ));
            if f.roles.is_some() {
                wanted.push((
                    crate::columns::role_column(&f.column),
                    format!("the roles of factor `{}`", f.name),
                    span,
                ));
            }
        }
        for q in questions {
            let Some(rq) = raw
                .questions
                .get_ref()
                .iter()
                .find(|r| r.id.get_ref() == &q.id)
            else {
                continue;
            };
            let answer_span = rq.column.as_ref().map_or(rq.id.span(), Spanned::span);
            wanted.push((
                q.column.clone(),
                format!("the answer to question `{}`", q.id),
                answer_span,
            ));
            if let QuestionKind::Choice {
                correct_column: Some(c),
                ..
            } = &q.kind
            {
                let span = rq
                    .correct_column
                    .as_ref()
                    .map_or(rq.id.span(), Spanned::span);
                wanted.push((
                    c.clone(),
                    format!("the correctness of question `{}`", q.id),
                    span,
                ));
            }
            if let Some(preference) = &q.preference {
                let span = rq.level_column.as_ref().map_or(rq.id.span(), Spanned::span);
                wanted.push((
                    preference.level_column.clone(),
                    format!("the preferred level of question `{}`", q.id),
                    span,
                ));
            }
            let span = rq.rt_column.as_ref().map_or(rq.id.span(), Spanned::span);
            wanted.push((
                q.rt_column.clone(),
                format!("the response time of question `{}`", q.id),
                span,
            ));
        }
        for (column, what, span) in wanted {
            if !is_identifier(&column) {
                self.error(
                    span,
                    format!("results column `{column}` (for {what}) is not a valid name"),
                    Some("use letters, digits, `_` and `-` only".to_owned()),
                );
                continue;
            }
            if let Some(other) = seen.get(&column) {
                self.error(
                    span,
                    format!("results column `{column}` would hold both {other} and {what}"),
                    Some(
                        "give one of them another `column` (or `rt_column`, `correct_column`)"
                            .to_owned(),
                    ),
                );
                continue;
            }
            seen.insert(column, what);
        }
    }
}
