//! Tables as labs have them: delimited text (comma, tab or semicolon — sniffed from the header
//! line, or given), Excel and OpenDocument sheets (calamine), many files at once (folders,
//! globs), values read from each file's path by a pattern (`{participant}/subject.csv`, the
//! syntax of [`protocols::pattern`]), and numbers with a decimal comma.
//!
//! Every reader gives the same thing: column names and rows as text, each row knowing its line
//! (a sheet's row number), so every later message says `file:line:column`.

use std::path::{Path, PathBuf};

use protocols::pattern::PathPattern;

use crate::scan::{Record, ScanError, read_text_records};

/// How to read the files.
#[derive(Debug, Clone, Default)]
pub struct ReadOptions {
    /// The field separator of text files; `None` sniffs it from the header line.
    pub separator: Option<u8>,
    /// Numbers are written with a decimal comma (`0,75`), as European spreadsheets export.
    pub decimal_comma: bool,
    /// Columns read from each file's path; each placeholder becomes a column.
    pub path_pattern: Option<PathPattern>,
    /// The sheet of a workbook; `None` takes the first.
    pub sheet: Option<String>,
    /// The most bytes of input files read together; `None` is [`DEFAULT_MAX_INPUT_BYTES`].
    pub max_input_bytes: Option<u64>,
}

/// The most bytes of data files read in one run unless `--max-input-mb` raises it. The
/// tables are read whole (the analyses need every participant's cells together) and take
/// 10–20 times their file size in memory (BENCHMARKS.md: a 293 MB trial file peaks at 2.9 GB
/// in `analysis report`, a 27 MB long-format file at 0.53 GB in `analysis anova`), so 1 GB —
/// about 3 million trial rows — may need 20 GB.
pub const DEFAULT_MAX_INPUT_BYTES: u64 = 1_000_000_000;
/// Memory per byte of input at most, as measured (for the refusal's estimate).
pub const MEMORY_PER_INPUT_BYTE: u64 = 20;

impl ReadOptions {
    /// `text` as a number, with this reading's decimal separator; `None` if it is not one.
    pub fn number(&self, text: &str) -> Option<f64> {
        let text = text.trim();
        let parsed = if self.decimal_comma {
            // A point in a decimal-comma file is a thousands separator or a mixed-up file:
            // refused, not guessed.
            if text.contains('.') {
                return None;
            }
            text.replace(',', ".").parse::<f64>()
        } else {
            text.parse::<f64>()
        };
        parsed.ok().filter(|x| x.is_finite())
    }

    /// What `--decimal` expects, for messages.
    pub fn number_kind(&self) -> &'static str {
        if self.decimal_comma {
            "a number with a decimal comma (--decimal ,)"
        } else {
            "a number"
        }
    }
}

/// A table read whole: its column names and every row as text, each knowing its line.
#[derive(Debug, Clone, Default)]
pub struct Table {
    pub names: Vec<String>,
    pub rows: Vec<csv::StringRecord>,
}

/// The file extensions read as workbooks.
const WORKBOOKS: &[&str] = &["xlsx", "xlsm", "xlsb", "xls", "ods"];

fn is_workbook(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| WORKBOOKS.contains(&e.to_ascii_lowercase().as_str()))
}

/// Reads one file: a workbook's sheet or a delimited text file, then the path's values as
/// columns (in the pattern's order, after the file's own).
pub(crate) fn read_table(path: &Path, options: &ReadOptions) -> Result<Table, ScanError> {
    let mut table = if is_workbook(path) {
        read_sheet(path, options.sheet.as_deref())?
    } else {
        let (names, rows) = read_text_records(path, options.separator)?;
        Table { names, rows }
    };
    let from_path = path_values(path, options)?;
    add_path_names(&mut table.names, &from_path)?;
    for (_, value) in &from_path {
        for row in &mut table.rows {
            row.push_field(value);
        }
    }
    Ok(table)
}

/// One row as [`scan_table`] gives it: the file's own fields, then the values read from the
/// path.
#[derive(Debug)]
pub(crate) struct Row<'a> {
    record: &'a csv::StringRecord,
    from_path: &'a [(String, String)],
}

