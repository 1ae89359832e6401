//! A protocol's `[roles]` read for the generator: per stimulus, which character, which
//! performance and which capture method make it. stimuli-gen knows factors only through their
//! roles; what a level stands for is a built-in name or a file, and a value that names nothing
//! usable is reported at its place in the protocol (`file:line:column`) before anything is
//! rendered.

use std::path::PathBuf;

use protocols::model::{CharacterRole, StimulusKind};
use protocols::roles::{Binding, Role, RoleFactor, Roles};
use protocols::{Diagnostic, Protocol, TrialSpec};

use crate::character::{self, CharacterFile};
use crate::performance;

/// Capture methods this build implements: the Faceware-style baseline and the two learned
/// methods (see [`crate::learned`]).
pub const IMPLEMENTED_METHODS: [&str; 3] = ["blendshape", "nrt", "rt"];
/// The method a character stimulus gets when the protocol gives it no method level.
pub const DEFAULT_METHOD: &str = "blendshape";
/// The character that shows the human performances themselves.
pub const PERFORMER: &str = "performer";

/// Where a performance comes from.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub enum PerformanceSource {
    /// The built-in actor's performance of this emotion (or `<name>.csv` in `--performances`).
    BuiltIn(String),
    /// A Mien or Live Link Face CSV.
    File(PathBuf),
}

impl PerformanceSource {
    /// The name its CSV gets under `performances/`.
    pub fn name(&self) -> String {
        match self {
            Self::BuiltIn(name) => name.clone(),
            Self::File(path) => path.file_stem().map_or_else(
                || "performance".to_owned(),
                |s| s.to_string_lossy().into_owned(),
            ),
        }
    }
}

/// What makes one stimulus.
#[derive(Debug, Clone, PartialEq)]
pub struct Recipe {
    /// The character's key (its built-in name, or its file's stem); `performer` for the human
    /// stimuli.
    pub character: String,
    /// What the character level stands for; `None` for the human stimuli (the performer).
    pub character_binding: Option<Binding>,
    pub method: String,
    pub performance: PerformanceSource,
    /// The performance factor's level (the contact sheet's column).
    pub performance_level: String,
    /// The character and method levels as the contact sheet labels its row.
    pub row: String,
}

/// A character of the study with its key, primary first.
#[derive(Debug, Clone)]
pub struct CastCharacter {
    pub key: String,
    pub file: CharacterFile,
}

fn no_roles() -> anyhow::Error {
    anyhow::anyhow!(
        "the protocol declares no [roles], so stimuli-gen cannot tell which factor is the character, the performance and the capture method\n  help: add e.g.\n    [roles]\n    character = \"<factor of characters>\"\n    performance = \"<factor of performances>\"\n    method = \"<factor of capture methods>\"\n  (levels stand for the built-in of their own name; map the others with characters = {{ level = \"mira\" }}, performances = {{ level = \"anger\" }}, methods = {{ level = \"nrt\" }})"
    )
}

fn role(roles: &Roles, role: Role) -> anyhow::Result<&RoleFactor> {
    roles.get(role).ok_or_else(|| {
        anyhow::anyhow!(
            "the protocol's [roles] names no {} factor, which its character stimuli need\n  help: add {} = \"<factor>\" to [roles]",
            role.key(),
            role.key()
        )
    })
}

/// The binding of `role` on `trial`, or an error naming the set that lacks it.
fn binding_of<'r>(roles: &'r Roles, which: Role, trial: &TrialSpec) -> anyhow::Result<&'r Binding> {
    let factor = role(roles, which)?;
    roles
        .of_trial(which, |name| trial.attribute(name))
        .ok_or_else(|| {
            factor
                .place
                .diagnostic(
                    format!(
                        "stimulus set `{}` has no level of `{}`, the {} factor, so stimulus `{}` cannot be made",
                        trial.stimulus_set,
                        factor.factor,
                        which.key(),
                        trial.stimulus_id
                    ),
                    Some(format!(
                        "cross `{}` in the set or fix it (fixed = {{ {} = \"…\" }})",
                        factor.factor, factor.factor
                    )),
                )
                .into()
        })
}

/// The key of the character a binding names: its built-in name, or its file's stem.
fn character_key(binding: &Binding) -> String {
    if binding.is_file() {
        binding.file().file_stem().map_or_else(
            || binding.level.clone(),
            |s| s.to_string_lossy().into_owned(),
        )
    } else {
        binding.value.clone()
    }
}

