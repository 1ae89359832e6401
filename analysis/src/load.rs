//! Long-format CSV → [`CellMeans`], with polars: filters, missing values, aggregation to one
//! value per participant × cell, listwise deletion reported by participant.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use polars::prelude::*;

pub use crate::design::Excluded;
use crate::design::{CellMeans, DesignError, Observation, WithinFactor};
use crate::input::ReadOptions;
use crate::input::Scanned;
use crate::scan::ScanError;

/// Text read as a missing value in any column: R (`NA`), BIDS/Mien (`n/a`), SPSS (`.`), empty.
pub const MISSING_VALUES: &[&str] = &["NA", "n/a", "N/A", "NaN", "."];

/// Which columns play which role, and which rows to keep.
#[derive(Debug, Clone, Default)]
pub struct Spec {
    pub subject: String,
    pub within: Vec<String>,
    pub dv: String,
    pub between: Option<String>,
    /// `column = value` filters, all of which a row must pass.
    pub filters: Vec<(String, String)>,
    /// Level order per factor; factors not listed keep first-appearance order.
    pub level_order: BTreeMap<String, Vec<String>>,
    /// Wide layout (SPSS style): one row per participant and one column per cell, named by
    /// the cell's levels joined with this separator (e.g. `mira_anger_nrt` with `_`).
    pub wide_separator: Option<String>,
}

/// The aggregated data and an account of everything that was left out.
#[derive(Debug, Clone)]
pub struct Loaded {
    pub data: CellMeans,
    pub excluded: Vec<Excluded>,
    /// Rows after the filters.
    pub rows_used: usize,
    /// Rows dropped because the dependent variable or a design column was missing.
    pub rows_missing: usize,
}

#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error("{path}: cannot read: {message}")]
    Read { path: PathBuf, message: String },
    /// A structural fault, already `path:line:column: message`.
    #[error("{0}")]
    Scan(String),
    #[error("{path}:1: no column `{column}` (needed as {role}){}\n  help: the file's columns are: {available}", did_you_mean(.suggestion))]
    MissingColumn {
        path: PathBuf,
        column: String,
        role: String,
        suggestion: Option<String>,
        available: String,
    },
    #[error("{path}:{line}:{column_number}: column `{column}` holds `{value}`, which is not a number{}\n  help: the dependent variable must be numeric; missing values may be written as empty, NA, n/a or .", more_text(*.more))]
    NotNumeric {
        path: PathBuf,
        line: usize,
        column: String,
        column_number: usize,
        value: String,
        more: usize,
    },
    #[error("{path}: within factor `{factor}` has only one level (`{level}`){}\n  help: a repeated-measures factor needs at least two levels", filter_hint(.filtered))]
    OneLevel {
        path: PathBuf,
        factor: String,
        level: String,
        filtered: bool,
    },
    #[error("{path}: {source}")]
    Design {
        path: PathBuf,
        #[source]
        source: DesignError,
    },
    #[error("{path}: no rows left{}", filter_hint(.filtered))]
    Empty { path: PathBuf, filtered: bool },
    #[error(
        "{path}: --levels for `{factor}` lists `{level}`, which is not in the data\n  help: the data's levels are: {available}"
    )]
    UnknownLevel {
        path: PathBuf,
        factor: String,
        level: String,
        available: String,
    },
    #[error("{path}: column `{column}` is given two roles ({roles})")]
    DuplicateRole {
        path: PathBuf,
        column: String,
        roles: String,
    },
}

fn did_you_mean(suggestion: &Option<String>) -> String {
    suggestion
        .as_ref()
        .map_or(String::new(), |s| format!("; did you mean `{s}`?"))
}

fn more_text(more: usize) -> String {
    if more > 0 {
        format!(" ({more} more such rows)")
    } else {
        String::new()
    }
}

fn filter_hint(filtered: &bool) -> &'static str {
    if *filtered {
        " after the --where filters"
    } else {
        ""
    }
}