impl Row<'_> {
    /// Field `i` of the row's columns (the file's, then the path's).
    pub(crate) fn get(&self, i: usize) -> Option<&str> {
        match self.record.get(i) {
            Some(field) => Some(field),
            None => self
                .from_path
                .get(i.checked_sub(self.record.len())?)
                .map(|(_, value)| value.as_str()),
        }
    }

    /// The row's 1-based line in its file (a sheet's row number), if known.
    pub(crate) fn line(&self) -> Option<usize> {
        self.record.position().map(|p| p.line() as usize)
    }
}

/// What [`scan_table`] hands on: the column names once (the file's, then the path's), then
/// each row.
#[derive(Debug)]
pub(crate) enum Scanned<'a> {
    Header(&'a [String]),
    Row(&'a Row<'a>),
}

/// [`read_table`] without keeping a delimited file's rows: `visit` gets the column names (and
/// may refuse them: then no row follows and its error is the result), then each row in turn.
/// A large text file costs no allocation per row; a workbook is read whole first.
pub(crate) fn scan_table<E: From<ScanError>>(
    path: &Path,
    options: &ReadOptions,
    mut visit: impl FnMut(Scanned) -> Result<(), E>,
) -> Result<(), E> {
    if is_workbook(path) {
        let table = read_table(path, options)?;
        visit(Scanned::Header(&table.names))?;
        for record in &table.rows {
            visit(Scanned::Row(&Row {
                record,
                from_path: &[],
            }))?;
        }
        return Ok(());
    }
    let from_path = path_values(path, options)?;
    let mut refused: Option<E> = None;
    let mut accepted = false;
    let scanned = crate::scan::scan_text_records(path, options.separator, |record| {
        if refused.is_some() {
            return;
        }
        let visited = match record {
            Record::Header(names) => {
                let mut names = names.to_vec();
                let checked = add_path_names(&mut names, &from_path)
                    .map_err(E::from)
                    .and_then(|()| visit(Scanned::Header(&names)));
                accepted = checked.is_ok();
                checked
            }
            Record::Row(record) if accepted => visit(Scanned::Row(&Row {
                record,
                from_path: &from_path,
            })),
            Record::Row(_) => Ok(()),
        };
        if let Err(e) = visited {
            refused = Some(e);
        }
    });
    // A refused header is the message, even where a later row is malformed too.
    if let Some(e) = refused {
        return Err(e);
    }
    scanned.map_err(E::from)
}

/// The values `--path-pattern` reads from `path`, by field in the pattern's order.
fn path_values(path: &Path, options: &ReadOptions) -> Result<Vec<(String, String)>, ScanError> {
    let Some(pattern) = &options.path_pattern else {
        return Ok(Vec::new());
    };
    let text = path.to_string_lossy();
    let Some(values) = pattern.matches(&text) else {
        return Err(ScanError::Path(format!(
            "the path does not match --path-pattern `{}`\n  help: the pattern matches the path's last parts (`{{name}}` one or more characters, `*` any, neither crossing a `/`)",
            pattern.text()
        )));
    };
    Ok(pattern
        .fields()
        .into_iter()
        .map(|field| {
            let value = values.get(field).cloned().unwrap_or_default();
            (field.to_owned(), value)
        })
        .collect())
}

/// The path's fields appended to a file's column names; a field the file has as a column too
/// is refused.
fn add_path_names(
    names: &mut Vec<String>,
    from_path: &[(String, String)],
) -> Result<(), ScanError> {
    for (field, _) in from_path {
        if let Some(i) = names.iter().position(|n| n == field) {
            return Err(ScanError::Located {
                line: 1,
                column: i + 1,
                message: format!(
                    "the file has a column `{field}` and --path-pattern reads `{{{field}}}` from the path too\n  help: name the placeholder otherwise"
                ),
            });
        }
        names.push(field.clone());
    }
    Ok(())
}

