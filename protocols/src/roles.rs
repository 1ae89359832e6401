//! `[roles]` as data: which factor is the character, which the performance, which the capture
//! method, and what each of their levels stands for. A generator (stimuli-gen) reads the
//! roles, never factor names; what a value names (a built-in character, a performance file, a
//! capture method) is the generator's to resolve, so every value keeps the place in the
//! protocol file that wrote it, for a `file:line:column` message when it cannot be used.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::diagnostic::Diagnostic;

/// The roles a factor can play for a generator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Its levels are characters (a built-in name or a character file).
    Character,
    /// Its levels are performances (a built-in performance name or a performance file).
    Performance,
    /// Its levels are capture methods.
    Method,
}

impl Role {
    pub const ALL: [Role; 3] = [Role::Character, Role::Performance, Role::Method];

    /// The key naming the factor in `[roles]`.
    pub fn key(self) -> &'static str {
        match self {
            Self::Character => "character",
            Self::Performance => "performance",
            Self::Method => "method",
        }
    }

    /// The key of the level → value table in `[roles]`.
    pub fn map_key(self) -> &'static str {
        match self {
            Self::Character => "characters",
            Self::Performance => "performances",
            Self::Method => "methods",
        }
    }
}

/// A place in the protocol file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Place {
    pub path: PathBuf,
    pub line: usize,
    pub column: usize,
}

impl Place {
    /// A problem found here.
    pub fn diagnostic(&self, message: impl Into<String>, help: Option<String>) -> Diagnostic {
        Diagnostic {
            path: self.path.clone(),
            line: self.line,
            column: self.column,
            message: message.into(),
            help,
        }
    }
}

/// What one level stands for, and where the protocol says so (the mapping's value, or the
/// level itself in the factor's `levels` when it stands for its own name).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Binding {
    pub level: String,
    pub value: String,
    pub place: Place,
}

impl Binding {
    /// Whether the value names a file (relative to the protocol's folder) rather than a
    /// built-in: it has a path separator or a file extension.
    pub fn is_file(&self) -> bool {
        self.value.contains(['/', '\\']) || Path::new(&self.value).extension().is_some()
    }

    /// The file a file value names: relative to the protocol file's folder.
    pub fn file(&self) -> PathBuf {
        let value = Path::new(&self.value);
        if value.is_absolute() {
            return value.to_path_buf();
        }
        self.place
            .path
            .parent()
            .unwrap_or(Path::new("."))
            .join(value)
    }

    /// A problem with this binding, at its place in the protocol.
    pub fn diagnostic(&self, message: impl Into<String>, help: Option<String>) -> Diagnostic {
        self.place.diagnostic(message, help)
    }
}

/// One role: its factor and every level's binding, in the factor's level order.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RoleFactor {
    pub factor: String,
    /// Where `[roles]` names the factor.
    pub place: Place,
    pub bindings: Vec<Binding>,
}

impl RoleFactor {
    /// The binding of a level of the factor.
    pub fn binding(&self, level: &str) -> Option<&Binding> {
        self.bindings.iter().find(|b| b.level == level)
    }
}

/// The protocol's `[roles]` table, validated: each role's factor is a declared within factor,
/// no factor has two roles, every mapped level is declared.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Roles {
    pub character: Option<RoleFactor>,
    pub performance: Option<RoleFactor>,
    pub method: Option<RoleFactor>,
}

impl Roles {
    pub fn get(&self, role: Role) -> Option<&RoleFactor> {
        match role {
            Role::Character => self.character.as_ref(),
            Role::Performance => self.performance.as_ref(),
            Role::Method => self.method.as_ref(),
        }
    }

    pub(crate) fn slot(&mut self, role: Role) -> &mut Option<RoleFactor> {
        match role {
            Role::Character => &mut self.character,
            Role::Performance => &mut self.performance,
            Role::Method => &mut self.method,
        }
    }

    /// The binding of the role's level on a trial whose attributes `attribute` reads, or
    /// `None` when the protocol gives the role no factor or the trial has no level of it.
    pub fn of_trial<'t>(
        &self,
        role: Role,
        attribute: impl Fn(&str) -> Option<&'t str>,
    ) -> Option<&Binding> {
        let factor = self.get(role)?;
        factor.binding(attribute(&factor.factor)?)
    }
}
