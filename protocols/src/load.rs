//! Reading a protocol file: TOML parsing, then validation of every name and reference.
//!
//! All problems found are reported together, each with `file:line:column`, what is wrong and
//! what is expected. Nothing here panics on any input.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::ops::Range;
use std::path::{Component, Path, PathBuf};

use sha2::{Digest, Sha256};
use toml::Spanned;

use crate::design::phase_trials;
use crate::diagnostic::{Diagnostic, SourceMap, did_you_mean, short_list, suggestion_help};
use crate::format::{
    RawBetween, RawFactor, RawPhase, RawProtocol, RawQuestion, RawRandomization, RawStimulusSet,
    Str, StrMap,
};
use crate::model::{
    Assignment, Between, Breaks, COPY_ATTRIBUTE, CharacterRole, Factor, KEY_NAMES, Level,
    OptionOrder, Order, Phase, Protocol, Question, QuestionKind, Randomization,
    STIMULUS_ID_ATTRIBUTE, STIMULUS_SET_ATTRIBUTE, Selection, StimulusKind, StimulusSet, Study,
    Template,
};
use crate::pattern::PathPattern;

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

/// Why a protocol could not be loaded.
#[derive(Debug)]
pub enum LoadError {
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    Invalid(Vec<Diagnostic>),
}

impl fmt::Display for LoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Read { path, source } => write!(
                f,
                "{}: cannot read the protocol file: {source}\n  help: check the path; the reference study is protocols/miencap/protocol.toml",
                path.display()
            ),
            Self::Invalid(diagnostics) => {
                for (i, d) in diagnostics.iter().enumerate() {
                    if i > 0 {
                        writeln!(f)?;
                    }
                    write!(f, "{d}")?;
                }
                Ok(())
            }
        }
    }
}

impl std::error::Error for LoadError {}

impl LoadError {
    pub fn diagnostics(&self) -> &[Diagnostic] {
        match self {
            Self::Read { .. } => &[],
            Self::Invalid(d) => d,
        }
    }
}

