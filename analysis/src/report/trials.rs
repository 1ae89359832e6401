//! Reading trial CSVs — Mien's own, or other tools' through a column and level mapping — into
//! plain [`Trial`] rows laid out by the protocol: its between factor, its factors and its
//! questions, each under the column the protocol names (`--map` maps those names to another
//! tool's). Every value is checked as it is read — declared levels, options, a scale's points,
//! a slider's range — and refused with its file, line and column, so no row is silently
//! dropped or misread.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use protocols::Protocol;
use protocols::model::QuestionKind;

use crate::load::MISSING_VALUES;
use crate::scan::ScanError;

/// Mien's metadata columns the report reads where a file has them.
const PARTICIPANT: &str = "participant_id";
const OPTIONAL_METADATA: &[&str] = &[
    "protocol_sha256",
    "is_practice",
    "session_id",
    "trial_index",
    "stimulus_set",
    "stimulus_id",
];

/// How another tool's file maps onto Mien's columns and levels.
#[derive(Debug, Clone, Default)]
pub struct Mapping {
    /// Mien column (as the protocol names it) → the file's column, e.g. `participant_id` →
    /// `subject_nr`.
    pub columns: BTreeMap<String, String>,
    /// The file's level → Mien's level, applied to every design and answer column, e.g.
    /// `happy` → `happiness`.
    pub levels: BTreeMap<String, String>,
    /// Keep only rows whose (file) column equals the value, e.g. jsPsych's
    /// `trial_type=html-button-response`; applied before anything else.
    pub filters: Vec<(String, String)>,
    /// How the files are read: separator, decimal comma, sheet, columns from the path.
    pub input: crate::input::ReadOptions,
}

/// One presented trial.
#[derive(Debug, Clone, PartialEq)]
pub struct Trial {
    pub participant: String,
    pub session: String,
    /// The participant's level of the between factor; `None` when the protocol has none.
    pub group: Option<String>,
    pub is_practice: bool,
    /// The stimulus set: the file's `stimulus_set`, or the one set whose factors the row's
    /// levels match.
    pub stimulus_set: String,
    pub stimulus_id: Option<String>,
    /// Factor name → level, for the factors the row has a level of.
    pub levels: BTreeMap<String, String>,
    /// Per question of the protocol (in its order): the answer as written (a choice's option).
    pub answers: Vec<Option<String>>,
    /// Per question: a scale's or slider's answer as a number.
    pub values: Vec<Option<f64>>,
    /// Per question: 1/0 for a choice scored against a factor (taken from its correct
    /// column, or computed from the answer and the level).
    pub correct: Vec<Option<f64>>,
    /// Seconds from the onset to the first answer (the smallest of the questions' response
    /// times the file has).
    pub first_rt_s: Option<f64>,
    /// Every required question answered.
    pub answered: bool,
    /// A paired trial's members' levels of the compared factor, in place order (`a_level`,
    /// `b_level`), where the file has them.
    pub pair_levels: Option<(String, String)>,
    /// Where the row is: its file and 1-based line, for messages.
    pub file: PathBuf,
    pub line: usize,
}