/// A workbook's sheet (the named one, or the first): its first non-empty row is the header;
/// each row's line is its row number in the spreadsheet.
fn read_sheet(path: &Path, sheet: Option<&str>) -> Result<Table, ScanError> {
    use calamine::{Data, Reader};
    let mut workbook =
        calamine::open_workbook_auto(path).map_err(|e| ScanError::Io(e.to_string()))?;
    let names = workbook.sheet_names();
    let name = match sheet {
        Some(wanted) => names
            .iter()
            .find(|n| n.as_str() == wanted)
            .cloned()
            .ok_or_else(|| {
                ScanError::Path(format!(
                    "no sheet `{wanted}`\n  help: the workbook's sheets are {}",
                    protocols::diagnostic::short_list(&names)
                ))
            })?,
        None => names
            .first()
            .cloned()
            .ok_or_else(|| ScanError::Path("the workbook has no sheets".into()))?,
    };
    let range = workbook
        .worksheet_range(&name)
        .map_err(|e| ScanError::Io(e.to_string()))?;
    let (first_row, first_column) = range.start().unwrap_or((0, 0));
    let mut header: Option<Vec<String>> = None;
    let mut rows = Vec::new();
    for (offset, cells) in range.rows().enumerate() {
        // 1-based spreadsheet row and column numbers, as the user sees them.
        let line = first_row as usize + offset + 1;
        let mut fields = Vec::with_capacity(cells.len());
        for (c, cell) in cells.iter().enumerate() {
            let text = match cell {
                Data::Empty => String::new(),
                Data::String(s) | Data::DateTimeIso(s) | Data::DurationIso(s) => s.clone(),
                // Rust prints a float as its shortest round-trip text: 3.0 as `3`, 0.1 as `0.1`.
                Data::Float(x) => x.to_string(),
                Data::Int(x) => x.to_string(),
                Data::Bool(b) => b.to_string(),
                Data::DateTime(d) => d.as_f64().to_string(),
                Data::Error(e) => {
                    return Err(ScanError::Located {
                        line,
                        column: first_column as usize + c + 1,
                        message: format!(
                            "sheet `{name}`: the cell holds the spreadsheet error {e}\n  help: fix the formula, or clear the cell for a missing value"
                        ),
                    });
                }
            };
            fields.push(text);
        }
        if fields.iter().all(|f| f.trim().is_empty()) {
            continue;
        }
        match &header {
            None => header = Some(fields.iter().map(|f| f.trim().to_owned()).collect()),
            Some(_) => {
                let mut record = csv::StringRecord::from(fields);
                let mut position = csv::Position::new();
                position.set_line(line as u64);
                record.set_position(Some(position));
                rows.push(record);
            }
        }
    }
    let Some(names) = header else {
        return Err(ScanError::Located {
            line: 1,
            column: 1,
            message: format!(
                "sheet `{name}` is empty; a sheet needs a header row and one row per observation"
            ),
        });
    };
    Ok(Table { names, rows })
}

/// The files under `inputs`: folders are searched recursively (except `withdrawn/` folders)
/// — for the files the path pattern matches when one is given, else for Mien's `*_trials.csv`; a glob (`data/*.tsv`,
/// for shells that do not expand it) is expanded; files are taken as given. Sorted, so
/// results do not depend on directory order.
pub fn find_files(inputs: &[PathBuf], options: &ReadOptions) -> Result<Vec<PathBuf>, FindError> {
    let pattern = options.path_pattern.as_ref();
    let wanted = |path: &Path| match pattern {
        Some(p) => p.matches(&path.to_string_lossy()).is_some(),
        None => path
            .file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n.ends_with("_trials.csv")),
    };
    let mut files = Vec::new();
    let mut folders = Vec::new();
    for input in inputs {
        let text = input.to_string_lossy();
        if !input.exists() && text.contains(['*', '?', '[']) {
            let matches = glob::glob(&text).map_err(|e| FindError::Glob {
                glob: text.to_string(),
                message: e.to_string(),
            })?;
            let before = files.len() + folders.len();
            for entry in matches {
                let path = entry.map_err(|e| FindError::Read {
                    path: e.path().to_path_buf(),
                    message: e.error().to_string(),
                })?;
                if path.is_dir() {
                    folders.push(path);
                } else {
                    files.push(path);
                }
            }
            if files.len() + folders.len() == before {
                return Err(FindError::NoMatch(text.to_string()));
            }
        } else if input.is_dir() {
            folders.push(input.clone());
        } else {
            std::fs::metadata(input).map_err(|e| FindError::Read {
                path: input.clone(),
                message: e.to_string(),
            })?;
            files.push(input.clone());
        }
    }
    for folder in folders {
        for entry in walkdir(&folder)? {
            if wanted(&entry) {
                files.push(entry);
            }
        }
    }
    files.sort();
    files.dedup();
    if files.is_empty() {
        return Err(FindError::NoFiles {
            input: inputs.first().cloned().unwrap_or_default(),
            looked_for: match pattern {
                Some(p) => format!("files matching --path-pattern `{}`", p.text()),
                None => "*_trials.csv".to_owned(),
            },
        });
    }
    check_total_size(
        &files,
        options.max_input_bytes.unwrap_or(DEFAULT_MAX_INPUT_BYTES),
    )?;
    Ok(files)
}

