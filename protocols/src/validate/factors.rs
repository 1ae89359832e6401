//! `[[factors]]` (levels, labels, columns, character roles) and `[between]`.

use std::collections::BTreeMap;
use std::ops::Range;

use toml::Spanned;

use crate::diagnostic::{short_list, suggestion_help};
use crate::format::{RawBetween, RawFactor, Str, StrMap};
use crate::level::Level;
use crate::model::{
    Assignment, Between, CharacterRole, Factor, STIMULUS_ID_ATTRIBUTE, STIMULUS_SET_ATTRIBUTE,
};

use super::{CEILING_LEVELS_PER_FACTOR, DEFAULT_BETWEEN_COLUMN, Validator};

impl Validator<'_> {
    /// Declared levels: at least `min_count`, each a valid name, no duplicates.
    pub(crate) fn levels(
        &mut self,
        owner: &str,
        levels: &Spanned<Vec<Str>>,
        labels: Option<&StrMap>,
        min_count: usize,
    ) -> Vec<Level> {
        let errors_before = self.diagnostics.len();
        if levels.get_ref().len() > self.levels_per_factor {
            self.error(
                levels.span(),
                format!(
                    "`{owner}` has {} levels; a list of levels has at most {}",
                    levels.get_ref().len(),
                    self.levels_per_factor
                ),
                Some(format!(
                    "check the list; a design that really needs more sets [limits] levels_per_factor = N (at most {CEILING_LEVELS_PER_FACTOR})"
                )),
            );
            return Vec::new();
        }
        if levels.get_ref().len() < min_count {
            let message = if levels.get_ref().is_empty() {
                format!("`{owner}` has an empty level list")
            } else {
                format!(
                    "`{owner}` has {} level, it needs at least {min_count}",
                    levels.get_ref().len()
                )
            };
            self.error(
                levels.span(),
                message,
                Some("list the levels in order, e.g. levels = [\"a\", \"b\"]".to_owned()),
            );
        }
        let mut seen: BTreeMap<&str, Range<usize>> = BTreeMap::new();
        let mut out = Vec::new();
        for level in levels.get_ref() {
            if !self.identifier(level, "level") {
                continue;
            }
            if let Some(first) = seen.get(level.get_ref().as_str()) {
                let line = self.line_of(first);
                self.error(
                    level.span(),
                    format!("duplicate level `{}` in `{owner}`", level.get_ref()),
                    Some(format!(
                        "it is already declared on line {line}; each level once"
                    )),
                );
                continue;
            }
            seen.insert(level.get_ref(), level.span());
            out.push(Level {
                name: level.get_ref().clone(),
                label: level.get_ref().clone(),
            });
        }
        let levels_ok = self.diagnostics.len() == errors_before;
        if let Some(labels) = labels.filter(|_| levels_ok) {
            let names: Vec<String> = out.iter().map(|l| l.name.clone()).collect();
            let names: Vec<&str> = names.iter().map(String::as_str).collect();
            for (key, value) in labels.get_ref() {
                match out.iter_mut().find(|l| &l.name == key.get_ref()) {
                    Some(level) => level.label = value.get_ref().clone(),
                    None => self.undeclared(key, "level", owner, &names),
                }
            }
        }
        out
    }

    pub(crate) fn factors(&mut self, raw: &Spanned<Vec<RawFactor>>) -> Vec<Factor> {
        if raw.get_ref().is_empty() {
            self.error(
                raw.span(),
                "the protocol declares no factors",
                Some("add at least one [[factors]] table with a name and levels".to_owned()),
            );
        }
        let mut factors: Vec<Factor> = Vec::new();
        let mut role_factor: Option<Range<usize>> = None;
        for f in raw.get_ref() {
            if !self.identifier(&f.name, "factor name") {
                continue;
            }
            if [STIMULUS_ID_ATTRIBUTE, STIMULUS_SET_ATTRIBUTE].contains(&f.name.get_ref().as_str())
            {
                self.error(
                    f.name.span(),
                    format!(
                        "`{}` is reserved for the trial's stimulus and cannot name a factor",
                        f.name.get_ref()
                    ),
                    None,
                );
                continue;
            }
            if factors.iter().any(|g| &g.name == f.name.get_ref()) {
                self.error(
                    f.name.span(),
                    format!("duplicate factor `{}`", f.name.get_ref()),
                    Some("each factor is declared once".to_owned()),
                );
                continue;
            }
            let levels = self.levels(f.name.get_ref(), &f.levels, f.labels.as_ref(), 1);
            let roles = match &f.roles {
                None => None,
                Some(roles) => {
                    if let Some(first) = &role_factor {
                        let line = self.line_of(first);
                        self.error(
                            roles.span(),
                            "only one factor may declare character roles",
                            Some(format!("roles are already declared on line {line}")),
                        );
                    }
                    role_factor = Some(roles.span());
                    self.roles(f.name.get_ref(), roles, &levels)
                }
            };
            self.needs_format_2(&f.column, "column");
            factors.push(Factor {
                name: f.name.get_ref().clone(),
                column: f
                    .column
                    .as_ref()
                    .map_or_else(|| f.name.get_ref().clone(), |c| c.get_ref().clone()),
                description: f.description.clone(),
                levels,
                roles,
            });
        }
        factors
    }

    pub(crate) fn roles(
        &mut self,
        owner: &str,
        roles: &StrMap,
        levels: &[Level],
    ) -> Option<Vec<CharacterRole>> {
        let names: Vec<&str> = levels.iter().map(|l| l.name.as_str()).collect();
        let mut by_level: BTreeMap<&str, CharacterRole> = BTreeMap::new();
        for (level, role) in roles.get_ref() {
            if !names.contains(&level.get_ref().as_str()) {
                self.undeclared(level, "level", owner, &names);
                continue;
            }
            let parsed = match role.get_ref().as_str() {
                "primary" => CharacterRole::Primary,
                "secondary" => CharacterRole::Secondary,
                other => {
                    self.error(
                        role.span(),
                        format!("unknown character role `{other}`"),
                        Some(suggestion_help(other, &["primary", "secondary"])),
                    );
                    continue;
                }
            };
            by_level.insert(level.get_ref(), parsed);
        }
        if by_level.len() < roles.get_ref().len() {
            return None; // Already reported above.
        }
        let missing: Vec<&str> = names
            .iter()
            .copied()
            .filter(|n| !by_level.contains_key(n))
            .collect();
        if !missing.is_empty() {
            self.error(
                roles.span(),
                format!(
                    "levels without a role in `{owner}`: {}",
                    short_list(&missing)
                ),
                Some("give every level `primary` or `secondary`".to_owned()),
            );
            return None;
        }
        if !by_level.values().any(|r| *r == CharacterRole::Primary) {
            self.error(
                roles.span(),
                format!("`{owner}` has no primary character"),
                Some(
                    "mark exactly the character the capture methods target as `primary`".to_owned(),
                ),
            );
        }
        Some(names.iter().map(|n| by_level[n]).collect())
    }

    pub(crate) fn between(&mut self, raw: &RawBetween, factors: &[Factor]) -> Option<Between> {
        if !self.identifier(&raw.name, "between factor name") {
            return None;
        }
        if factors.iter().any(|f| &f.name == raw.name.get_ref()) {
            self.error(
                raw.name.span(),
                format!(
                    "`{}` is declared both as a within factor and as the between factor",
                    raw.name.get_ref()
                ),
                None,
            );
        }
        let levels = self.levels(raw.name.get_ref(), &raw.levels, raw.labels.as_ref(), 2);
        let assignment = match raw.assignment.get_ref().as_str() {
            "permuted_blocks" => {
                let block_size = match &raw.block_size {
                    None => levels.len().max(1),
                    Some(size) => {
                        let size_value = self.positive(size, "block_size")?;
                        if levels.is_empty() || size_value % levels.len() != 0 {
                            self.error(size.span(), format!("block_size {size_value} is not a multiple of the {} levels of `{}`", levels.len(), raw.name.get_ref()), Some("each block must hold every condition equally often".to_owned()));
                        }
                        size_value
                    }
                };
                Assignment::PermutedBlocks { block_size }
            }
            "alternating" => {
                if let Some(size) = &raw.block_size {
                    self.error(
                        size.span(),
                        "block_size applies only to assignment = \"permuted_blocks\"",
                        None,
                    );
                }
                Assignment::Alternating
            }
            other => {
                self.error(
                    raw.assignment.span(),
                    format!("unknown assignment scheme `{other}`"),
                    Some(suggestion_help(other, &["permuted_blocks", "alternating"])),
                );
                return None;
            }
        };
        self.needs_format_2(&raw.column, "column");
        Some(Between {
            name: raw.name.get_ref().clone(),
            column: raw.column.as_ref().map_or_else(
                || DEFAULT_BETWEEN_COLUMN.to_owned(),
                |c| c.get_ref().clone(),
            ),
            description: raw.description.clone(),
            levels,
            assignment,
        })
    }
}