/// Reads and validates the protocol file at `path`.
pub fn load(path: &Path) -> Result<Protocol, LoadError> {
    let bytes = std::fs::read(path).map_err(|source| LoadError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse_bytes(path, &bytes)
}

/// Validates protocol file contents; `path` is used only in messages.
pub fn parse_bytes(path: &Path, bytes: &[u8]) -> Result<Protocol, LoadError> {
    let text = crate::diagnostic::utf8(path, bytes).map_err(|d| LoadError::Invalid(vec![d]))?;
    parse_str(path, text, bytes)
}

fn parse_str(path: &Path, text: &str, bytes: &[u8]) -> Result<Protocol, LoadError> {
    // Many editors save UTF-8 with a byte-order mark, which TOML does not allow; accept it.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let map = SourceMap::new(path, text);
    let raw: RawProtocol = match toml::from_str(text) {
        Ok(raw) => raw,
        Err(e) => {
            let span = e.span().unwrap_or(0..0);
            let (message, help) = explain_toml_error(e.message());
            return Err(LoadError::Invalid(vec![
                map.diagnostic(span, message, help),
            ]));
        }
    };
    let mut validator = Validator {
        map: &map,
        diagnostics: Vec::new(),
        format_version: *raw.format_version.get_ref(),
        trials_per_session: MAX_TRIALS_PER_SESSION,
        levels_per_factor: MAX_LEVELS_PER_FACTOR,
        schedule_attempts: MAX_SCHEDULE_ATTEMPTS,
    };
    let protocol = validator.protocol(raw, hex_sha256(bytes));
    match protocol {
        Some(p) if validator.diagnostics.is_empty() => Ok(p),
        _ => Err(LoadError::Invalid(validator.diagnostics)),
    }
}

/// SHA-256 of `bytes` as lowercase hex (protocol, manifest and stimulus hashes).
pub fn hex_sha256(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// [`hex_sha256`] of everything `reader` yields, read in small pieces (a stimulus video of a
/// gigabyte is hashed without holding it in memory).
pub fn hex_sha256_reader(mut reader: impl std::io::Read) -> std::io::Result<String> {
    let mut hasher = Sha256::new();
    std::io::copy(&mut reader, &mut hasher)?;
    Ok(hasher
        .finalize()
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect())
}

/// Rewords serde's messages for unknown and missing keys, adding a did-you-mean.
fn explain_toml_error(message: &str) -> (String, Option<String>) {
    let message = message.trim();
    if let Some(rest) = message.strip_prefix("unknown field `")
        && let Some((field, tail)) = rest.split_once('`')
    {
        let expected: Vec<&str> = tail.split('`').skip(1).step_by(2).collect();
        let help = if expected.is_empty() {
            None
        } else {
            Some(suggestion_help(field, &expected))
        };
        return (format!("unknown key `{field}`"), help);
    }
    if let Some(rest) = message.strip_prefix("missing field `")
        && let Some((field, _)) = rest.split_once('`')
    {
        return (
            format!("missing key `{field}`"),
            Some(format!(
                "add `{field} = ...` to this table (see protocols/miencap/protocol.toml)"
            )),
        );
    }
    if message.starts_with("invalid type") {
        return (
            message.to_owned(),
            Some("check the value's type: strings need quotes, lists use [ ]".to_owned()),
        );
    }
    (message.to_owned(), None)
}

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

/// Names usable in file paths, CSV cells and template placeholders.
pub fn is_identifier(s: &str) -> bool {
    !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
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
    fn limits(&mut self, raw: Option<&Spanned<crate::format::RawLimits>>) {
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

    /// Declared levels: at least `min_count`, each a valid name, no duplicates.
    fn levels(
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

    pub(crate) fn undeclared(&mut self, name: &Str, what: &str, owner: &str, declared: &[&str]) {
        self.error(
            name.span(),
            format!("{what} `{}` is not declared in `{owner}`", name.get_ref()),
            Some(suggestion_help(name.get_ref(), declared)),
        );
    }

    fn protocol(&mut self, raw: RawProtocol, sha256: String) -> Option<Protocol> {
        if !READABLE_FORMAT_VERSIONS.contains(raw.format_version.get_ref()) {
            self.error(
                raw.format_version.span(),
                format!(
                    "unsupported format_version {}; this version of Mien reads format_version 1 and 2",
                    raw.format_version.get_ref()
                ),
                Some(format!("write format_version = {FORMAT_VERSION}")),
            );
        }
        self.identifier(&raw.study.id, "study id");
        if raw.study.version.get_ref().trim().is_empty() {
            self.error(
                raw.study.version.span(),
                "study version is empty",
                Some("e.g. version = \"1.0.0\"".to_owned()),
            );
        }
        let study = Study {
            id: raw.study.id.get_ref().clone(),
            version: raw.study.version.get_ref().clone(),
            title: raw.study.title.clone(),
            description: raw.study.description.clone(),
        };

        self.limits(raw.limits.as_ref());
        // Stages: each later stage refers to what the earlier ones declare, so it runs only
        // when those are clean; one mistake gives one message, not a cascade.
        let factors = self.factors(&raw.factors);
        let between = raw.between.as_ref().and_then(|b| self.between(b, &factors));
        let questions = self.questions(&raw.questions, &factors);
        let mut factors = factors;
        if self.format_version < 2 {
            // Format 1's record wrote the scored factor as `target_<factor>`.
            for factor in &mut factors {
                if questions
                    .iter()
                    .any(|q| q.correct_factor() == Some(&factor.name))
                {
                    factor.column = format!("target_{}", factor.name);
                }
            }
        }
        let randomization = self.randomization(raw.randomization.as_ref(), &factors);
        if !self.diagnostics.is_empty() {
            return None;
        }
        self.results_columns(&raw, &factors, between.as_ref(), &questions);
        self.needs_format_2(&raw.simulation, "[simulation]");
        let has_practice = raw
            .practice
            .as_ref()
            .is_some_and(|p| !p.sets.get_ref().is_empty());
        let texts = self.texts(
            raw.texts.as_ref(),
            self.map.path(),
            &raw.study.description,
            has_practice,
        );
        let timeline = self.timeline(raw.timeline.as_ref());
        let questionnaires = self.questionnaires(raw.questionnaires.as_ref());
        if !self.diagnostics.is_empty() {
            return None;
        }
        let stimulus_sets = self.stimulus_sets(&raw.stimulus_sets, &factors, between.as_ref());
        if !self.diagnostics.is_empty() {
            return None;
        }
        let practice = match &raw.practice {
            Some(p) => self.phase("practice", p, &stimulus_sets),
            None => Some(Phase {
                sets: Vec::new(),
                repeat: 1,
            }),
        };
        let main = self.phase("main", &raw.main, &stimulus_sets);
        if !self.diagnostics.is_empty() {
            return None;
        }
        self.timeline_fits_stimuli(raw.timeline.as_ref(), &timeline, &stimulus_sets);

        let (practice, main, randomization) = (practice?, main?, randomization?);
        let mut protocol = Protocol {
            study,
            factors,
            between,
            stimulus_sets,
            practice,
            main,
            questions,
            questionnaires,
            breaks: None,
            randomization,
            texts,
            timeline,
            simulation: crate::simulation::SimulationSpec::default(),
            report: crate::analyses::ReportPlan::default(),
            format_version: *raw.format_version.get_ref(),
            sha256,
        };
        // Sizes are counted before any trial list is built, so an absurd design is a message,
        // not an allocation failure.
        if !self.design_sizes(&raw, &protocol) {
            return None;
        }
        self.trial_counts(&raw, &protocol);
        if self.diagnostics.is_empty()
            && let Some(simulation) = &raw.simulation
            && let Some(spec) = self.simulation(simulation, &protocol)
        {
            protocol.simulation = spec;
        }
        if self.diagnostics.is_empty()
            && let Some(plan) = self.report_plan(
                raw.analyses.as_ref(),
                raw.confusions.as_ref(),
                raw.exclusions.as_ref(),
                &protocol,
            )
        {
            protocol.report = plan;
        }
        if let Some(breaks) = &raw.breaks {
            let main_count = phase_trials(&protocol, &protocol.main).len();
            if let Some(every) = self.positive(&breaks.every, "breaks.every") {
                if every >= main_count {
                    self.error(
                        breaks.every.span(),
                        format!("breaks.every = {every} but the main phase has {main_count} trials, so no break would ever be offered"),
                        Some(format!("use a number below {main_count}, or remove the [breaks] table")),
                    );
                }
                protocol.breaks = Some(Breaks {
                    every,
                    message: breaks.message.clone(),
                });
            }
        }
        Some(protocol)
    }

    /// `stimulus_ms` needs images and `clip = "loop"` needs clips among the stimulus files;
    /// otherwise the setting would silently do nothing.
    fn timeline_fits_stimuli(
        &mut self,
        raw: Option<&Spanned<crate::format::RawTimeline>>,
        timeline: &crate::texts::Timeline,
        sets: &[StimulusSet],
    ) {
        let Some(raw) = raw else { return };
        let templates: Vec<&str> = sets
            .iter()
            .flat_map(|s| s.files.values())
            .map(|t| t.0.as_str())
            .collect();
        let clips = templates.iter().any(|t| crate::model::is_clip_path(t));
        let images = templates.iter().any(|t| !crate::model::is_clip_path(t));
        if let (Some(_), false, Some(ms)) =
            (timeline.stimulus_s, images, &raw.get_ref().stimulus_ms)
        {
            self.error(
                ms.span(),
                "stimulus_ms limits how long an image shows, but every stimulus is a clip",
                Some("remove stimulus_ms (a clip plays once or loops: `clip`)".to_owned()),
            );
        }
        if let (crate::texts::ClipPlayback::Loop, false, Some(clip)) =
            (timeline.clip, clips, &raw.get_ref().clip)
        {
            self.error(
                clip.span(),
                "clip = \"loop\" loops clips, but every stimulus is an image",
                Some("remove `clip`, or name .mp4 files in the stimulus sets".to_owned()),
            );
        }
    }

    fn factors(&mut self, raw: &Spanned<Vec<RawFactor>>) -> Vec<Factor> {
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

    fn roles(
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

    fn between(&mut self, raw: &RawBetween, factors: &[Factor]) -> Option<Between> {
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

    fn stimulus_sets(
        &mut self,
        raw: &Spanned<Vec<RawStimulusSet>>,
        factors: &[Factor],
        between: Option<&Between>,
    ) -> Vec<StimulusSet> {
        if raw.get_ref().is_empty() {
            self.error(
                raw.span(),
                "the protocol declares no stimulus sets",
                Some("add a [[stimulus_sets]] table".to_owned()),
            );
        }
        let mut sets: Vec<StimulusSet> = Vec::new();
        for s in raw.get_ref() {
            if !self.identifier(&s.id, "stimulus set id") {
                continue;
            }
            if sets.iter().any(|t| &t.id == s.id.get_ref()) {
                self.error(
                    s.id.span(),
                    format!("duplicate stimulus set `{}`", s.id.get_ref()),
                    None,
                );
                continue;
            }
            if let Some(set) = self.stimulus_set(s, factors, between) {
                sets.push(set);
            }
        }
        sets
    }

    fn stimulus_set(
        &mut self,
        s: &RawStimulusSet,
        factors: &[Factor],
        between: Option<&Between>,
    ) -> Option<StimulusSet> {
        let context = format!("stimulus set `{}`", s.id.get_ref());
        let errors_before = self.diagnostics.len();
        let kind = match s.kind.get_ref().as_str() {
            "human" => StimulusKind::Human,
            "character" => StimulusKind::Character,
            other => {
                self.error(
                    s.kind.span(),
                    format!("unknown stimulus kind `{other}`"),
                    Some(suggestion_help(other, &["human", "character"])),
                );
                return None;
            }
        };
        let mut cross = Vec::new();
        for name in s.cross.iter().flat_map(|c| c.get_ref()) {
            if self.factor_ref(name, factors, &context).is_some() {
                if cross.contains(name.get_ref()) {
                    self.error(
                        name.span(),
                        format!("factor `{}` is crossed twice", name.get_ref()),
                        None,
                    );
                } else {
                    cross.push(name.get_ref().clone());
                }
            }
        }
        let mut fixed = BTreeMap::new();
        if let Some(raw_fixed) = &s.fixed {
            for (name, level) in raw_fixed.get_ref() {
                let Some(factor) = self.factor_ref(name, factors, &context) else {
                    continue;
                };
                if cross.contains(name.get_ref()) {
                    self.error(
                        name.span(),
                        format!(
                            "factor `{}` is both crossed and fixed in {context}",
                            name.get_ref()
                        ),
                        None,
                    );
                    continue;
                }
                let names: Vec<&str> = factor.level_names().collect();
                if !names.contains(&level.get_ref().as_str()) {
                    self.undeclared(level, "level", &factor.name, &names);
                    continue;
                }
                fixed.insert(name.get_ref().clone(), level.get_ref().clone());
            }
        }
        if self.diagnostics.len() > errors_before {
            return None; // Templates would only repeat the complaint about a factor.
        }
        let attributes: BTreeSet<&str> = cross
            .iter()
            .chain(fixed.keys())
            .map(String::as_str)
            .collect();
        self.needs_format_2(&s.select, "select");
        let per_cell = match s
            .select
            .as_ref()
            .and_then(|x| x.get_ref().per_cell.as_ref())
        {
            Some(n) => match self.positive(n, "per_cell") {
                Some(k) if k > MAX_PER_CELL => {
                    self.error(
                        n.span(),
                        format!("per_cell = {k}: a cell takes at most {MAX_PER_CELL} files"),
                        Some("more files per cell than that are better a factor of their own, read from the names".to_owned()),
                    );
                    1
                }
                Some(k) => k,
                None => 1,
            },
            None => 1,
        };
        let mut id_attributes = attributes.clone();
        if per_cell > 1 {
            id_attributes.insert(COPY_ATTRIBUTE);
        }
        let stimulus_id = self.template(&s.stimulus_id, &id_attributes, &context, "stimulus_id");
        if let Some(template) = &stimulus_id {
            let used: BTreeSet<&str> = template
                .placeholders()
                .unwrap_or_default()
                .into_iter()
                .collect();
            let missing: Vec<&str> = cross
                .iter()
                .map(String::as_str)
                .filter(|c| !used.contains(c))
                .collect();
            if per_cell > 1 && !used.contains(COPY_ATTRIBUTE) {
                self.error(
                    s.stimulus_id.span(),
                    format!("{context} takes per_cell = {per_cell} files of each cell, but its stimulus_id template does not use {{copy}}, so they would share one stimulus id"),
                    Some("number them with {copy}: append _{copy} to the template".to_owned()),
                );
            }
            if !missing.is_empty() {
                self.error(s.stimulus_id.span(), format!("the stimulus_id template of {context} does not use the crossed factor(s) {}, so several trials would share one stimulus id", short_list(&missing)), Some(format!("include {} in the template", missing.iter().map(|m| format!("{{{m}}}")).collect::<Vec<_>>().join(" and "))));
            }
        }
        let mut file_attributes = attributes.clone();
        file_attributes.insert(STIMULUS_ID_ATTRIBUTE);
        if let Some(b) = between {
            file_attributes.insert(b.name.as_str());
        }
        let mut files = BTreeMap::new();
        let condition_names: Vec<&str> = between
            .map(|b| b.levels.iter().map(|l| l.name.as_str()).collect())
            .unwrap_or_default();
        let mut allowed_keys = condition_names.clone();
        allowed_keys.push("default");
        let errors_before_files = self.diagnostics.len();
        for (key, value) in s.files.get_ref() {
            if !allowed_keys.contains(&key.get_ref().as_str()) {
                let owner = between.map_or("the between factor".to_owned(), |b| b.name.clone());
                self.error(
                    key.span(),
                    format!(
                        "files key `{}` is neither a level of `{owner}` nor `default`",
                        key.get_ref()
                    ),
                    Some(suggestion_help(key.get_ref(), &allowed_keys)),
                );
                continue;
            }
            if s.select.is_some() {
                if let Some(pattern) = self.file_pattern(value, &cross, &context)
                    && self.relative_path(value)
                {
                    files.insert(key.get_ref().clone(), Template(pattern.text().to_owned()));
                }
            } else if let Some(template) = self.template(value, &file_attributes, &context, "file")
            {
                if !self.relative_path(value) {
                    continue;
                }
                files.insert(key.get_ref().clone(), template);
            }
        }
        let frame_rate = self.frame_rate(s, &files, &context);
        let select = match &s.select {
            Some(raw) if self.diagnostics.len() == errors_before_files => {
                self.selection(raw, &files, factors, &cross, &fixed, per_cell, &context)
            }
            _ => None,
        };
        if !files.contains_key("default") && self.diagnostics.len() == errors_before_files {
            let missing: Vec<&str> = condition_names
                .iter()
                .copied()
                .filter(|c| !files.contains_key(*c))
                .collect();
            if !missing.is_empty() || s.files.get_ref().is_empty() {
                self.error(
                    s.files.span(),
                    format!(
                        "{context} has no stimulus file for: {}",
                        if missing.is_empty() {
                            "any condition".to_owned()
                        } else {
                            missing.join(", ")
                        }
                    ),
                    Some("add a file template per condition, or `default`".to_owned()),
                );
            }
        }
        Some(StimulusSet {
            id: s.id.get_ref().clone(),
            kind,
            description: s.description.clone(),
            cross,
            fixed,
            stimulus_id: stimulus_id?,
            files,
            select,
            frame_rate,
        })
    }

    /// `frame_rate`: required by a set whose templates name image sequences (a `#` run in a
    /// file name, only there, in one run), refused elsewhere; positive and at most 1,000.
    fn frame_rate(
        &mut self,
        s: &RawStimulusSet,
        files: &BTreeMap<String, Template>,
        context: &str,
    ) -> Option<f64> {
        self.needs_format_2(&s.frame_rate, "frame_rate");
        let mut sequences = false;
        for (key, value) in s.files.get_ref() {
            let text = value.get_ref();
            // (a selecting set's patterns refuse `#` themselves; a clip or a folder may have
            // one in its name)
            if s.select.is_some()
                || !files.contains_key(key.get_ref())
                || !crate::model::is_image_sequence(text)
            {
                continue;
            }
            let name = text.rsplit(['/', '\\']).next().unwrap_or(text);
            let runs = name
                .split(|c| c != '#')
                .filter(|run| !run.is_empty())
                .count();
            if runs > 1 {
                self.error(
                    value.span(),
                    format!("`{text}` in {context}: `#` numbers the frames of an image sequence, as one run in the file name"),
                    Some("e.g. \"frames/{stimulus_id}/f_####.png\" for f_0001.png, f_0002.png, …".to_owned()),
                );
                continue;
            }
            sequences = true;
        }
        match (&s.frame_rate, sequences) {
            (None, true) => {
                self.error(
                    s.files.span(),
                    format!(
                        "{context} names image sequences (`#` in a file name) but no frame_rate"
                    ),
                    Some("add frame_rate = 24 (frames per second) to the set".to_owned()),
                );
                None
            }
            (Some(rate), false) => {
                self.error(
                    rate.span(),
                    format!("frame_rate applies to image sequences, and {context} names none"),
                    Some("number a sequence's frames with `#` in its file template, e.g. \"f_####.png\", or remove frame_rate".to_owned()),
                );
                None
            }
            (Some(rate), true) => {
                let value = *rate.get_ref();
                if !(value > 0.0 && value <= 1000.0) {
                    self.error(
                        rate.span(),
                        format!("frame_rate = {value}: frames per second must be above 0 and at most 1000"),
                        None,
                    );
                    return None;
                }
                Some(value)
            }
            (None, false) => None,
        }
    }

    /// A `select` set's file pattern: valid [`PathPattern`] syntax, naming every crossed
    /// factor (the level a file shows is read from its name), never `{stimulus_id}` or
    /// `{copy}` (those come from the design, not from names).
    fn file_pattern(
        &mut self,
        value: &Str,
        cross: &[String],
        context: &str,
    ) -> Option<PathPattern> {
        let pattern = match PathPattern::parse(value.get_ref()) {
            Ok(p) => p,
            Err(e) => {
                let at = value.span().start
                    + 1
                    + value
                        .get_ref()
                        .char_indices()
                        .nth(e.column.saturating_sub(1))
                        .map_or(0, |(i, _)| i);
                self.error(
                    at..at + 1,
                    format!("the file pattern of {context}: {}", e.message),
                    Some("a pattern is a path with {field} placeholders and `*`, e.g. \"{speaker}-{level}-*.mp4\"".to_owned()),
                );
                return None;
            }
        };
        if value.get_ref().contains('#') {
            self.error(
                value.span(),
                format!("the file pattern of {context} holds `#`, which numbers the frames of an image sequence; a set that selects files by name picks files, not sequences"),
                Some("name the sequences with a template in a set without [stimulus_sets.select]".to_owned()),
            );
            return None;
        }
        let fields = pattern.fields();
        for reserved in ["kind", STIMULUS_SET_ATTRIBUTE] {
            if fields.contains(&reserved) {
                self.error(value.span(), format!("the file pattern of {context} names a field `{{{reserved}}}`, which the manifest uses for the stimulus's own {reserved}"), Some(format!("call the field something else, e.g. {{{reserved}_code}}")));
                return None;
            }
        }
        for reserved in [STIMULUS_ID_ATTRIBUTE, COPY_ATTRIBUTE] {
            if fields.contains(&reserved) {
                self.error(value.span(), format!("the file pattern of {context} uses `{{{reserved}}}`, but a selected file's name cannot say it: the design numbers the stimuli"), Some("name only the fields of the file names, e.g. {level}; the stimulus id comes from the stimulus_id template".to_owned()));
                return None;
            }
        }
        let missing: Vec<&str> = cross
            .iter()
            .map(String::as_str)
            .filter(|c| !fields.contains(c))
            .collect();
        if !missing.is_empty() {
            self.error(
                value.span(),
                format!(
                    "the file pattern of {context} does not name the crossed factor(s) {}, so a file's name cannot say which level it shows",
                    short_list(&missing)
                ),
                Some(format!(
                    "put {} where the names hold the level",
                    missing.iter().map(|m| format!("{{{m}}}")).collect::<Vec<_>>().join(" and ")
                )),
            );
            return None;
        }
        Some(pattern)
    }

    /// `[stimulus_sets.select]`: codes and `keep` name fields of the patterns; a factor's codes
    /// mean its declared levels; `keep` holds fields that are not crossed, at a value they can have.
    #[allow(clippy::too_many_arguments)]
    fn selection(
        &mut self,
        raw: &Spanned<crate::format::RawSelect>,
        files: &BTreeMap<String, Template>,
        factors: &[Factor],
        cross: &[String],
        fixed: &BTreeMap<String, String>,
        per_cell: usize,
        context: &str,
    ) -> Option<Selection> {
        let raw = raw.get_ref();
        let mut fields: BTreeSet<String> = BTreeSet::new();
        for template in files.values() {
            if let Ok(pattern) = PathPattern::parse(&template.0) {
                fields.extend(pattern.fields().into_iter().map(str::to_owned));
            }
        }
        let field_names: Vec<&str> = fields.iter().map(String::as_str).collect();
        let errors_before = self.diagnostics.len();
        let mut codes = BTreeMap::new();
        for (field, table) in raw.codes.iter().flat_map(|c| c.get_ref()) {
            if !fields.contains(field.get_ref()) {
                self.error(
                    field.span(),
                    format!(
                        "codes for `{}`, which the file pattern of {context} does not name",
                        field.get_ref()
                    ),
                    Some(suggestion_help(field.get_ref(), &field_names)),
                );
                continue;
            }
            let factor = factors.iter().find(|f| &f.name == field.get_ref());
            let mut map = BTreeMap::new();
            for (text, meaning) in table.get_ref() {
                if let Some(factor) = factor {
                    let names: Vec<&str> = factor.level_names().collect();
                    if !names.contains(&meaning.get_ref().as_str()) {
                        self.undeclared(meaning, "level", &factor.name, &names);
                        continue;
                    }
                } else if !is_identifier(meaning.get_ref()) {
                    self.identifier(meaning, "code meaning");
                    continue;
                }
                map.insert(text.get_ref().clone(), meaning.get_ref().clone());
            }
            codes.insert(field.get_ref().clone(), map);
        }
        let mut keep = BTreeMap::new();
        for (field, value) in raw.keep.iter().flat_map(|k| k.get_ref()) {
            if !fields.contains(field.get_ref()) {
                self.error(
                    field.span(),
                    format!(
                        "keep names `{}`, which the file pattern of {context} does not name",
                        field.get_ref()
                    ),
                    Some(suggestion_help(field.get_ref(), &field_names)),
                );
                continue;
            }
            if cross.contains(field.get_ref()) {
                self.error(
                    field.span(),
                    format!("keep fixes `{}`, a factor {context} crosses", field.get_ref()),
                    Some("a crossed factor takes each of its levels; to hold it at one, move it from `cross` to `fixed`".to_owned()),
                );
                continue;
            }
            if fixed.contains_key(field.get_ref()) {
                self.error(
                    field.span(),
                    format!("keep repeats `{}`, which `fixed` already holds at `{}`", field.get_ref(), fixed[field.get_ref()]),
                    Some("a fixed factor's files are those of its level already; remove it from keep".to_owned()),
                );
                continue;
            }
            if let Some(map) = codes.get(field.get_ref())
                && !map.values().any(|v| v == value.get_ref())
            {
                let meanings: Vec<&str> = map.values().map(String::as_str).collect();
                self.error(
                    value.span(),
                    format!(
                        "keep `{}` = `{}`, but the codes of `{}` mean none such",
                        field.get_ref(),
                        value.get_ref(),
                        field.get_ref()
                    ),
                    Some(suggestion_help(value.get_ref(), &meanings)),
                );
                continue;
            }
            keep.insert(field.get_ref().clone(), value.get_ref().clone());
        }
        (self.diagnostics.len() == errors_before).then_some(Selection {
            codes,
            keep,
            per_cell,
        })
    }

    /// A stimulus path must stay inside the stimulus folder.
    fn relative_path(&mut self, value: &Str) -> bool {
        let path = Path::new(value.get_ref());
        let escapes = path.is_absolute()
            || value.get_ref().starts_with('\\')
            || path
                .components()
                .any(|c| !matches!(c, Component::Normal(_) | Component::CurDir));
        if escapes {
            self.error(
                value.span(),
                format!(
                    "stimulus path `{}` leaves the stimulus folder",
                    value.get_ref()
                ),
                Some(
                    "use a relative path without `..`, e.g. \"images/{stimulus_id}.png\""
                        .to_owned(),
                ),
            );
        }
        !escapes
    }

    fn template(
        &mut self,
        value: &Str,
        allowed: &BTreeSet<&str>,
        context: &str,
        what: &str,
    ) -> Option<Template> {
        let template = Template(value.get_ref().clone());
        match template.placeholders() {
            Err(offset) => {
                let at = value.span().start + 1 + offset;
                self.error(
                    at..at + 1,
                    format!("unclosed `{{` in the {what} template of {context}"),
                    Some("placeholders look like {factor}, a factor's name in braces".to_owned()),
                );
                None
            }
            Ok(names) => {
                let mut ok = true;
                for name in names {
                    if !allowed.contains(name) {
                        let candidates: Vec<&str> = allowed.iter().copied().collect();
                        self.error(value.span(), format!("the {what} template of {context} uses `{{{name}}}`, which this set does not define"), Some(suggestion_help(name, &candidates)));
                        ok = false;
                    }
                }
                if template.0.trim().is_empty() {
                    self.error(
                        value.span(),
                        format!("the {what} template of {context} is empty"),
                        None,
                    );
                    ok = false;
                }
                ok.then_some(template)
            }
        }
    }

    fn phase(&mut self, name: &str, raw: &RawPhase, sets: &[StimulusSet]) -> Option<Phase> {
        if name == "main" && raw.sets.get_ref().is_empty() {
            self.error(
                raw.sets.span(),
                "the main phase names no stimulus sets",
                Some("e.g. sets = [\"human\", \"characters\"]".to_owned()),
            );
        }
        let ids: Vec<&str> = sets.iter().map(|s| s.id.as_str()).collect();
        let mut out = Vec::new();
        for set in raw.sets.get_ref() {
            if ids.contains(&set.get_ref().as_str()) {
                out.push(set.get_ref().clone());
            } else {
                self.error(
                    set.span(),
                    format!(
                        "{name} phase names stimulus set `{}`, which is not declared",
                        set.get_ref()
                    ),
                    Some(suggestion_help(set.get_ref(), &ids)),
                );
            }
        }
        let repeat = match &raw.repeat {
            None => 1,
            Some(r) => self.positive(r, "repeat")?,
        };
        Some(Phase { sets: out, repeat })
    }

    /// Every stimulus set and phase within [`MAX_TRIALS_PER_SESSION`], counted by
    /// multiplication (checked) before anything is expanded. False when one is not.
    fn design_sizes(&mut self, raw: &RawProtocol, protocol: &Protocol) -> bool {
        let errors_before = self.diagnostics.len();
        // A selecting set has per_cell stimuli in each cell of its crossing.
        let set_size = |set: &StimulusSet| -> Option<usize> {
            let copies = set.select.as_ref().map_or(1, |s| s.per_cell);
            set.cross.iter().try_fold(copies, |n, name| {
                n.checked_mul(protocol.factor(name).map_or(1, |f| f.levels.len()))
            })
        };
        for (set, raw_set) in protocol
            .stimulus_sets
            .iter()
            .zip(raw.stimulus_sets.get_ref())
        {
            let size = set_size(set);
            let limit = self.trials_per_session;
            if size.is_none_or(|n| n > limit) {
                let levels: Vec<String> = set
                    .cross
                    .iter()
                    .filter_map(|name| protocol.factor(name))
                    .map(|f| f.levels.len().to_string())
                    .collect();
                self.error(
                    raw_set.cross.as_ref().map_or(raw_set.id.span(), Spanned::span),
                    format!(
                        "stimulus set `{}` crosses {} levels, {} stimuli; a session has at most {limit} trials",
                        set.id,
                        levels.join(" × "),
                        size.map_or_else(|| "more than 2^64".to_owned(), |n| n.to_string())
                    ),
                    Some(format!("cross fewer factors or levels, or split the study; a design that really needs more sets [limits] trials_per_session = N (at most {CEILING_TRIALS_PER_SESSION})")),
                );
            }
        }
        if self.diagnostics.len() > errors_before {
            return false;
        }
        let phases = [
            ("main", Some(&raw.main), &protocol.main),
            ("practice", raw.practice.as_ref(), &protocol.practice),
        ];
        for (name, raw_phase, phase) in phases {
            let Some(raw_phase) = raw_phase else { continue };
            let one_pass: usize = phase
                .sets
                .iter()
                .filter_map(|id| protocol.stimulus_set(id))
                .filter_map(set_size)
                .sum();
            let total = one_pass.checked_mul(phase.repeat);
            let limit = self.trials_per_session;
            if total.is_none_or(|n| n > limit) {
                self.error(
                    raw_phase.repeat.as_ref().map_or(raw_phase.sets.span(), Spanned::span),
                    format!(
                        "the {name} phase would have {} trials ({one_pass} × {} repeats); a session has at most {limit}",
                        total.map_or_else(|| "more than 2^64".to_owned(), |n| n.to_string()),
                        phase.repeat
                    ),
                    Some(format!("lower `repeat`, or use fewer stimuli per phase; a session that really needs more sets [limits] trials_per_session = N (at most {CEILING_TRIALS_PER_SESSION})")),
                );
            }
        }
        self.diagnostics.len() == errors_before
    }

    fn trial_counts(&mut self, raw_protocol: &RawProtocol, protocol: &Protocol) {
        let phases = [
            ("main", Some(&raw_protocol.main), &protocol.main),
            (
                "practice",
                raw_protocol.practice.as_ref(),
                &protocol.practice,
            ),
        ];
        for (name, raw, phase) in phases {
            let Some(raw) = raw else { continue };
            let trials = phase_trials(protocol, phase);
            if let Some(expected) = &raw.expected_trials
                && usize::try_from(*expected.get_ref()).ok() != Some(trials.len())
            {
                let per_set: Vec<String> = phase
                    .sets
                    .iter()
                    .filter_map(|id| protocol.stimulus_set(id))
                    .map(|s| format!("{} {}", crate::design::set_trials(protocol, s).len(), s.id))
                    .collect();
                self.error(
                    expected.span(),
                    format!(
                        "the {name} phase yields {} trials ({}{}), but expected_trials = {}",
                        trials.len(),
                        per_set.join(" + "),
                        if phase.repeat > 1 {
                            format!(", × {} repeats", phase.repeat)
                        } else {
                            String::new()
                        },
                        expected.get_ref()
                    ),
                    Some("fix the design (sets, levels, repeat) or expected_trials".to_owned()),
                );
            }
        }
        let mut seen: BTreeMap<String, String> = BTreeMap::new();
        for set in &protocol.stimulus_sets {
            for trial in crate::design::set_trials(protocol, set) {
                if let Some(other) = seen.insert(trial.stimulus_id.clone(), set.id.clone())
                    && other != set.id
                {
                    let span = raw_protocol
                        .stimulus_sets
                        .get_ref()
                        .iter()
                        .find(|r| r.id.get_ref() == &set.id)
                        .map_or(0..0, |r| r.stimulus_id.span());
                    self.error(
                        span,
                        format!(
                            "stimulus id `{}` is produced by both stimulus sets `{other}` and `{}`",
                            trial.stimulus_id, set.id
                        ),
                        Some(
                            "make the stimulus_id templates distinct, e.g. with a prefix"
                                .to_owned(),
                        ),
                    );
                }
            }
        }
    }

    fn questions(&mut self, raw: &Spanned<Vec<RawQuestion>>, factors: &[Factor]) -> Vec<Question> {
        if raw.get_ref().is_empty() {
            self.error(
                raw.span(),
                "the protocol asks no questions",
                Some("add [[questions]] tables".to_owned()),
            );
        }
        let mut out: Vec<Question> = Vec::new();
        for q in raw.get_ref() {
            if !self.identifier(&q.id, "question id") {
                continue;
            }
            if out.iter().any(|o| &o.id == q.id.get_ref()) {
                self.error(
                    q.id.span(),
                    format!("duplicate question `{}`", q.id.get_ref()),
                    None,
                );
                continue;
            }
            if let Some(question) = self.question(q, factors) {
                out.push(question);
            }
        }
        self.keys_across_questions(raw.get_ref(), &out);
        out
    }

    /// A key answers one question: no key bound in two questions, and no digit 1–9 bound by
    /// one question while another takes the default digits.
    fn keys_across_questions(&mut self, raw: &[RawQuestion], questions: &[Question]) {
        let digits_taken = questions.iter().find(|q| q.takes_default_digits());
        let mut bound: BTreeMap<String, String> = BTreeMap::new();
        for q in questions {
            let Some(keys) = raw
                .iter()
                .find(|r| r.id.get_ref() == &q.id)
                .and_then(|r| r.keys.as_ref())
            else {
                continue;
            };
            for key in keys.get_ref().values() {
                let name = key.get_ref().to_lowercase();
                if let Some(other) = bound.get(&name).filter(|other| **other != q.id) {
                    self.error(
                        key.span(),
                        format!(
                            "key `{name}` is bound by questions `{other}` and `{}`",
                            q.id
                        ),
                        Some("each key answers one question".to_owned()),
                    );
                    continue;
                }
                let digit = name.len() == 1 && ("1"..="9").contains(&name.as_str());
                if let Some(taker) = digits_taken.filter(|taker| digit && taker.id != q.id) {
                    self.error(
                        key.span(),
                        format!(
                            "key `{name}` is bound by question `{}`, but question `{}` answers digits 1–9 by default",
                            q.id, taker.id
                        ),
                        Some(format!("give `{}` keys of its own, or bind `{}` to a letter", taker.id, q.id)),
                    );
                    continue;
                }
                bound.insert(name, q.id.clone());
            }
        }
    }

    fn forbid<T>(&mut self, field: &Option<Spanned<T>>, name: &str, kind: &str) {
        if let Some(v) = field {
            self.error(
                v.span(),
                format!("`{name}` does not apply to a {kind} question"),
                None,
            );
        }
    }

    fn question(&mut self, q: &RawQuestion, factors: &[Factor]) -> Option<Question> {
        let context = format!("question `{}`", q.id.get_ref());
        let kind_name = q.kind.get_ref().as_str();
        if !["choice", "scale", "slider"].contains(&kind_name) {
            self.error(
                q.kind.span(),
                format!("unknown question kind `{kind_name}`"),
                Some(suggestion_help(kind_name, &["choice", "scale", "slider"])),
            );
            return None;
        }
        if kind_name == "slider" && self.format_version < 2 {
            self.needs_format_2(&Some(q.kind.clone()), "kind = \"slider\"");
        }
        self.needs_format_2(&q.rt_column, "rt_column");
        self.needs_format_2(&q.required, "required");
        self.needs_format_2(&q.order, "order");
        self.needs_format_2(&q.correct_column, "correct_column");
        self.needs_format_2(&q.keys, "keys");
        let kind = match kind_name {
            "choice" => self.choice(q, factors, &context)?,
            "scale" => self.scale(q, &context)?,
            _ => self.slider(q, &context)?,
        };
        let id = q.id.get_ref().clone();
        Some(Question {
            column: q
                .column
                .as_ref()
                .map_or_else(|| id.clone(), |c| c.get_ref().clone()),
            rt_column: q.rt_column.as_ref().map_or_else(
                || self.default_rt_column(&id, &kind, q.column.as_ref()),
                |c| c.get_ref().clone(),
            ),
            required: q.required.as_ref().is_none_or(|r| *r.get_ref()),
            prompt: q.prompt.get_ref().clone(),
            id,
            kind,
        })
    }

    /// `rt_<id>_s`; in format 1, whose record had fixed columns, the names it wrote:
    /// `rt_choice_s` for the choice, `rt_<column without "rating_">_s` for a scale.
    fn default_rt_column(&self, id: &str, kind: &QuestionKind, column: Option<&Str>) -> String {
        if self.format_version >= 2 {
            return format!("rt_{id}_s");
        }
        match (kind, column) {
            (QuestionKind::Choice { .. }, _) => "rt_choice_s".to_owned(),
            (_, Some(column)) => {
                let column = column.get_ref();
                format!("rt_{}_s", column.strip_prefix("rating_").unwrap_or(column))
            }
            _ => format!("rt_{id}_s"),
        }
    }

    fn choice(
        &mut self,
        q: &RawQuestion,
        factors: &[Factor],
        context: &str,
    ) -> Option<QuestionKind> {
        self.forbid(&q.min, "min", "choice");
        self.forbid(&q.max, "max", "choice");
        self.forbid(&q.min_label, "min_label", "choice");
        self.forbid(&q.max_label, "max_label", "choice");
        let Some(options) = &q.options else {
            self.error(
                q.kind.span(),
                format!("{context} is a choice but has no `options`"),
                Some("e.g. options = [\"yes\", \"no\"]".to_owned()),
            );
            return None;
        };
        let options_levels = self.levels(q.id.get_ref(), options, q.labels.as_ref(), 2);
        let correct_factor = match &q.correct_factor {
            None => None,
            Some(name) => {
                let factor = self.factor_ref(name, factors, context)?;
                let missing: Vec<&str> = factor
                    .level_names()
                    .filter(|l| !options_levels.iter().any(|o| o.name == *l))
                    .collect();
                if !missing.is_empty() {
                    self.error(options.span(), format!("{context} is scored against `{}`, but its options lack the level(s) {}", factor.name, short_list(&missing)), Some("every level of the scored factor must be an option".to_owned()));
                }
                Some(factor.name.clone())
            }
        };
        if correct_factor.is_none()
            && let Some(column) = &q.correct_column
        {
            self.error(
                column.span(),
                format!("{context} has a correct_column but no correct_factor to score against"),
                Some("add correct_factor = \"<factor>\", or remove correct_column".to_owned()),
            );
        }
        let order = match q.order.as_ref().map(|o| (o.get_ref().as_str(), o.span())) {
            None | Some(("fixed", _)) => OptionOrder::Fixed,
            Some(("shuffle", _)) => OptionOrder::Shuffle,
            Some((other, span)) => {
                self.error(
                    span,
                    format!("unknown option order `{other}`"),
                    Some(suggestion_help(other, &["fixed", "shuffle"])),
                );
                OptionOrder::Fixed
            }
        };
        let names: Vec<String> = options_levels.iter().map(|o| o.name.clone()).collect();
        let keys = self.keys(q, context, |name| {
            names.iter().any(|n| n == name).then(|| name.to_owned())
        });
        Some(QuestionKind::Choice {
            correct_column: correct_factor.as_ref().map(|_| {
                q.correct_column.as_ref().map_or_else(
                    // Format 1 had one scored choice and one correctness column.
                    || match self.format_version {
                        1 => "correct".to_owned(),
                        _ => format!("{}_correct", q.id.get_ref()),
                    },
                    |c| c.get_ref().clone(),
                )
            }),
            options: options_levels,
            order,
            correct_factor,
            keys,
        })
    }

    /// `keys = { <option or point> = "<key>" }`: each target known (`parse` gives its stored
    /// form), each key a known key name, no key twice in the question.
    fn keys<T: Ord>(
        &mut self,
        q: &RawQuestion,
        context: &str,
        parse: impl Fn(&str) -> Option<T>,
    ) -> BTreeMap<T, String> {
        let mut out = BTreeMap::new();
        let Some(keys) = &q.keys else {
            return out;
        };
        let mut used: BTreeMap<String, Range<usize>> = BTreeMap::new();
        for (target, key) in keys.get_ref() {
            let Some(parsed) = parse(target.get_ref()) else {
                self.error(
                    target.span(),
                    format!(
                        "{context} gives a key to `{}`, which is not one of its answers",
                        target.get_ref()
                    ),
                    Some("name an option (choice) or a point of the scale".to_owned()),
                );
                continue;
            };
            let name = key.get_ref().to_lowercase();
            if !KEY_NAMES.contains(&name.as_str()) {
                self.error(
                    key.span(),
                    format!("unknown key `{}`", key.get_ref()),
                    Some(format!(
                        "{} (letters, digits, space, f1–f12; Enter and Escape belong to the session)",
                        suggestion_help(&name, KEY_NAMES)
                    )),
                );
                continue;
            }
            if let Some(first) = used.get(&name) {
                let line = self.line_of(first);
                self.error(
                    key.span(),
                    format!("key `{name}` answers two things in {context}"),
                    Some(format!("it is already given on line {line}")),
                );
                continue;
            }
            if out.contains_key(&parsed) {
                self.error(
                    target.span(),
                    format!("{context} gives `{}` a second key", target.get_ref()),
                    Some("each option or point gets one key".to_owned()),
                );
                continue;
            }
            used.insert(name.clone(), key.span());
            out.insert(parsed, name);
        }
        out
    }

    /// The `min`/`max`/anchor labels a scale and a slider share.
    fn range(&mut self, q: &RawQuestion, context: &str) -> Option<(f64, f64, String, String)> {
        self.forbid(&q.options, "options", q.kind.get_ref());
        self.forbid(&q.correct_factor, "correct_factor", q.kind.get_ref());
        self.forbid(&q.correct_column, "correct_column", q.kind.get_ref());
        self.forbid(&q.labels, "labels", q.kind.get_ref());
        self.forbid(&q.order, "order", q.kind.get_ref());
        let (Some(min), Some(max)) = (&q.min, &q.max) else {
            self.error(
                q.kind.span(),
                format!(
                    "{context} is a {} and needs both `min` and `max`",
                    q.kind.get_ref()
                ),
                Some("e.g. min = 1, max = 7".to_owned()),
            );
            return None;
        };
        for bound in [min, max] {
            if !bound.get_ref().is_finite() {
                self.error(
                    bound.span(),
                    format!("{context}: `{}` is not a finite number", bound.get_ref()),
                    None,
                );
                return None;
            }
        }
        if min.get_ref() >= max.get_ref() {
            self.error(
                min.span(),
                format!(
                    "{} min ({}) must be less than max ({})",
                    q.kind.get_ref(),
                    min.get_ref(),
                    max.get_ref()
                ),
                Some("e.g. min = 1, max = 7".to_owned()),
            );
            return None;
        }
        let label = |l: &Option<Str>| l.as_ref().map(|s| s.get_ref().clone());
        let (Some(min_label), Some(max_label)) = (label(&q.min_label), label(&q.max_label)) else {
            self.error(
                q.kind.span(),
                format!("{context} needs anchor labels `min_label` and `max_label`"),
                Some("e.g. min_label = \"Not at all\", max_label = \"Extremely\"".to_owned()),
            );
            return None;
        };
        Some((*min.get_ref(), *max.get_ref(), min_label, max_label))
    }

    fn scale(&mut self, q: &RawQuestion, context: &str) -> Option<QuestionKind> {
        let (min, max, min_label, max_label) = self.range(q, context)?;
        let mut integers = Vec::new();
        for (value, bound) in [(min, &q.min), (max, &q.max)] {
            // Points are whole numbers small enough to be buttons; f64 holds them exactly.
            if value.fract() != 0.0 || value.abs() > 1e9 {
                let span = bound.as_ref().map_or(0..0, Spanned::span);
                self.error(
                    span,
                    format!("{context}: a scale's ends are whole numbers, found {value}"),
                    Some("use kind = \"slider\" for a continuous answer".to_owned()),
                );
                return None;
            }
            integers.push(value as i64);
        }
        let (min, max) = (integers[0], integers[1]);
        if max - min + 1 > MAX_SCALE_POINTS {
            self.error(
                q.max.as_ref().map_or(0..0, Spanned::span),
                format!(
                    "{context} has {} points; a scale has at most {MAX_SCALE_POINTS} (each is a button)",
                    max - min + 1
                ),
                Some("use kind = \"slider\" for a fine-grained answer".to_owned()),
            );
            return None;
        }
        let keys = self.keys(q, context, |point| {
            point
                .trim()
                .parse::<i64>()
                .ok()
                .filter(|p| (min..=max).contains(p))
        });
        Some(QuestionKind::Scale {
            min,
            max,
            min_label,
            max_label,
            keys,
        })
    }

    fn slider(&mut self, q: &RawQuestion, context: &str) -> Option<QuestionKind> {
        self.forbid(&q.keys, "keys", "slider");
        let (min, max, min_label, max_label) = self.range(q, context)?;
        for (value, bound) in [(min, &q.min), (max, &q.max)] {
            // Within ±1e9 the positions a pointer gives are finite and distinct.
            if value.abs() > 1e9 {
                self.error(
                    bound.as_ref().map_or(0..0, Spanned::span),
                    format!("{context}: a slider's ends must lie within ±1e9, found {value}"),
                    Some("rescale the slider, e.g. min = 0, max = 100".to_owned()),
                );
                return None;
            }
        }
        Some(QuestionKind::Slider {
            min,
            max,
            min_label,
            max_label,
        })
    }

    /// Every results column (metadata, the between factor, each factor and its roles, each
    /// question's answer, correctness and response time) is a valid name and unique.
    fn results_columns(
        &mut self,
        raw: &RawProtocol,
        factors: &[Factor],
        between: Option<&Between>,
        questions: &[Question],
    ) {
        let mut seen: BTreeMap<String, String> = crate::record::METADATA_COLUMNS
            .iter()
            .map(|c| {
                (
                    (*c).to_owned(),
                    "a column Mien writes on every row".to_owned(),
                )
            })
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
                    crate::record::role_column(&f.column),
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

    fn randomization(
        &mut self,
        raw: Option<&RawRandomization>,
        factors: &[Factor],
    ) -> Option<Randomization> {
        let Some(raw) = raw else {
            return Some(Randomization {
                seed: DEFAULT_SEED,
                order: Order::Shuffle,
                max_run: BTreeMap::new(),
                max_attempts: DEFAULT_MAX_ATTEMPTS,
            });
        };
        let seed = match &raw.seed {
            None => DEFAULT_SEED,
            Some(s) => match u64::try_from(*s.get_ref()) {
                Ok(v) => v,
                Err(_) => {
                    self.error(
                        s.span(),
                        format!("seed must be a non-negative integer, found {}", s.get_ref()),
                        None,
                    );
                    return None;
                }
            },
        };
        let order = match raw.order.as_ref().map(|o| (o.get_ref().as_str(), o.span())) {
            None | Some(("shuffle", _)) => Order::Shuffle,
            Some(("fixed", _)) => Order::Fixed,
            Some((other, span)) => {
                self.error(
                    span,
                    format!("unknown order `{other}`"),
                    Some(suggestion_help(other, &["shuffle", "fixed"])),
                );
                return None;
            }
        };
        let mut attributes: Vec<&str> = factors.iter().map(|f| f.name.as_str()).collect();
        attributes.extend([STIMULUS_ID_ATTRIBUTE, STIMULUS_SET_ATTRIBUTE]);
        let mut max_run = BTreeMap::new();
        let check_attribute = |this: &mut Self, name: &Str| -> bool {
            if attributes.contains(&name.get_ref().as_str()) {
                return true;
            }
            let help = match did_you_mean(name.get_ref(), attributes.iter().copied()) {
                Some(best) => format!(
                    "did you mean `{best}`? constraints apply to factors, `stimulus_id` and `stimulus_set`"
                ),
                None => format!("constraints apply to: {}", attributes.join(", ")),
            };
            this.error(
                name.span(),
                format!(
                    "constraint on `{}`, which is neither a factor nor a trial attribute",
                    name.get_ref()
                ),
                Some(help),
            );
            false
        };
        for name in raw.no_repeat.iter().flat_map(|n| n.get_ref()) {
            if check_attribute(self, name) {
                max_run.insert(name.get_ref().clone(), 1);
            }
        }
        if let Some(runs) = &raw.max_run {
            for (name, length) in runs.get_ref() {
                if check_attribute(self, name)
                    && let Some(length) = self.positive(length, "max_run length")
                {
                    let entry = max_run.entry(name.get_ref().clone()).or_insert(length);
                    *entry = (*entry).min(length);
                }
            }
        }
        if order == Order::Fixed && !max_run.is_empty() {
            let span = raw.order.as_ref().map_or(0..0, Spanned::span);
            self.error(
                span,
                "order = \"fixed\" cannot satisfy run constraints",
                Some("use order = \"shuffle\" or remove no_repeat/max_run".to_owned()),
            );
        }
        let max_attempts = match &raw.max_attempts {
            None => DEFAULT_MAX_ATTEMPTS,
            Some(m) => {
                let n = self.positive(m, "max_attempts")?;
                if n > self.schedule_attempts {
                    self.error(
                        m.span(),
                        format!(
                            "max_attempts = {n} is more schedule search than allowed, {}",
                            self.schedule_attempts
                        ),
                        Some(format!(
                            "the default ({DEFAULT_MAX_ATTEMPTS}) finds orders for any satisfiable constraints seen so far; a design that really needs more sets [limits] schedule_attempts = N (at most {CEILING_SCHEDULE_ATTEMPTS})"
                        )),
                    );
                    return None;
                }
                n
            }
        };
        Some(Randomization {
            seed,
            order,
            max_run,
            max_attempts,
        })
    }
}
