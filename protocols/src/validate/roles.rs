//! `[roles]`: each role names a declared within factor (one role per factor), and each map's
//! keys are levels of its role's factor.

use std::collections::BTreeMap;
use std::ops::Range;

use toml::Spanned;

use crate::format::{RawFactor, RawRoles, Str, StrMap};
use crate::model::{Between, Factor};
use crate::roles::{Binding, Place, Role, RoleFactor, Roles};

use super::Validator;

impl Validator<'_> {
    fn place(&self, span: &Range<usize>) -> Place {
        let (line, column) = self.map.line_column(span.start);
        Place {
            path: self.map.path().to_path_buf(),
            line,
            column,
        }
    }

    /// The validated `[roles]`, or `None` when the protocol has no such table.
    pub(crate) fn roles_table(
        &mut self,
        raw: Option<&Spanned<RawRoles>>,
        raw_factors: &[RawFactor],
        factors: &[Factor],
        between: Option<&Between>,
    ) -> Option<Roles> {
        let raw = raw?;
        self.needs_format_2_at(Some(raw.span()), "[roles]");
        let table = raw.get_ref();
        let mut roles = Roles::default();
        let mut taken: BTreeMap<String, Role> = BTreeMap::new();
        for role in Role::ALL {
            let (name, map) = match role {
                Role::Character => (&table.character, &table.characters),
                Role::Performance => (&table.performance, &table.performances),
                Role::Method => (&table.method, &table.methods),
            };
            let Some(name) = name else {
                if let Some(map) = map {
                    self.error(
                        map.span(),
                        format!(
                            "[roles] {} maps levels, but [roles] names no {} factor",
                            role.map_key(),
                            role.key()
                        ),
                        Some(format!(
                            "name the factor whose levels these are, e.g. {} = \"{}\"",
                            role.key(),
                            factors.first().map_or("factor", |f| f.name.as_str())
                        )),
                    );
                }
                continue;
            };
            if let Some(factor) =
                self.role_factor(role, name, map.as_ref(), raw_factors, factors, between)
            {
                if let Some(other) = taken.insert(factor.factor.clone(), role) {
                    self.error(
                        name.span(),
                        format!(
                            "factor `{}` is already the {} factor; a factor plays one role",
                            factor.factor,
                            other.key()
                        ),
                        None,
                    );
                    continue;
                }
                *roles.slot(role) = Some(factor);
            }
        }
        // The factor with primary/secondary characters is the character factor.
        if let (Some(character), Some(name)) = (&roles.character, &table.character)
            && let Some(with_roles) = factors.iter().find(|f| f.roles.is_some())
            && with_roles.name != character.factor
        {
            self.error(
                name.span(),
                format!(
                    "[roles] character is `{}`, but factor `{}` declares the primary and secondary characters",
                    character.factor, with_roles.name
                ),
                Some(format!(
                    "name `{}` here, or move its `roles` to factor `{}`",
                    with_roles.name, character.factor
                )),
            );
        }
        Some(roles)
    }

    /// One role: its factor, declared and within, and every level's binding.
    fn role_factor(
        &mut self,
        role: Role,
        name: &Str,
        map: Option<&StrMap>,
        raw_factors: &[RawFactor],
        factors: &[Factor],
        between: Option<&Between>,
    ) -> Option<RoleFactor> {
        if between.is_some_and(|b| &b.name == name.get_ref()) {
            self.error(
                name.span(),
                format!(
                    "[roles] {} names `{}`, the between factor; a role names a within factor, whose levels make the stimuli",
                    role.key(),
                    name.get_ref()
                ),
                Some("a between condition chooses among a set's files (its `files` keys), not what a stimulus shows".to_owned()),
            );
            return None;
        }
        let context = format!("[roles] {}", role.key());
        let factor = self.factor_ref(name, factors, &context)?;
        let raw_factor = raw_factors
            .iter()
            .find(|f| f.name.get_ref() == &factor.name)?;
        let mut mapped: BTreeMap<&str, &Str> = BTreeMap::new();
        if let Some(map) = map {
            let levels: Vec<&str> = factor.level_names().collect();
            for (level, value) in map.get_ref() {
                if !levels.contains(&level.get_ref().as_str()) {
                    self.undeclared(level, "level", &factor.name, &levels);
                    continue;
                }
                if value.get_ref().trim().is_empty() {
                    self.error(
                        value.span(),
                        format!(
                            "[roles] {}: level `{}` stands for an empty name",
                            role.map_key(),
                            level.get_ref()
                        ),
                        Some(format!(
                            "name a {}, or leave the level out to use its own name",
                            role.key()
                        )),
                    );
                    continue;
                }
                mapped.insert(level.get_ref(), value);
            }
        }
        let bindings = factor
            .levels
            .iter()
            .map(|level| {
                let (value, span) = match mapped.get(level.name.as_str()) {
                    Some(value) => (value.get_ref().clone(), value.span()),
                    None => {
                        let span = raw_factor
                            .levels
                            .get_ref()
                            .iter()
                            .find(|l| l.get_ref() == &level.name)
                            .map_or(raw_factor.levels.span(), Spanned::span);
                        (level.name.clone(), span)
                    }
                };
                Binding {
                    level: level.name.clone(),
                    value,
                    place: self.place(&span),
                }
            })
            .collect();
        Some(RoleFactor {
            factor: factor.name.clone(),
            place: self.place(&name.span()),
            bindings,
        })
    }
}
