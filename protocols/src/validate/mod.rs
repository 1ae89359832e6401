//! Validation: raw TOML ([`crate::format`]) to the validated protocol ([`crate::model`]).
//! [`Validator`] is the core — where every problem is recorded with its place, the limits
//! in force, the checks every section uses —; each protocol section has its file, which adds
//! that section's checks to it. Nothing here reads files except the protocol's fonts.

use std::ops::Range;

use toml::Spanned;

use crate::diagnostic::{Diagnostic, SourceMap, suggestion_help};
use crate::format::Str;
use crate::model::Factor;
use crate::names::is_identifier;

mod analyses;
mod columns;
mod confusions;
mod exclusions;
mod factors;
mod pairs;
mod protocol;
mod questionnaires;
mod questions;
mod randomization;
mod report_defaults;
mod roles;
mod simulation;
mod stimuli;
mod texts;

/// The protocol format version this build writes and documents; format 1 (MienCap's fixed
/// results columns) is still read, without the keys format 2 added.
pub const FORMAT_VERSION: i64 = 2;
/// Every format version this build reads.
pub const READABLE_FORMAT_VERSIONS: &[i64] = &[1, 2];
/// The results column of the between factor when the protocol names none.
pub const DEFAULT_BETWEEN_COLUMN: &str = "condition";
/// The most trials one session (or one stimulus set) may have unless `[limits]` raises it: far
/// beyond any lab session, and small enough that a schedule is built in milliseconds.
pub const MAX_TRIALS_PER_SESSION: usize = 10_000;
/// The most levels a factor (or options a choice) may have unless `[limits]` raises it.
pub const MAX_LEVELS_PER_FACTOR: usize = 1_000;
/// How far `[limits]` may raise each limit: past these, a schedule or a results file no
/// longer fits what one session can hold.
pub const CEILING_TRIALS_PER_SESSION: usize = 1_000_000;
pub const CEILING_LEVELS_PER_FACTOR: usize = 100_000;
/// The most points a rating scale may have (each is a button on screen).
pub const MAX_SCALE_POINTS: i64 = 101;
/// The most files a selecting set takes per cell (`[stimulus_sets.select] per_cell`).
pub const MAX_PER_CELL: usize = 100;
/// The study seed when a protocol names none.
pub const DEFAULT_SEED: u64 = 1;
/// Backtracking budget for constrained shuffles when a protocol names none.
pub const DEFAULT_MAX_ATTEMPTS: usize = 100_000;
/// The most `max_attempts` a protocol may ask for unless `[limits]` raises it: each attempt is
/// a partial shuffle, so ten million is already seconds per participant; a protocol's typo
/// (an extra six zeros) would otherwise search for hours before failing.
pub const MAX_SCHEDULE_ATTEMPTS: usize = 10_000_000;
pub const CEILING_SCHEDULE_ATTEMPTS: usize = 1_000_000_000;

pub(crate) struct Validator<'a> {
    pub(crate) map: &'a SourceMap<'a>,
    pub(crate) diagnostics: Vec<Diagnostic>,
    /// The file's format_version; keys added by format 2 are refused in a format 1 file.
    pub(crate) format_version: i64,
    /// The limits in force: the defaults, or what `[limits]` raised them to.
    pub(crate) trials_per_session: usize,
    pub(crate) levels_per_factor: usize,
    pub(crate) schedule_attempts: usize,
}

impl<'a> Validator<'a> {
    /// A validator of a file (its source map) that declares `format_version`, with the
    /// default limits.
    pub(crate) fn new(map: &'a SourceMap<'a>, format_version: i64) -> Self {
        Validator {
            map,
            diagnostics: Vec::new(),
            format_version,
            trials_per_session: MAX_TRIALS_PER_SESSION,
            levels_per_factor: MAX_LEVELS_PER_FACTOR,
            schedule_attempts: MAX_SCHEDULE_ATTEMPTS,
        }
    }
}