impl Trial {
    /// `file:line`, for messages.
    pub fn place(&self) -> String {
        format!("{}:{}", self.file.display(), self.line)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum TrialsError {
    #[error("{path}: cannot read: {message}")]
    Read { path: PathBuf, message: String },
    /// A structural fault, already `path:line:column: message`.
    #[error("{0}")]
    Scan(String),
    #[error(transparent)]
    Find(#[from] crate::input::FindError),
    #[error("{path}:1: no column `{column}`{}\n  help: the file's columns are: {available}; map another column with --map {ours}=THEIRS", suggestion.as_ref().map_or(String::new(), |s| format!("; did you mean `{s}`?")))]
    MissingColumn {
        path: PathBuf,
        column: String,
        ours: String,
        suggestion: Option<String>,
        available: String,
    },
    #[error(
        "{place}: participant {participant} session {session} repeats trial_index {trial_index} (first at {first})\n  help: a trial is recorded once; a copied or merged file holds it twice — remove the duplicate file or rows"
    )]
    Duplicate {
        place: String,
        first: String,
        participant: String,
        session: String,
        trial_index: String,
    },
    #[error(
        "{path}:{line}:{column_number}: column `{column}` holds `{value}`, expected {expected}"
    )]
    BadValue {
        path: PathBuf,
        line: usize,
        column: String,
        column_number: usize,
        value: String,
        expected: String,
    },
    #[error(
        "{place}: {what} `{value}` is not a level of the protocol's `{factor}` ({declared})\n  help: map it with --recode {value}=LEVEL, or pass the protocol the data were collected with (--protocol)"
    )]
    UnknownLevel {
        what: String,
        value: String,
        place: String,
        factor: String,
        declared: String,
    },
    #[error(
        "{place}: {column} = {value} is outside the protocol's {kind} {min}–{max}\n  help: the answers must be the {kind}'s {points}; check the file, or pass the protocol the data were collected with (--protocol)"
    )]
    OutOfScale {
        place: String,
        column: String,
        value: f64,
        kind: &'static str,
        points: &'static str,
        min: f64,
        max: f64,
    },
    #[error(
        "{place}: this row was collected with protocol_sha256 {found}…, the rows from {first_place} with {first}…: the inputs are sessions of two different protocols (or versions of one)\n  help: report each protocol's sessions separately, with the protocol each ran (--protocol FILE)"
    )]
    OtherProtocol {
        place: String,
        found: String,
        first: String,
        first_place: String,
    },
    #[error(
        "{place}: participant {participant} is in {detail}\n  help: one participant's sessions must agree; two labs or computers may have given one id to two people — rename one participant's files and rows, or leave a folder out"
    )]
    ParticipantDisagrees {
        place: String,
        participant: String,
        /// "`media` `video` here but `image` at FILE:LINE".
        detail: String,
    },
    #[error(
        "{place}: the row's levels ({levels}) match no stimulus set of the protocol\n  help: a row has a level of exactly the factors its set crosses or fixes; add a stimulus_set column, or check the mapping (--map, --recode)"
    )]
    NoSet { place: String, levels: String },
}

/// Mien's trial files under `inputs`: folders are searched recursively for `*_trials.csv`
/// ([`crate::input::find_files`]; `options` for its size limit, without a path pattern).
pub fn find_trial_files(
    inputs: &[PathBuf],
    options: &crate::input::ReadOptions,
) -> Result<Vec<PathBuf>, TrialsError> {
    let options = crate::input::ReadOptions {
        path_pattern: None,
        ..options.clone()
    };
    Ok(crate::input::find_files(inputs, &options)?)
}

/// The file's column names and the rows the filters keep, read once with the csv crate.
pub(crate) fn read_rows(
    path: &Path,
    mapping: &Mapping,
) -> Result<(Vec<String>, Vec<csv::StringRecord>), TrialsError> {
    let filters = &mapping.filters;
    let crate::input::Table { names, mut rows } = crate::input::read_table(path, &mapping.input)
        .map_err(|e| match e {
            ScanError::Io(message) => TrialsError::Read {
                path: path.to_path_buf(),
                message,
            },
            other => TrialsError::Scan(other.describe(path)),
        })?;
    for (column, value) in filters {
        let Some(index) = names.iter().position(|n| n == column) else {
            return Err(TrialsError::MissingColumn {
                path: path.to_path_buf(),
                column: column.clone(),
                ours: column.clone(),
                suggestion: None,
                available: protocols::diagnostic::short_list(&names),
            });
        };
        rows.retain(|r| r.get(index).map(str::trim) == Some(value.as_str()));
    }
    Ok((names, rows))
}