/// Refuses, before anything is read, files larger together than `limit` bytes, with the
/// memory they would need and how to go on.
fn check_total_size(files: &[PathBuf], limit: u64) -> Result<(), FindError> {
    let mut total = 0u64;
    let mut largest: Option<(u64, &PathBuf)> = None;
    for file in files {
        let size = std::fs::metadata(file)
            .map_err(|e| FindError::Read {
                path: file.clone(),
                message: e.to_string(),
            })?
            .len();
        total = total.saturating_add(size);
        if largest.is_none_or(|(l, _)| size > l) {
            largest = Some((size, file));
        }
    }
    match largest {
        Some((size, file)) if total > limit => Err(FindError::TooLarge {
            total,
            limit,
            files: files.len(),
            largest: file.clone(),
            largest_bytes: size,
        }),
        _ => Ok(()),
    }
}

/// `bytes` for people: `1.4 GB`, `310 MB`, `12 kB` (decimal units, as file managers show).
pub fn human_bytes(bytes: u64) -> String {
    let b = bytes as f64;
    if b >= 1e9 {
        format!("{:.1} GB", b / 1e9)
    } else if b >= 1e6 {
        format!("{:.0} MB", b / 1e6)
    } else {
        format!("{:.0} kB", b / 1e3)
    }
}

/// Every file below `dir`.
fn walkdir(dir: &Path) -> Result<Vec<PathBuf>, FindError> {
    let mut out = Vec::new();
    let mut pending = vec![dir.to_path_buf()];
    while let Some(dir) = pending.pop() {
        let entries = std::fs::read_dir(&dir).map_err(|e| FindError::Read {
            path: dir.clone(),
            message: e.to_string(),
        })?;
        for entry in entries {
            let path = entry
                .map_err(|e| FindError::Read {
                    path: dir.clone(),
                    message: e.to_string(),
                })?
                .path();
            if path.is_dir() {
                // Withdrawn participants' folders (`study-app withdraw`) are never data.
                if path.file_name().and_then(|n| n.to_str())
                    != Some(protocols::record::WITHDRAWN_FOLDER)
                {
                    pending.push(path);
                }
            } else {
                out.push(path);
            }
        }
    }
    Ok(out)
}

/// Several files read as one table of the columns a command needs: each file must have them
/// all (by name, in any order); each row remembers its file and line.
#[derive(Debug, Clone, Default)]
pub struct Combined {
    /// The needed columns, in the order asked for.
    pub names: Vec<String>,
    pub rows: Vec<csv::StringRecord>,
    /// Per row: its file (index into `files`) and the column numbers of `names` in that file.
    origin: Vec<u32>,
    layouts: Vec<Vec<usize>>,
    pub files: Vec<PathBuf>,
}

impl Combined {
    /// `file:line:column` of a row's value in column `name`.
    pub fn place(&self, row: usize, name: &str) -> String {
        let file = self.origin.get(row).copied().unwrap_or(0) as usize;
        let line = self
            .rows
            .get(row)
            .and_then(|r| r.position())
            .map_or(0, csv::Position::line);
        let column = self
            .names
            .iter()
            .position(|n| n == name)
            .and_then(|i| self.layouts.get(file).map(|l| l[i] + 1))
            .unwrap_or(0);
        format!("{}:{line}:{column}", self.files[file].display())
    }
}