impl Validator<'_> {
    pub(crate) fn error(
        &mut self,
        span: Range<usize>,
        message: impl Into<String>,
        help: Option<String>,
    ) {
        self.diagnostics
            .push(self.map.diagnostic(span, message, help));
    }

    pub(crate) fn line_of(&self, span: &Range<usize>) -> usize {
        self.map.line_column(span.start).0
    }

    /// A key that format 2 added, found in a format 1 file.
    pub(crate) fn needs_format_2<T>(&mut self, value: &Option<Spanned<T>>, key: &str) {
        self.needs_format_2_at(value.as_ref().map(Spanned::span), key);
    }

    /// [`Validator::needs_format_2`] for a key found at `span`.
    pub(crate) fn needs_format_2_at(&mut self, span: Option<Range<usize>>, key: &str) {
        if self.format_version < 2
            && let Some(span) = span
        {
            self.error(
                span,
                format!("`{key}` needs format_version = 2; this file declares format_version = 1"),
                Some("set format_version = 2 at the top of the file (format 2 reads every format 1 key)".to_owned()),
            );
        }
    }

    /// `[limits]`: each a positive integer up to its ceiling, raising (or lowering) a default.
    pub(crate) fn limits(&mut self, raw: Option<&Spanned<crate::format::RawLimits>>) {
        self.needs_format_2_at(raw.map(Spanned::span), "[limits]");
        let Some(raw) = raw else { return };
        let read = |v: &mut Self, value: &Option<Spanned<i64>>, key: &str, ceiling: usize| {
            let value = value.as_ref()?;
            let n = v.positive(value, &format!("[limits] {key}"))?;
            if n > ceiling {
                v.error(
                    value.span(),
                    format!("[limits] {key} = {n} is above the most Mien allows, {ceiling}"),
                    Some("split the study into several protocols".to_owned()),
                );
                return None;
            }
            Some(n)
        };
        if let Some(n) = read(
            self,
            &raw.get_ref().trials_per_session,
            "trials_per_session",
            CEILING_TRIALS_PER_SESSION,
        ) {
            self.trials_per_session = n;
        }
        if let Some(n) = read(
            self,
            &raw.get_ref().levels_per_factor,
            "levels_per_factor",
            CEILING_LEVELS_PER_FACTOR,
        ) {
            self.levels_per_factor = n;
        }
        if let Some(n) = read(
            self,
            &raw.get_ref().schedule_attempts,
            "schedule_attempts",
            CEILING_SCHEDULE_ATTEMPTS,
        ) {
            self.schedule_attempts = n;
        }
    }

    pub(crate) fn identifier(&mut self, value: &Str, what: &str) -> bool {
        if is_identifier(value.get_ref()) {
            return true;
        }
        self.error(
            value.span(),
            format!("{what} `{}` is not a valid name", value.get_ref()),
            Some(
                "use letters, digits, `_` and `-` only (names become CSV values and file names)"
                    .to_owned(),
            ),
        );
        false
    }

    pub(crate) fn positive(&mut self, value: &Spanned<i64>, what: &str) -> Option<usize> {
        match usize::try_from(*value.get_ref()) {
            Ok(v) if v > 0 => Some(v),
            _ => {
                self.error(
                    value.span(),
                    format!(
                        "{what} must be a positive integer, found {}",
                        value.get_ref()
                    ),
                    None,
                );
                None
            }
        }
    }

    pub(crate) fn undeclared(&mut self, name: &Str, what: &str, owner: &str, declared: &[&str]) {
        self.error(
            name.span(),
            format!("{what} `{}` is not declared in `{owner}`", name.get_ref()),
            Some(suggestion_help(name.get_ref(), declared)),
        );
    }

    pub(crate) fn factor_ref<'f>(
        &mut self,
        name: &Str,
        factors: &'f [Factor],
        context: &str,
    ) -> Option<&'f Factor> {
        let found = factors.iter().find(|f| &f.name == name.get_ref());
        if found.is_none() {
            let names: Vec<&str> = factors.iter().map(|f| f.name.as_str()).collect();
            self.error(
                name.span(),
                format!(
                    "{context} names factor `{}`, which is not declared",
                    name.get_ref()
                ),
                Some(suggestion_help(name.get_ref(), &names)),
            );
        }
        found
    }
}
