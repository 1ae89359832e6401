//! Reading trial CSVs — Mien's own, or other tools' through a column and level mapping — into
//! plain [`Trial`] rows.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use polars::prelude::*;

use crate::load::{ROW, ScanError, scan_text_csv};

/// The columns the report reads, by their Mien (`protocols::record`) names.
pub const REQUIRED: &[&str] = &[
    "participant_id",
    "condition",
    "target_emotion",
    "response_emotion",
];
pub const OPTIONAL: &[&str] = &[
    "is_practice",
    "stimulus_kind",
    "character",
    "method",
    "correct",
    "rating_intensity",
    "rating_appeal",
    "session_id",
    "trial_index",
];

/// How another tool's file maps onto Mien's columns and levels.
#[derive(Debug, Clone, Default)]
pub struct Mapping {
    /// Mien column → the file's column, e.g. `participant_id` → `subject_nr`.
    pub columns: BTreeMap<String, String>,
    /// The file's level → Mien's level, applied to every design column, e.g. `happy` →
    /// `happiness`.
    pub levels: BTreeMap<String, String>,
    /// Keep only rows whose (file) column equals the value, e.g. jsPsych's
    /// `trial_type=html-button-response`; applied before anything else.
    pub filters: Vec<(String, String)>,
}

/// One presented trial.
#[derive(Debug, Clone, PartialEq)]
pub struct Trial {
    pub participant: String,
    pub condition: String,
    pub is_practice: bool,
    /// True for the human stimuli (no character, no method).
    pub is_human: bool,
    pub character: Option<String>,
    pub method: Option<String>,
    pub target: String,
    pub response: Option<String>,
    /// 1.0 when the response matched the target (taken from `correct`, or computed).
    pub correct: Option<f64>,
    pub intensity: Option<f64>,
    pub appeal: Option<f64>,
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
    #[error(
        "{0}: no trial CSVs found (looked for *_trials.csv, and *.csv given by name)\n  help: pass a results folder such as results/miencap, or the CSV files"
    )]
    NoFiles(PathBuf),
    #[error("{path}:1: no column `{column}`{}\n  help: the file's columns are: {available}; map another column with --map {column}=THEIRS", suggestion.as_ref().map_or(String::new(), |s| format!("; did you mean `{s}`?")))]
    MissingColumn {
        path: PathBuf,
        column: String,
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
        expected: &'static str,
    },
}

/// The trial files under `inputs`: folders are searched recursively for `*_trials.csv`;
/// files are taken as given. Sorted, so reports do not depend on directory order.
pub fn find_trial_files(inputs: &[PathBuf]) -> Result<Vec<PathBuf>, TrialsError> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> std::io::Result<()> {
        for entry in std::fs::read_dir(dir)? {
            let path = entry?.path();
            if path.is_dir() {
                walk(&path, out)?;
            } else if path
                .file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.ends_with("_trials.csv"))
            {
                out.push(path);
            }
        }
        Ok(())
    }
    let mut files = Vec::new();
    for input in inputs {
        if input.is_dir() {
            walk(input, &mut files).map_err(|e| TrialsError::Read {
                path: input.clone(),
                message: e.to_string(),
            })?;
        } else {
            std::fs::metadata(input).map_err(|e| TrialsError::Read {
                path: input.clone(),
                message: e.to_string(),
            })?;
            files.push(input.clone());
        }
    }
    files.sort();
    files.dedup();
    if files.is_empty() {
        return Err(TrialsError::NoFiles(
            inputs.first().cloned().unwrap_or_default(),
        ));
    }
    Ok(files)
}