/// Reads `files` (as [`find_files`] found them), keeping the columns `needed` and the rows
/// where every `filters` column has its value.
pub fn read_combined(
    files: &[PathBuf],
    options: &ReadOptions,
    needed: &[String],
    filters: &[(String, String)],
) -> Result<Combined, String> {
    let mut names: Vec<String> = needed.to_vec();
    for (column, _) in filters {
        if !names.contains(column) {
            names.push(column.clone());
        }
    }
    let mut combined = Combined {
        names: needed.to_vec(),
        files: files.to_vec(),
        ..Combined::default()
    };
    for (f, path) in files.iter().enumerate() {
        let table = read_table(path, options).map_err(|e| e.describe(path))?;
        let mut layout = Vec::with_capacity(names.len());
        for name in &names {
            let Some(i) = table.names.iter().position(|n| n == name) else {
                let suggestion = table
                    .names
                    .iter()
                    .map(|n| (strsim::jaro_winkler(n, name), n))
                    .filter(|(s, _)| *s > 0.8)
                    .max_by(|a, b| a.0.total_cmp(&b.0))
                    .map_or(String::new(), |(_, n)| format!(" (did you mean `{n}`?)"));
                return Err(format!(
                    "{}:1: no column `{name}`{suggestion}\n  help: its columns are {}",
                    path.display(),
                    protocols::diagnostic::short_list(&table.names)
                ));
            };
            layout.push(i);
        }
        let filter_columns: Vec<usize> = filters
            .iter()
            .map(|(c, _)| layout[names.iter().position(|n| n == c).unwrap_or(0)])
            .collect();
        'rows: for row in &table.rows {
            for ((_, value), &i) in filters.iter().zip(&filter_columns) {
                if row.get(i).map(str::trim) != Some(value.as_str()) {
                    continue 'rows;
                }
            }
            let mut record: csv::StringRecord = layout[..needed.len()]
                .iter()
                .map(|&i| row.get(i).unwrap_or(""))
                .collect();
            record.set_position(row.position().cloned());
            combined.rows.push(record);
            combined.origin.push(f as u32);
        }
        combined.layouts.push(layout[..needed.len()].to_vec());
    }
    Ok(combined)
}

#[derive(Debug, thiserror::Error)]
pub enum FindError {
    #[error("{path}: cannot read: {message}")]
    Read { path: PathBuf, message: String },
    #[error("`{glob}`: not a glob: {message}")]
    Glob { glob: String, message: String },
    #[error(
        "`{0}`: no file or folder matches\n  help: check the pattern; quote it so the shell passes it on"
    )]
    NoMatch(String),
    #[error(
        "{}: no data files found (looked for {looked_for}, and files given by name)\n  help: pass a results folder such as results/miencap, the files, or --path-pattern for another tool's layout",
        input.display()
    )]
    NoFiles { input: PathBuf, looked_for: String },
    #[error(
        "{}: the data files are {} together ({files} file(s); this one {}); a run reads at most {} unless --max-input-mb raises it\n  help: reading them may need {} of memory; on a machine with that much, pass --max-input-mb {}; otherwise analyse fewer files at a time (e.g. one condition's folder)",
        largest.display(),
        human_bytes(*total),
        human_bytes(*largest_bytes),
        human_bytes(*limit),
        human_bytes(total.saturating_mul(MEMORY_PER_INPUT_BYTE)),
        total.div_ceil(1_000_000)
    )]
    TooLarge {
        total: u64,
        limit: u64,
        files: usize,
        largest: PathBuf,
        largest_bytes: u64,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_beyond_the_input_limit_are_refused_and_a_raised_limit_lets_them_through() {
        let dir = std::env::temp_dir().join(format!("mien-input-limit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("a_trials.csv");
        std::fs::write(&file, "x,y\n1,2\n").unwrap();
        let options = |max| ReadOptions {
            max_input_bytes: Some(max),
            ..ReadOptions::default()
        };
        // 8 bytes.
        let error = find_files(std::slice::from_ref(&dir), &options(7)).unwrap_err();
        assert!(
            matches!(
                error,
                FindError::TooLarge {
                    total: 8,
                    limit: 7,
                    files: 1,
                    ..
                }
            ),
            "{error}"
        );
        assert_eq!(
            find_files(std::slice::from_ref(&dir), &options(8)).unwrap(),
            vec![file]
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn numbers_with_a_decimal_point_or_comma() {
        let point = ReadOptions::default();
        let comma = ReadOptions {
            decimal_comma: true,
            ..ReadOptions::default()
        };
        assert_eq!(point.number(" 0.75 "), Some(0.75));
        assert_eq!(point.number("0,75"), None);
        assert_eq!(comma.number("0,75"), Some(0.75));
        assert_eq!(comma.number("-12"), Some(-12.0));
        // A thousands separator is refused, not guessed.
        assert_eq!(comma.number("1.234,5"), None);
        assert_eq!(point.number("inf"), None);
    }
}