/// The character a binding names, and its key.
pub fn character_of(
    binding: &Binding,
    dirs: &[PathBuf],
) -> Result<(String, CharacterFile), Diagnostic> {
    if binding.is_file() {
        let path = binding.file();
        if path.extension().is_none_or(|e| e != "toml") {
            return Err(binding.diagnostic(
                format!(
                    "level `{}` stands for `{}`, which is not a character file (.toml)",
                    binding.level, binding.value
                ),
                Some(
                    "write a character file that names the head (gltf = { file = \"head.glb\" }) and give its path"
                        .to_owned(),
                ),
            ));
        }
        if !path.is_file() {
            return Err(binding.diagnostic(
                format!(
                    "level `{}` stands for the character file {}, which does not exist",
                    binding.level,
                    path.display()
                ),
                Some("paths are relative to the protocol file's folder".to_owned()),
            ));
        }
        return Ok((character_key(binding), character::load(&path)?));
    }
    let known: Vec<&str> = character::BUILT_IN.iter().map(|(name, _)| *name).collect();
    let file = character::find(&binding.value, dirs).map_err(|e| {
        // A character file that is there but broken says so at its own place.
        if e.path.is_file() {
            return e;
        }
        binding.diagnostic(
            format!(
                "level `{}` stands for `{}`, which is no built-in character and no {}.toml in --characters",
                binding.level, binding.value, binding.value
            ),
            Some(format!(
                "{}; or give a character file's path (relative to the protocol)",
                protocols::diagnostic::suggestion_help(&binding.value, &known)
            )),
        )
    })?;
    Ok((binding.value.clone(), file))
}

/// The performance a binding names.
fn performance_of(binding: &Binding) -> Result<PerformanceSource, Diagnostic> {
    if binding.is_file() {
        let path = binding.file();
        if !path.is_file() {
            return Err(binding.diagnostic(
                format!(
                    "level `{}` stands for the performance file {}, which does not exist",
                    binding.level,
                    path.display()
                ),
                Some("paths are relative to the protocol file's folder".to_owned()),
            ));
        }
        return Ok(PerformanceSource::File(path));
    }
    if !performance::EMOTIONS.contains(&binding.value.as_str()) {
        return Err(binding.diagnostic(
            format!(
                "level `{}` stands for `{}`, which is no built-in performance",
                binding.level, binding.value
            ),
            Some(format!(
                "built-in performances: {}; map the level to one (performances = {{ {} = \"…\" }}) or to a CSV file",
                performance::EMOTIONS.join(", "),
                binding.level
            )),
        ));
    }
    Ok(PerformanceSource::BuiltIn(binding.value.clone()))
}

/// What makes `trial`'s stimulus: every role it needs read, every value checked (characters
/// are only named here; [`study_characters`] and the render load them).
pub fn recipe(protocol: &Protocol, trial: &TrialSpec) -> anyhow::Result<Recipe> {
    let roles = protocol.roles.as_ref().ok_or_else(no_roles)?;
    let performance_binding = binding_of(roles, Role::Performance, trial)?;
    let performance = performance_of(performance_binding)?;
    let performance_level = performance_binding.level.clone();
    match trial.kind {
        StimulusKind::Human => Ok(Recipe {
            character: PERFORMER.to_owned(),
            character_binding: None,
            method: "human".to_owned(),
            performance,
            performance_level,
            row: "human".to_owned(),
        }),
        StimulusKind::Character => {
            let character = binding_of(roles, Role::Character, trial)?;
            let method = roles.of_trial(Role::Method, |name| trial.attribute(name));
            let row = match method {
                Some(m) => format!("{} · {}", character.level, m.level),
                None => format!("{} · {DEFAULT_METHOD}", character.level),
            };
            Ok(Recipe {
                character: character_key(character),
                character_binding: Some(character.clone()),
                method: method.map_or_else(|| DEFAULT_METHOD.to_owned(), |m| m.value.clone()),
                performance,
                performance_level,
                row,
            })
        }
    }
}

/// Where the protocol says that `method` stands for a trial's method level, for a message
/// about a method this build does not implement.
pub fn method_place(protocol: &Protocol, trial: &TrialSpec) -> Option<String> {
    let binding = protocol
        .roles
        .as_ref()?
        .of_trial(Role::Method, |name| trial.attribute(name))?;
    Some(format!(
        "{}:{}:{}",
        binding.place.path.display(),
        binding.place.line,
        binding.place.column
    ))
}

/// Whether this build implements a method.
pub fn implemented(method: &str) -> bool {
    method == "human" || IMPLEMENTED_METHODS.contains(&method)
}

/// The study's characters (the character factor's levels, each loaded once), primary first
/// (the level with role `primary`, else the first).
pub fn study_characters(
    protocol: &Protocol,
    dirs: &[PathBuf],
) -> anyhow::Result<Vec<CastCharacter>> {
    let roles = protocol.roles.as_ref().ok_or_else(no_roles)?;
    let role = role(roles, Role::Character)?;
    let factor = protocol
        .factor(&role.factor)
        .ok_or_else(|| anyhow::anyhow!("the character factor `{}` is not declared", role.factor))?;
    let mut bindings: Vec<&Binding> = role.bindings.iter().collect();
    if let Some(i) = bindings
        .iter()
        .position(|b| factor.role_of(&b.level) == Some(CharacterRole::Primary))
    {
        let primary = bindings.remove(i);
        bindings.insert(0, primary);
    }
    let mut cast: Vec<CastCharacter> = Vec::new();
    for binding in bindings {
        let (key, file) = character_of(binding, dirs)?;
        if !cast.iter().any(|c| c.key == key) {
            cast.push(CastCharacter { key, file });
        }
    }
    Ok(cast)
}