fn read_frame(path: &Path, filters: &[(String, String)]) -> Result<DataFrame, TrialsError> {
    let err = |e: PolarsError| TrialsError::Read {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let (mut frame, columns) = scan_text_csv(path).map_err(|e| match e {
        ScanError::Polars(p) => err(p),
        other => TrialsError::Scan(other.describe(path)),
    })?;
    for (column, value) in filters {
        if !columns.contains(column) {
            return Err(TrialsError::MissingColumn {
                path: path.to_path_buf(),
                column: column.clone(),
                suggestion: None,
                available: columns.join(", "),
            });
        }
        frame = frame.filter(col(column.as_str()).eq(lit(value.as_str())));
    }
    frame.collect().map_err(err)
}

/// Reads every file's trials (practice rows included; `is_practice` marks them).
///
/// Where the files have a `trial_index` column, a (participant, session, trial_index) seen twice
/// — in one file or across files — is refused: counting a trial twice would bias every mean.
pub fn read_trials(files: &[PathBuf], mapping: &Mapping) -> Result<Vec<Trial>, TrialsError> {
    let mut trials = Vec::new();
    let mut seen: BTreeMap<(String, String, String), String> = BTreeMap::new();
    for path in files {
        read_file(path, mapping, &mut trials, &mut seen)?;
    }
    Ok(trials)
}

fn read_file(
    path: &Path,
    mapping: &Mapping,
    out: &mut Vec<Trial>,
    seen: &mut BTreeMap<(String, String, String), String>,
) -> Result<(), TrialsError> {
    let frame = read_frame(path, &mapping.filters)?;
    let err = |e: PolarsError| TrialsError::Read {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let names: Vec<String> = frame
        .get_column_names()
        .iter()
        .map(|n| n.to_string())
        .filter(|n| n != ROW)
        .collect();
    let file_column = |ours: &str| -> Option<(usize, String)> {
        let theirs = mapping.columns.get(ours).map_or(ours, String::as_str);
        names
            .iter()
            .position(|n| n == theirs)
            .map(|i| (i, names[i].clone()))
    };
    let mut columns: BTreeMap<&str, (usize, Vec<Option<String>>)> = BTreeMap::new();
    for &name in REQUIRED.iter().chain(OPTIONAL) {
        match file_column(name) {
            Some((index, raw)) => {
                let values = frame
                    .column(&raw)
                    .map_err(err)?
                    .str()
                    .map_err(err)?
                    .iter()
                    .map(|v| {
                        v.map(|s| {
                            let s = s.trim();
                            mapping
                                .levels
                                .get(s)
                                .cloned()
                                .unwrap_or_else(|| s.to_owned())
                        })
                    })
                    .collect();
                columns.insert(name, (index + 1, values));
            }
            None if REQUIRED.contains(&name) => {
                let wanted = mapping.columns.get(name).map_or(name, String::as_str);
                let suggestion = names
                    .iter()
                    .map(|c| {
                        (
                            strsim::normalized_damerau_levenshtein(
                                &c.to_lowercase(),
                                &wanted.to_lowercase(),
                            ),
                            c,
                        )
                    })
                    .filter(|(s, _)| *s >= 0.5)
                    .max_by(|a, b| a.0.total_cmp(&b.0))
                    .map(|(_, c)| c.clone());
                return Err(TrialsError::MissingColumn {
                    path: path.to_path_buf(),
                    column: wanted.to_owned(),
                    suggestion,
                    available: names.join(", "),
                });
            }
            None => {}
        }
    }
    let rows = frame.height();
    let get = |name: &str, row: usize| -> Option<&str> {
        columns.get(name).and_then(|(_, v)| v[row].as_deref())
    };
    // The header is line 1; rows start at line 2 (filters keep the original row numbers).
    let line_of = |row: usize| {
        frame
            .column(ROW)
            .ok()
            .and_then(|c| c.u32().ok())
            .and_then(|c| c.get(row))
            .map_or(row, |r| r as usize)
            + 2
    };
    let bad = |name: &str, row: usize, expected: &'static str| TrialsError::BadValue {
        path: path.to_path_buf(),
        line: line_of(row),
        column: mapping
            .columns
            .get(name)
            .cloned()
            .unwrap_or_else(|| name.to_owned()),
        column_number: columns.get(name).map_or(0, |c| c.0),
        value: get(name, row).unwrap_or("").to_owned(),
        expected,
    };
    let number = |name: &str, row: usize| -> Result<Option<f64>, TrialsError> {
        match get(name, row) {
            None => Ok(None),
            Some(text) => text
                .parse::<f64>()
                .map(Some)
                .map_err(|_| bad(name, row, "a number")),
        }
    };
    for row in 0..rows {
        let is_practice = match get("is_practice", row) {
            None => false,
            Some("true" | "TRUE" | "True" | "1") => true,
            Some("false" | "FALSE" | "False" | "0") => false,
            Some(_) => return Err(bad("is_practice", row, "true or false")),
        };
        let character = get("character", row).map(str::to_owned);
        let is_human = match get("stimulus_kind", row) {
            Some("human") => true,
            Some("character") => false,
            Some(_) => return Err(bad("stimulus_kind", row, "human or character")),
            None => character.is_none(),
        };
        let Some(participant) = get("participant_id", row) else {
            return Err(bad("participant_id", row, "a participant id"));
        };
        let Some(condition) = get("condition", row) else {
            return Err(bad("condition", row, "a condition"));
        };
        let Some(target) = get("target_emotion", row) else {
            return Err(bad("target_emotion", row, "an emotion"));
        };
        let response = get("response_emotion", row).map(str::to_owned);
        let correct = match number("correct", row)? {
            Some(c) if c == 0.0 || c == 1.0 => Some(c),
            Some(_) => return Err(bad("correct", row, "0 or 1")),
            None => response
                .as_ref()
                .map(|r| if r == target { 1.0 } else { 0.0 }),
        };
        let line = line_of(row);
        if let Some(index) = get("trial_index", row) {
            let session = get("session_id", row).unwrap_or("1");
            let key = (participant.to_owned(), session.to_owned(), index.to_owned());
            let place = format!("{}:{line}", path.display());
            if let Some(first) = seen.get(&key) {
                return Err(TrialsError::Duplicate {
                    place,
                    first: first.clone(),
                    participant: key.0,
                    session: key.1,
                    trial_index: key.2,
                });
            }
            seen.insert(key, place);
        }
        out.push(Trial {
            file: path.to_path_buf(),
            line,
            participant: participant.to_owned(),
            condition: condition.to_owned(),
            is_practice,
            is_human,
            character,
            method: get("method", row).map(str::to_owned),
            target: target.to_owned(),
            response,
            correct,
            intensity: number("rating_intensity", row)?,
            appeal: number("rating_appeal", row)?,
        });
    }
    Ok(())
}