/// Reads every file's trials (practice rows included; `is_practice` marks them).
///
/// Every row of every file must carry one protocol hash (where the files have the column):
/// sessions of two protocols do not make one report.
///
/// Where the files have a `trial_index` column, a (participant, session, trial_index) seen twice
/// — in one file or across files — is refused: counting a trial twice would bias every mean.
pub fn read_trials(
    files: &[PathBuf],
    protocol: &Protocol,
    mapping: &Mapping,
) -> Result<Trials, TrialsError> {
    let mut trials: Vec<Trial> = Vec::new();
    let mut seen: BTreeMap<(String, String, String), String> = BTreeMap::new();
    let mut hash: Option<(String, String)> = None;
    for path in files {
        read_file(path, protocol, mapping, &mut trials, &mut seen, &mut hash)?;
    }
    // Merged folders: every participant's rows agree on the between level.
    let mut first: BTreeMap<&str, &Trial> = BTreeMap::new();
    for t in &trials {
        let earlier = *first.entry(t.participant.as_str()).or_insert(t);
        if earlier.group != t.group {
            let between = protocol
                .between
                .as_ref()
                .map_or_else(|| "the condition".to_owned(), |b| format!("`{}`", b.name));
            return Err(TrialsError::ParticipantDisagrees {
                place: t.place(),
                participant: t.participant.clone(),
                detail: format!(
                    "{between} `{}` here but `{}` at {}",
                    t.group.as_deref().unwrap_or_default(),
                    earlier.group.as_deref().unwrap_or_default(),
                    earlier.place()
                ),
            });
        }
    }
    Ok(Trials {
        protocol_sha256: hash.map(|(h, _)| h),
        trials,
    })
}

/// The rows read, and the protocol hash they were collected with (where the files say).
#[derive(Debug, Clone, PartialEq)]
pub struct Trials {
    pub trials: Vec<Trial>,
    /// The `protocol_sha256` every row carries, if the files have the column.
    pub protocol_sha256: Option<String>,
}

fn suggestion(names: &[String], wanted: &str) -> Option<String> {
    names
        .iter()
        .map(|c| {
            (
                strsim::normalized_damerau_levenshtein(&c.to_lowercase(), &wanted.to_lowercase()),
                c,
            )
        })
        .filter(|(s, _)| *s >= 0.5)
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, c)| c.clone())
}

/// 1/0 for a preference answer on a catch pair whose answer is known — the known-better
/// member's level chosen (the row's chosen-level column), or "no preference" for a stimulus
/// against itself; `None` on other pairs and when unanswered.
fn catch_answer_right<'r>(
    protocol: &Protocol,
    stimulus_set: &str,
    question: &protocols::model::Question,
    answer: Option<&str>,
    get: impl Fn(&str) -> Option<&'r str>,
) -> Option<f64> {
    use protocols::pairs::{Comparison, TIE};
    let pairs = protocol.stimulus_set(stimulus_set)?.pairs.as_ref()?;
    let answer = answer?;
    let right = match &pairs.comparison {
        Comparison::Identical if question.preference.as_ref()?.tie => answer == TIE,
        Comparison::Identical => return None,
        Comparison::Levels {
            better: Some(better),
            ..
        } => {
            let column = &question.preference.as_ref()?.level_column;
            get(column)? == better
        }
        Comparison::Levels { .. } => return None,
    };
    Some(if right { 1.0 } else { 0.0 })
}