/// The row-number column every scan adds (0-based data row; file line = row + 2).
pub(crate) const ROW: &str = "__mien_row";
const VALUE: &str = "__mien_value";

fn polars_error(path: &Path, e: PolarsError) -> LoadError {
    LoadError::Read {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// Reads a long-format CSV and aggregates it to one value per participant × within cell.
pub fn load_csv(path: &Path, spec: &Spec) -> Result<Loaded, LoadError> {
    load_files(&[path.to_path_buf()], spec, &ReadOptions::default())
}

/// The rows of every file as one text frame (every column text, Mien's missing-value
/// spellings and empty cells null, values trimmed) with a row-number column, and where each
/// row is. Each file must have the columns its `roles` name; columns only some files have are
/// null in the others.
struct Frame {
    frame: DataFrame,
    /// The union of the files' column names, in order of first appearance.
    columns: Vec<String>,
    /// Per row of the frame: (index into `files`, 1-based line).
    places: Vec<(usize, usize)>,
    files: Vec<PathBuf>,
    /// Each file's own column names, for a column's number in messages.
    file_columns: Vec<Vec<String>>,
}

/// Checks a file's column names (given its path) before its rows are used.
type ColumnCheck<'a> = dyn Fn(&Path, &[String]) -> Result<(), LoadError> + 'a;

impl Frame {
    /// Each file streamed into the frame's columns as it is read (no row is kept as a record:
    /// a file of 840,000 rows would otherwise cost 840,000 allocations).
    fn read(
        files: &[PathBuf],
        read: &ReadOptions,
        roles: &ColumnCheck,
        numeric: Option<&str>,
    ) -> Result<Frame, LoadError> {
        /// Why a file's scan stopped: the file, or its columns.
        enum Stop {
            Scan(ScanError),
            Columns(LoadError),
        }
        impl From<ScanError> for Stop {
            fn from(e: ScanError) -> Self {
                Stop::Scan(e)
            }
        }
        let mut columns: Vec<String> = Vec::new();
        let mut builders: Vec<StringChunkedBuilder> = Vec::new();
        let mut values: Vec<Option<f64>> = Vec::new();
        let mut places: Vec<(usize, usize)> = Vec::new();
        let mut file_columns: Vec<Vec<String>> = Vec::with_capacity(files.len());
        for (file, path) in files.iter().enumerate() {
            // Per frame column, its index among this file's columns.
            let mut layout: Vec<Option<usize>> = Vec::new();
            let mut value_index = None;
            let mut names_seen = Vec::new();
            let scanned = crate::input::scan_table(path, read, |scanned| {
                match scanned {
                    Scanned::Header(names) => {
                        roles(path, names).map_err(Stop::Columns)?;
                        for name in names {
                            if !columns.contains(name) {
                                columns.push(name.clone());
                                // Rows of earlier files lack the column.
                                let mut builder =
                                    StringChunkedBuilder::new(name.as_str().into(), 0);
                                for _ in 0..places.len() {
                                    builder.append_null();
                                }
                                builders.push(builder);
                            }
                        }
                        layout = columns
                            .iter()
                            .map(|c| names.iter().position(|n| n == c))
                            .collect();
                        value_index = numeric.and_then(|dv| names.iter().position(|n| n == dv));
                        names_seen = names.to_vec();
                    }
                    Scanned::Row(row) => {
                        for (builder, index) in builders.iter_mut().zip(&layout) {
                            builder.append_option(
                                index
                                    .and_then(|i| row.get(i))
                                    .map(str::trim)
                                    .filter(|v| !v.is_empty() && !MISSING_VALUES.contains(v)),
                            );
                        }
                        // The dependent variable parsed here, with the reading's decimal
                        // separator; text that is not a number stays null beside its
                        // (non-null) text, to be reported with its place.
                        if numeric.is_some() {
                            values.push(
                                value_index
                                    .and_then(|i| row.get(i))
                                    .and_then(|v| read.number(v)),
                            );
                        }
                        let line = row.line().unwrap_or(places.len() + 2);
                        places.push((file, line));
                    }
                }
                Ok(())
            });
            match scanned {
                Ok(()) => {}
                Err(Stop::Scan(e)) => return Err(LoadError::Scan(e.describe(path))),
                Err(Stop::Columns(e)) => return Err(e),
            }
            file_columns.push(names_seen);
        }
        let height = places.len();
        let mut frame_columns: Vec<Column> = builders
            .into_iter()
            .map(|b| b.finish().into_column())
            .collect();
        if numeric.is_some() {
            frame_columns.push(Column::new(VALUE.into(), values));
        }
        let rows: Vec<IdxSize> = (0..height as IdxSize).collect();
        frame_columns.push(Column::new(ROW.into(), rows));
        let describe = files.first().cloned().unwrap_or_default();
        let frame =
            DataFrame::new(height, frame_columns).map_err(|e| polars_error(&describe, e))?;
        Ok(Frame {
            frame,
            columns,
            places,
            files: files.to_vec(),
            file_columns,
        })
    }

    /// The inputs, for messages about all of them: the file, or the first and a count.
    fn name(&self) -> PathBuf {
        match self.files.as_slice() {
            [one] => one.clone(),
            [first, rest @ ..] => PathBuf::from(format!(
                "{} (and {} more files)",
                first.display(),
                rest.len()
            )),
            [] => PathBuf::new(),
        }
    }

    /// The file and line of a frame row.
    fn place(&self, row: usize) -> (PathBuf, usize) {
        self.places.get(row).map_or_else(
            || (self.name(), row + 2),
            |(f, line)| (self.files[*f].clone(), *line),
        )
    }

    /// The 1-based column number of `name` in the file of a frame row.
    fn column_number(&self, row: usize, name: &str) -> usize {
        self.places
            .get(row)
            .and_then(|(file, _)| self.file_columns.get(*file))
            .and_then(|names| names.iter().position(|n| n == name))
            .map_or(0, |i| i + 1)
    }
}

/// Reads long-format files (or wide ones, with `spec.wide_separator`) as `read` says and
/// aggregates them to one value per participant × within cell.
pub fn load_files(files: &[PathBuf], spec: &Spec, read: &ReadOptions) -> Result<Loaded, LoadError> {
    if let Some(separator) = &spec.wide_separator {
        return load_wide(files, spec, read, separator);
    }
    let source = Frame::read(
        files,
        read,
        &|path, columns| check_columns(path, spec, columns),
        Some(&spec.dv),
    )?;
    let path_buf = source.name();
    let path = path_buf.as_path();
    let err = |e| polars_error(path, e);
    let mut frame = source.frame.clone().lazy();

    for (column, value) in &spec.filters {
        frame = frame.filter(col(column.as_str()).eq(lit(value.as_str())));
    }
    let mut design: Vec<&str> = vec![spec.subject.as_str()];
    design.extend(spec.between.iter().map(String::as_str));
    design.extend(spec.within.iter().map(String::as_str));
    let mut selected: Vec<Expr> = design.iter().map(|c| col(*c)).collect();
    selected.push(col(spec.dv.as_str()));
    selected.push(col(VALUE));
    selected.push(col(ROW));
    let frame = frame.select(selected).collect().map_err(err)?;
    let rows_used = frame.height();
    if rows_used == 0 {
        return Err(LoadError::Empty {
            path: path.to_path_buf(),
            filtered: !spec.filters.is_empty(),
        });
    }

    // A DV cell with text that did not parse as a number is an error, not a missing value.
    let bad = frame
        .clone()
        .lazy()
        .filter(
            col(spec.dv.as_str())
                .is_not_null()
                .and(col(VALUE).is_null()),
        )
        .select([col(ROW), col(spec.dv.as_str())])
        .collect()
        .map_err(err)?;
    if bad.height() > 0 {
        let row = bad
            .column(ROW)
            .map_err(err)?
            .u32()
            .map_err(err)?
            .get(0)
            .unwrap_or(0) as usize;
        let value = bad
            .column(spec.dv.as_str())
            .map_err(err)?
            .str()
            .map_err(err)?
            .get(0)
            .unwrap_or("")
            .to_owned();
        let column_number = source.column_number(row, &spec.dv);
        let (file, line) = source.place(row);
        return Err(LoadError::NotNumeric {
            path: file,
            line,
            column: spec.dv.clone(),
            column_number,
            value,
            more: bad.height() - 1,
        });
    }

    let mut complete = col(VALUE).is_not_null();
    for c in &design {
        complete = complete.and(col(*c).is_not_null());
    }
    let kept = frame.lazy().filter(complete).collect().map_err(err)?;
    let rows_missing = rows_used - kept.height();

    // Level order: declared (--levels), else first appearance in the file.
    let mut factors = Vec::new();
    for name in &spec.within {
        let seen = first_appearance(&kept, name).map_err(err)?;
        let levels = match spec.level_order.get(name) {
            None => seen,
            Some(order) => {
                if let Some(unknown) = order.iter().find(|l| !seen.contains(l)) {
                    return Err(LoadError::UnknownLevel {
                        path: path.to_path_buf(),
                        factor: name.clone(),
                        level: unknown.clone(),
                        available: seen.join(", "),
                    });
                }
                let mut levels = order.clone();
                levels.extend(seen.into_iter().filter(|l| !order.contains(l)));
                levels
            }
        };
        if levels.len() < 2 {
            return Err(LoadError::OneLevel {
                path: path.to_path_buf(),
                factor: name.clone(),
                level: levels.join(""),
                filtered: !spec.filters.is_empty(),
            });
        }
        factors.push(WithinFactor {
            name: name.clone(),
            levels,
        });
    }

    let group_keys: Vec<Expr> = design.iter().map(|c| col(*c)).collect();
    let aggregated = kept
        .lazy()
        .group_by(group_keys)
        .agg([col(VALUE).mean().alias(VALUE), col(ROW).min().alias(ROW)])
        .sort([ROW], SortMultipleOptions::default())
        .collect()
        .map_err(err)?;
    let (data, excluded) =
        assemble(spec, factors, &aggregated)
            .map_err(err)?
            .map_err(|source| LoadError::Design {
                path: path.to_path_buf(),
                source,
            })?;
    Ok(Loaded {
        data,
        excluded,
        rows_used,
        rows_missing,
    })
}

fn check_columns(path: &Path, spec: &Spec, columns: &[String]) -> Result<(), LoadError> {
    let mut roles: Vec<(&str, String)> = vec![
        (spec.subject.as_str(), "--subject".into()),
        (spec.dv.as_str(), "--dv".into()),
    ];
    roles.extend(
        spec.within
            .iter()
            .map(|w| (w.as_str(), "--within".to_owned())),
    );
    roles.extend(
        spec.between
            .iter()
            .map(|b| (b.as_str(), "--between".to_owned())),
    );
    let mut seen: HashMap<&str, &str> = HashMap::new();
    for (column, role) in &roles {
        if let Some(previous) = seen.insert(column, role) {
            return Err(LoadError::DuplicateRole {
                path: path.to_path_buf(),
                column: (*column).to_owned(),
                roles: format!("{previous} and {role}"),
            });
        }
    }
    roles.extend(
        spec.filters
            .iter()
            .map(|(c, _)| (c.as_str(), "--where".to_owned())),
    );
    require_columns(path, roles, columns)
}

/// Every (column, role) must be in the file; the error suggests the nearest name.
fn require_columns(
    path: &Path,
    roles: Vec<(&str, String)>,
    columns: &[String],
) -> Result<(), LoadError> {
    for (column, role) in roles {
        if !columns.iter().any(|c| c == column) {
            let suggestion = columns
                .iter()
                .map(|c| {
                    (
                        strsim::normalized_damerau_levenshtein(
                            &c.to_lowercase(),
                            &column.to_lowercase(),
                        ),
                        c,
                    )
                })
                .filter(|(score, _)| *score >= 0.5)
                .max_by(|a, b| a.0.total_cmp(&b.0))
                .map(|(_, c)| c.clone());
            let available = columns.join(", ");
            return Err(LoadError::MissingColumn {
                path: path.to_path_buf(),
                column: column.to_owned(),
                role,
                suggestion,
                available,
            });
        }
    }
    Ok(())
}

fn first_appearance(frame: &DataFrame, column: &str) -> PolarsResult<Vec<String>> {
    let levels = frame
        .clone()
        .lazy()
        .group_by([col(column)])
        .agg([col(ROW).min()])
        .sort([ROW], SortMultipleOptions::default())
        .collect()?;
    Ok(levels
        .column(column)?
        .str()?
        .iter()
        .flatten()
        .map(str::to_owned)
        .collect())
}

/// Aggregated rows → observations → the participant × cell matrix.
fn assemble(
    spec: &Spec,
    factors: Vec<WithinFactor>,
    aggregated: &DataFrame,
) -> PolarsResult<Result<(CellMeans, Vec<Excluded>), DesignError>> {
    let level_index: Vec<HashMap<&str, usize>> = factors
        .iter()
        .map(|f| {
            f.levels
                .iter()
                .enumerate()
                .map(|(i, l)| (l.as_str(), i))
                .collect()
        })
        .collect();
    let subjects = aggregated.column(spec.subject.as_str())?.str()?;
    let values = aggregated.column(VALUE)?.f64()?;
    let within: Vec<&StringChunked> = spec
        .within
        .iter()
        .map(|w| aggregated.column(w.as_str()).and_then(|c| c.str()))
        .collect::<PolarsResult<_>>()?;
    let between = match &spec.between {
        Some(b) => Some(aggregated.column(b.as_str())?.str()?),
        None => None,
    };
    let observations: Vec<Observation> = (0..aggregated.height())
        .map(|r| Observation {
            subject: subjects.get(r).unwrap_or_default().to_owned(),
            group: between.and_then(|b| b.get(r)).map(str::to_owned),
            levels: within
                .iter()
                .zip(&level_index)
                .map(|(column, index)| index[column.get(r).unwrap_or_default()])
                .collect(),
            value: values.get(r).unwrap_or(f64::NAN),
        })
        .collect();
    let order = spec
        .between
        .as_ref()
        .and_then(|b| spec.level_order.get(b))
        .cloned()
        .unwrap_or_default();
    Ok(CellMeans::from_observations(
        factors,
        spec.between.as_deref().map(|b| (b, order.as_slice())),
        &observations,
    ))
}

/// Reads a wide CSV: `spec.subject` (and `spec.between`) columns, and one column per cell
/// whose name splits by `separator` into one level per within factor. Other columns (age,
/// notes …) are left alone. `spec.dv` only names the measure.
fn load_wide(
    files: &[PathBuf],
    spec: &Spec,
    read: &ReadOptions,
    separator: &str,
) -> Result<Loaded, LoadError> {
    let source = Frame::read(
        files,
        read,
        &|path, columns| {
            let mut needed: Vec<(&str, String)> = vec![(spec.subject.as_str(), "--subject".into())];
            needed.extend(
                spec.between
                    .iter()
                    .map(|b| (b.as_str(), "--between".to_owned())),
            );
            needed.extend(
                spec.filters
                    .iter()
                    .map(|(c, _)| (c.as_str(), "--where".to_owned())),
            );
            require_columns(path, needed, columns)
        },
        None,
    )?;
    let path_buf = source.name();
    let path = path_buf.as_path();
    let err = |e| polars_error(path, e);
    let columns = source.columns.clone();
    let mut frame = source.frame.clone().lazy();
    for (column, value) in &spec.filters {
        frame = frame.filter(col(column.as_str()).eq(lit(value.as_str())));
    }
    let frame = frame.collect().map_err(err)?;
    let rows_used = frame.height();
    if rows_used == 0 {
        return Err(LoadError::Empty {
            path: path.to_path_buf(),
            filtered: !spec.filters.is_empty(),
        });
    }
    // Cell columns and their levels, in file order.
    let cell_columns: Vec<(usize, &String, Vec<&str>)> = columns
        .iter()
        .enumerate()
        .filter(|(_, c)| {
            **c != spec.subject
                && Some(*c) != spec.between.as_ref()
                && !spec.filters.iter().any(|f| &f.0 == *c)
        })
        .map(|(i, c)| (i, c, c.split(separator).collect::<Vec<_>>()))
        .filter(|(_, _, parts)| parts.len() == spec.within.len())
        .collect();
    if cell_columns.is_empty() {
        return Err(LoadError::MissingColumn {
            path: path.to_path_buf(),
            column: format!("{}…", spec.within.join(separator)),
            role: format!(
                "cell columns named LEVEL{separator}LEVEL… for --within {}",
                spec.within.join(",")
            ),
            suggestion: None,
            available: columns.join(", "),
        });
    }
    let mut factors: Vec<WithinFactor> = spec
        .within
        .iter()
        .map(|name| WithinFactor {
            name: name.clone(),
            levels: spec.level_order.get(name).cloned().unwrap_or_default(),
        })
        .collect();
    for (_, _, parts) in &cell_columns {
        for (factor, part) in factors.iter_mut().zip(parts) {
            if !factor.levels.iter().any(|l| l == part) {
                factor.levels.push((*part).to_owned());
            }
        }
    }
    if let Some(factor) = factors.iter().find(|f| f.levels.len() < 2) {
        return Err(LoadError::OneLevel {
            path: path.to_path_buf(),
            factor: factor.name.clone(),
            level: factor.levels.join(""),
            filtered: false,
        });
    }
    let text_column = |name: &str| frame.column(name).and_then(|c| c.str()).map_err(err);
    let subjects = text_column(&spec.subject)?;
    let between = spec.between.as_deref().map(text_column).transpose()?;
    let rows = frame.column(ROW).map_err(err)?.u32().map_err(err)?;
    let mut observations = Vec::new();
    let mut rows_missing = 0;
    for (_, name, parts) in &cell_columns {
        let values = text_column(name)?;
        let levels: Vec<usize> = factors
            .iter()
            .zip(parts)
            .map(|(f, p)| f.levels.iter().position(|l| l == p).unwrap_or(0))
            .collect();
        for r in 0..frame.height() {
            let Some(text) = values.get(r) else {
                rows_missing += 1;
                continue;
            };
            let value = read.number(text).ok_or_else(|| {
                let row = rows.get(r).unwrap_or(0) as usize;
                let (file, line) = source.place(row);
                LoadError::NotNumeric {
                    path: file,
                    line,
                    column: (*name).clone(),
                    column_number: source.column_number(row, name),
                    value: text.to_owned(),
                    more: 0,
                }
            })?;
            observations.push(Observation {
                subject: subjects.get(r).unwrap_or_default().to_owned(),
                group: between.and_then(|b| b.get(r)).map(str::to_owned),
                levels: levels.clone(),
                value,
            });
        }
    }
    let order = spec
        .between
        .as_ref()
        .and_then(|b| spec.level_order.get(b))
        .cloned()
        .unwrap_or_default();
    let (data, excluded) = CellMeans::from_observations(
        factors,
        spec.between.as_deref().map(|b| (b, order.as_slice())),
        &observations,
    )
    .map_err(|source| LoadError::Design {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(Loaded {
        data,
        excluded,
        rows_used,
        rows_missing,
    })
}
