//! The CSV scanner under every reader: a delimited text file read once with the csv crate into
//! its column names and text rows, each row knowing its line; faults located by line and
//! column; the separator sniffed from the header line when not given.

use std::path::Path;

/// Why a CSV could not be scanned.
pub(crate) enum ScanError {
    Io(String),
    /// Something wrong with the file as a whole (its path, a sheet), already explained.
    Path(String),
    /// A structural fault at a place in the file (1-based line and column).
    Located {
        line: usize,
        column: usize,
        message: String,
    },
}

impl ScanError {
    /// `path:line:column: message` or `path: cannot read: message`.
    pub(crate) fn describe(self, path: &Path) -> String {
        match self {
            ScanError::Io(message) => format!("{}: cannot read: {message}", path.display()),
            ScanError::Path(message) => format!("{}: {message}", path.display()),
            ScanError::Located {
                line,
                column,
                message,
            } => format!("{}:{line}:{column}: {message}", path.display()),
        }
    }
}

/// A whole CSV read once with the csv crate: its column names (a UTF-8 BOM removed from the
/// first) and every row as text, each knowing its line. Faults are located: bytes that are
/// not UTF-8, an empty file, a row of the wrong width, a torn last line. The separator is
/// `separator`, or sniffed from the header line.
pub(crate) fn read_text_records(
    path: &Path,
    separator: Option<u8>,
) -> Result<(Vec<String>, Vec<csv::StringRecord>), ScanError> {
    let mut header = Vec::new();
    let mut rows = Vec::new();
    scan_text_records(path, separator, |record| match record {
        Record::Header(names) => header = names.to_vec(),
        Record::Row(row) => rows.push(row.clone()),
    })?;
    Ok((header, rows))
}

/// What [`scan_text_records`] hands on: the column names once, then each row.
#[derive(Debug)]
pub(crate) enum Record<'a> {
    Header(&'a [String]),
    Row(&'a csv::StringRecord),
}

/// [`read_text_records`] without keeping the rows: `visit` gets the column names, then each
/// row in turn, in one record the reader reuses (so a large file costs no allocation per row).
pub(crate) fn scan_text_records(
    path: &Path,
    separator: Option<u8>,
    mut visit: impl FnMut(Record),
) -> Result<(), ScanError> {
    let bytes = std::fs::read(path).map_err(|e| ScanError::Io(e.to_string()))?;
    let text =
        protocols::diagnostic::utf8(Path::new(""), &bytes).map_err(|d| ScanError::Located {
            line: d.line,
            column: d.column,
            message: format!("{}\n  help: {}", d.message, d.help.unwrap_or_default()),
        })?;
    let text = text.trim_start_matches('\u{feff}');
    if text.trim().is_empty() {
        return Err(ScanError::Located {
            line: 1,
            column: 1,
            message: "the file is empty; a CSV needs a header line and one row per observation"
                .into(),
        });
    }
    // The csv crate counts a CRLF line's `\n` into the next record, so its lines would lag by
    // one: CRLF is read as LF.
    let text: std::borrow::Cow<str> = if text.contains('\r') {
        text.replace("\r\n", "\n").into()
    } else {
        text.into()
    };
    let text = text.as_ref();
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .delimiter(separator.unwrap_or_else(|| sniff_separator(text)))
        .from_reader(text.as_bytes());
    let header: Vec<String> = reader
        .headers()
        .map_err(|e| csv_fault(&e, text, 0))?
        .iter()
        .map(str::to_owned)
        .collect();
    visit(Record::Header(&header));
    let mut record = csv::StringRecord::new();
    while reader
        .read_record(&mut record)
        .map_err(|e| csv_fault(&e, text, header.len()))?
    {
        visit(Record::Row(&record));
    }
    Ok(())
}

/// A csv crate error at its line, with the help the faults need.
fn csv_fault(e: &csv::Error, text: &str, header_fields: usize) -> ScanError {
    let line = e.position().map_or(0, |p| p.line() as usize);
    let message = match e.kind() {
        csv::ErrorKind::UnequalLengths { len, .. } => {
            let torn = !text.ends_with('\n') && line == text.lines().count();
            format!(
                "this row has {len} field(s), the header has {header_fields}{}",
                if torn {
                    "\n  help: the last line is incomplete (the file was cut off mid-write); remove it or restore the file"
                } else {
                    "\n  help: a column is missing or a value holds an unquoted separator"
                }
            )
        }
        _ => e.to_string(),
    };
    ScanError::Located {
        line,
        column: 1,
        message,
    }
}

/// The field separator of a delimited text file, from its header line (outside quotes): a
/// tab (TSV) or a semicolon (European spreadsheet exports, whose decimal separator is the
/// comma) when the header has more of them than commas; otherwise a comma.
pub(crate) fn sniff_separator(text: &str) -> u8 {
    let header = text
        .trim_start_matches('\u{feff}')
        .lines()
        .next()
        .unwrap_or("");
    let (mut quoted, mut commas, mut tabs, mut semicolons) = (false, 0, 0, 0);
    for c in header.chars() {
        match c {
            '"' => quoted = !quoted,
            ',' if !quoted => commas += 1,
            '\t' if !quoted => tabs += 1,
            ';' if !quoted => semicolons += 1,
            _ => {}
        }
    }
    if tabs > commas && tabs >= semicolons {
        b'\t'
    } else if semicolons > commas {
        b';'
    } else {
        b','
    }
}

#[cfg(test)]
mod tests {
    use super::sniff_separator;

    #[test]
    fn the_separator_is_read_from_the_header_line() {
        assert_eq!(sniff_separator("a,b,c\n1,2,3\n"), b',');
        assert_eq!(sniff_separator("a\tb\tc\n1\t2,5\t3\n"), b'\t');
        assert_eq!(sniff_separator("\u{feff}a;b;c\n1;2,5;3\n"), b';');
        // A separator inside a quoted header name does not count.
        assert_eq!(sniff_separator("\"a;b\",c\n1,2\n"), b',');
        assert_eq!(sniff_separator("single\n1\n"), b',');
    }
}