/// The columns to read: (Mien name, required).
fn wanted_columns(protocol: &Protocol) -> Vec<(String, bool)> {
    let mut out = vec![(PARTICIPANT.to_owned(), true)];
    out.extend(OPTIONAL_METADATA.iter().map(|c| ((*c).to_owned(), false)));
    if let Some(b) = &protocol.between {
        out.push((b.column.clone(), true));
    }
    for f in &protocol.factors {
        out.push((f.column.clone(), true));
    }
    if protocol.stimulus_sets.iter().any(|s| s.pairs.is_some()) {
        out.extend(["a_level", "b_level"].map(|c| (c.to_owned(), false)));
    }
    for q in &protocol.questions {
        // A question the report analyses must be in the file; another (an unscored choice)
        // is read where present.
        let measured = !matches!(
            q.kind,
            QuestionKind::Choice {
                correct_factor: None,
                ..
            }
        );
        out.push((q.column.clone(), measured));
        if let Some(preference) = &q.preference {
            out.push((preference.level_column.clone(), false));
        }
        if let QuestionKind::Choice {
            correct_column: Some(c),
            correct_factor: Some(_),
            ..
        } = &q.kind
        {
            out.push((c.clone(), false));
        }
        out.push((q.rt_column.clone(), false));
    }
    out
}

fn read_file(
    path: &Path,
    protocol: &Protocol,
    mapping: &Mapping,
    out: &mut Vec<Trial>,
    seen: &mut BTreeMap<(String, String, String), String>,
    hash: &mut Option<(String, String)>,
) -> Result<(), TrialsError> {
    let (names, records) = read_rows(path, mapping)?;
    // Mien name → (0-based index, the file's name).
    let mut columns: BTreeMap<String, (usize, String)> = BTreeMap::new();
    for (ours, required) in wanted_columns(protocol) {
        let theirs = mapping
            .columns
            .get(&ours)
            .cloned()
            .unwrap_or_else(|| ours.clone());
        match names.iter().position(|n| n == &theirs) {
            Some(index) => {
                columns.insert(ours, (index, theirs));
            }
            None if required => {
                return Err(TrialsError::MissingColumn {
                    path: path.to_path_buf(),
                    suggestion: suggestion(&names, &theirs),
                    column: theirs,
                    ours,
                    available: protocols::diagnostic::short_list(&names),
                });
            }
            None => {}
        }
    }
    let rows = records.len();
    // Trimmed, Mien's missing-value spellings as none, recoded.
    let get = |name: &str, row: usize| -> Option<&str> {
        let (index, _) = columns.get(name)?;
        let value = records[row].get(*index)?.trim();
        if value.is_empty() || MISSING_VALUES.contains(&value) {
            return None;
        }
        Some(mapping.levels.get(value).map_or(value, String::as_str))
    };
    // The header is line 1; each record knows its own line (filters keep it).
    let line_of = |row: usize| {
        records[row]
            .position()
            .map_or(row + 2, |p| p.line() as usize)
    };
    let place = |row: usize| format!("{}:{}", path.display(), line_of(row));
    let bad = |name: &str, row: usize, expected: String| TrialsError::BadValue {
        path: path.to_path_buf(),
        line: line_of(row),
        column: columns
            .get(name)
            .map_or_else(|| name.to_owned(), |c| c.1.clone()),
        column_number: columns.get(name).map_or(0, |c| c.0 + 1),
        value: get(name, row).unwrap_or("").to_owned(),
        expected,
    };
    let number = |name: &str, row: usize| -> Result<Option<f64>, TrialsError> {
        match get(name, row) {
            None => Ok(None),
            Some(text) => mapping
                .input
                .number(text)
                .map(Some)
                .ok_or_else(|| bad(name, row, mapping.input.number_kind().to_owned())),
        }
    };
    let practice_sets: Vec<&str> = protocol.practice.sets.iter().map(String::as_str).collect();
    for row in 0..rows {
        let is_practice = match get("is_practice", row) {
            None => false,
            Some("true" | "TRUE" | "True" | "1") => true,
            Some("false" | "FALSE" | "False" | "0") => false,
            Some(_) => return Err(bad("is_practice", row, "true or false".to_owned())),
        };
        let Some(participant) = get(PARTICIPANT, row) else {
            return Err(bad(PARTICIPANT, row, "a participant id".to_owned()));
        };
        if let Some(found) = get("protocol_sha256", row) {
            match hash {
                None => *hash = Some((found.to_owned(), place(row))),
                Some((first, first_place)) if first != found => {
                    return Err(TrialsError::OtherProtocol {
                        place: place(row),
                        found: found.chars().take(12).collect(),
                        first: first.chars().take(12).collect(),
                        first_place: first_place.clone(),
                    });
                }
                Some(_) => {}
            }
        }
        let group = match &protocol.between {
            None => None,
            Some(b) => {
                let Some(level) = get(&b.column, row) else {
                    return Err(bad(&b.column, row, format!("a level of `{}`", b.name)));
                };
                if !b.levels.iter().any(|l| l.name == level) {
                    return Err(TrialsError::UnknownLevel {
                        what: format!("{} level", b.name),
                        value: level.to_owned(),
                        place: place(row),
                        factor: b.name.clone(),
                        declared: protocols::diagnostic::short_list(
                            &b.levels.iter().map(|l| l.name.as_str()).collect::<Vec<_>>(),
                        ),
                    });
                }
                Some(level.to_owned())
            }
        };
        let mut levels = BTreeMap::new();
        for f in &protocol.factors {
            let Some(level) = get(&f.column, row) else {
                continue;
            };
            if !f.levels.iter().any(|l| l.name == level) {
                return Err(TrialsError::UnknownLevel {
                    what: f.name.clone(),
                    value: level.to_owned(),
                    place: place(row),
                    factor: f.name.clone(),
                    declared: protocols::diagnostic::short_list(
                        &f.level_names().collect::<Vec<_>>(),
                    ),
                });
            }
            levels.insert(f.name.clone(), level.to_owned());
        }
        let stimulus_set = match get("stimulus_set", row) {
            Some(id) => {
                if protocol.stimulus_set(id).is_none() {
                    return Err(bad(
                        "stimulus_set",
                        row,
                        "a stimulus set of the protocol".to_owned(),
                    ));
                }
                id.to_owned()
            }
            None => infer_set(protocol, &levels, is_practice, &practice_sets).ok_or_else(|| {
                TrialsError::NoSet {
                    place: place(row),
                    levels: if levels.is_empty() {
                        "none".to_owned()
                    } else {
                        levels
                            .iter()
                            .map(|(k, v)| format!("{k}={v}"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    },
                }
            })?,
        };
        let mut answers = Vec::with_capacity(protocol.questions.len());
        let mut values = Vec::with_capacity(protocol.questions.len());
        let mut correct = Vec::with_capacity(protocol.questions.len());
        for q in &protocol.questions {
            let answer = get(&q.column, row);
            let (value, scored) = match &q.kind {
                QuestionKind::Choice {
                    options,
                    correct_factor,
                    correct_column,
                    ..
                } => {
                    if let Some(a) = answer
                        && !options.iter().any(|o| o.name == a)
                    {
                        return Err(bad(
                            &q.column,
                            row,
                            format!(
                                "an option of `{}` ({}); map others with --recode",
                                q.id,
                                protocols::diagnostic::short_list(
                                    &options.iter().map(|o| o.name.as_str()).collect::<Vec<_>>()
                                )
                            ),
                        ));
                    }
                    let scored = match correct_factor {
                        None if q.preference.is_some() => {
                            catch_answer_right(protocol, &stimulus_set, q, answer, |c| get(c, row))
                        }
                        None => None,
                        Some(factor) => {
                            let given = match correct_column {
                                Some(c) => match number(c, row)? {
                                    Some(x) if x == 0.0 || x == 1.0 => Some(x),
                                    Some(_) => return Err(bad(c, row, "0 or 1".to_owned())),
                                    None => None,
                                },
                                None => None,
                            };
                            given.or_else(|| {
                                let target = levels.get(factor)?;
                                answer.map(|a| if a == target { 1.0 } else { 0.0 })
                            })
                        }
                    };
                    (None, scored)
                }
                QuestionKind::Scale { .. } | QuestionKind::Slider { .. } => {
                    let value = number(&q.column, row)?;
                    if let (Some(v), Some((lo, hi, kind, points))) = (value, answer_range(&q.kind))
                        && !(v >= lo && v <= hi && (kind != "scale" || v.fract() == 0.0))
                    {
                        return Err(TrialsError::OutOfScale {
                            place: place(row),
                            column: columns
                                .get(&q.column)
                                .map_or_else(|| q.column.clone(), |c| c.1.clone()),
                            value: v,
                            kind,
                            points,
                            min: lo,
                            max: hi,
                        });
                    }
                    (value, None)
                }
            };
            answers.push(answer.map(str::to_owned));
            values.push(value);
            correct.push(scored);
        }
        let mut first_rt_s: Option<f64> = None;
        for q in &protocol.questions {
            if let Some(rt) = number(&q.rt_column, row)? {
                first_rt_s = Some(first_rt_s.map_or(rt, |f| f.min(rt)));
            }
        }
        let answered = protocol
            .questions
            .iter()
            .zip(&answers)
            .all(|(q, a)| !q.required || a.is_some());
        let line = line_of(row);
        let session = get("session_id", row).unwrap_or("1").to_owned();
        if let Some(index) = get("trial_index", row) {
            let key = (participant.to_owned(), session.clone(), index.to_owned());
            let here = format!("{}:{line}", path.display());
            if let Some(first) = seen.get(&key) {
                return Err(TrialsError::Duplicate {
                    place: here,
                    first: first.clone(),
                    participant: key.0,
                    session: key.1,
                    trial_index: key.2,
                });
            }
            seen.insert(key, here);
        }
        out.push(Trial {
            file: path.to_path_buf(),
            line,
            participant: participant.to_owned(),
            session,
            group,
            is_practice,
            stimulus_set,
            stimulus_id: get("stimulus_id", row).map(str::to_owned),
            levels,
            answers,
            values,
            correct,
            first_rt_s,
            answered,
            pair_levels: get("a_level", row)
                .zip(get("b_level", row))
                .map(|(a, b)| (a.to_owned(), b.to_owned())),
        });
    }
    Ok(())
}

/// A scale's or slider's (low, high) end, its kind and what its answers are.
fn answer_range(kind: &QuestionKind) -> Option<(f64, f64, &'static str, &'static str)> {
    match kind {
        QuestionKind::Scale { min, max, .. } => {
            Some((*min as f64, *max as f64, "scale", "integer points"))
        }
        QuestionKind::Slider { min, max, .. } => Some((
            min.min(*max),
            max.max(*min),
            "slider",
            "positions between its ends",
        )),
        QuestionKind::Choice { .. } => None,
    }
}

/// The stimulus set whose factors (crossed and fixed) are exactly the row's, with its fixed
/// levels; of several, one of the row's phase (practice or main) first, then the first
/// declared.
fn infer_set(
    protocol: &Protocol,
    levels: &BTreeMap<String, String>,
    is_practice: bool,
    practice_sets: &[&str],
) -> Option<String> {
    let matches = |set: &protocols::model::StimulusSet| {
        let mut factors: Vec<&str> = set
            .cross
            .iter()
            .map(String::as_str)
            .chain(set.fixed.keys().map(String::as_str))
            .collect();
        factors.sort_unstable();
        let present: Vec<&str> = levels.keys().map(String::as_str).collect();
        factors == present
            && set
                .fixed
                .iter()
                .all(|(f, l)| levels.get(f).is_some_and(|x| x == l))
    };
    let candidates: Vec<&protocols::model::StimulusSet> = protocol
        .stimulus_sets
        .iter()
        .filter(|s| matches(s))
        .collect();
    candidates
        .iter()
        .find(|s| practice_sets.contains(&s.id.as_str()) == is_practice)
        .or(candidates.first())
        .map(|s| s.id.clone())
}
