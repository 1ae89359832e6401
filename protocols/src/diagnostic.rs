//! Errors that point at a place in a file: `path:line:column: message`, with a hint.

use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// One problem found in an input file, located by line and column (both 1-based).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Diagnostic {
    pub path: PathBuf,
    pub line: usize,
    pub column: usize,
    pub message: String,
    /// What to do about it, when we can say.
    pub help: Option<String>,
}

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}:{}:{}: {}",
            self.path.display(),
            self.line,
            self.column,
            self.message
        )?;
        if let Some(help) = &self.help {
            write!(f, "\n  help: {help}")?;
        }
        Ok(())
    }
}

impl std::error::Error for Diagnostic {}

/// `bytes` as text, or a diagnostic at the first byte that is not UTF-8.
pub fn utf8<'b>(path: &Path, bytes: &'b [u8]) -> Result<&'b str, Diagnostic> {
    std::str::from_utf8(bytes).map_err(|e| {
        let valid = std::str::from_utf8(&bytes[..e.valid_up_to()]).unwrap_or_default();
        SourceMap::new(path, valid).diagnostic(
            valid.len()..valid.len(),
            format!(
                "the file is not UTF-8 text (invalid byte 0x{:02x})",
                bytes[e.valid_up_to()]
            ),
            Some("save it as UTF-8 (in Excel: CSV UTF-8; in an editor: encoding UTF-8)".into()),
        )
    })
}

/// Reads a text file: `what` names it in the message when it cannot be read; bytes that are
/// not UTF-8 are located.
pub fn read_text(path: &Path, what: &str) -> Result<String, Diagnostic> {
    let bytes = std::fs::read(path).map_err(|e| Diagnostic {
        path: path.to_path_buf(),
        line: 1,
        column: 1,
        message: format!("cannot read the {what}: {e}"),
        help: None,
    })?;
    utf8(path, &bytes).map(str::to_owned)
}

/// Maps byte offsets of one source text to 1-based line and column (columns count characters).
#[derive(Debug)]
pub struct SourceMap<'a> {
    path: &'a Path,
    text: &'a str,
}

impl<'a> SourceMap<'a> {
    pub fn new(path: &'a Path, text: &'a str) -> Self {
        Self { path, text }
    }

    /// The file the offsets are in.
    pub fn path(&self) -> &'a Path {
        self.path
    }

    pub fn line_column(&self, offset: usize) -> (usize, usize) {
        let offset = offset.min(self.text.len());
        // A span may start inside a multi-byte character only if the parser says so; step back
        // to a character boundary rather than panic on slicing.
        let mut boundary = offset;
        while !self.text.is_char_boundary(boundary) {
            boundary -= 1;
        }
        let before = &self.text[..boundary];
        let line = before.matches('\n').count() + 1;
        let line_start = before.rfind('\n').map_or(0, |i| i + 1);
        let column = before[line_start..].chars().count() + 1;
        (line, column)
    }

    pub fn diagnostic(
        &self,
        span: Range<usize>,
        message: impl Into<String>,
        help: Option<String>,
    ) -> Diagnostic {
        let (line, column) = self.line_column(span.start);
        Diagnostic {
            path: self.path.to_path_buf(),
            line,
            column,
            message: message.into(),
            help,
        }
    }
}

/// The closest candidate to `word` by normalized Damerau-Levenshtein similarity, if it is close
/// enough to be a plausible typo.
pub fn did_you_mean<'c>(
    word: &str,
    candidates: impl IntoIterator<Item = &'c str>,
) -> Option<&'c str> {
    candidates
        .into_iter()
        .map(|c| (strsim::normalized_damerau_levenshtein(word, c), c))
        .filter(|(score, _)| *score >= 0.6)
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, c)| c)
}

/// How many names a message lists before it says how many more there are.
pub const LISTED_NAMES: usize = 12;

/// `a, b, c` — or, past [`LISTED_NAMES`], the first ones and "… and 2,988 more", so a
/// mistake in a design with thousands of levels gives a message, not a page.
pub fn short_list<S: AsRef<str>>(items: &[S]) -> String {
    let shown: Vec<&str> = items.iter().take(LISTED_NAMES).map(AsRef::as_ref).collect();
    let rest = items.len().saturating_sub(LISTED_NAMES);
    if rest == 0 {
        shown.join(", ")
    } else {
        format!("{} … and {} more", shown.join(", "), thousands(rest))
    }
}

/// 2988 → "2,988".
fn thousands(n: usize) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// A help line that suggests the nearest candidate and lists the rest (shortened).
pub fn suggestion_help(word: &str, candidates: &[&str]) -> String {
    match did_you_mean(word, candidates.iter().copied()) {
        Some(best) => format!(
            "did you mean `{best}`? expected one of: {}",
            short_list(candidates)
        ),
        None => format!("expected one of: {}", short_list(candidates)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_and_column_are_one_based_and_count_characters() {
        let text = "a = 1\nbé = \"x\"\n";
        let map = SourceMap::new(Path::new("p.toml"), text);
        assert_eq!(map.line_column(0), (1, 1));
        assert_eq!(map.line_column(6), (2, 1));
        // `=` on line 2 comes after the two-byte `é`.
        let eq = text.rfind('=').unwrap();
        assert_eq!(map.line_column(eq), (2, 4));
        assert_eq!(map.line_column(10_000), (3, 1));
    }

    #[test]
    fn long_lists_are_shortened_with_a_count() {
        let names: Vec<String> = (0..3000).map(|i| format!("l{i}")).collect();
        assert_eq!(
            short_list(&names),
            "l0, l1, l2, l3, l4, l5, l6, l7, l8, l9, l10, l11 … and 2,988 more"
        );
        assert_eq!(short_list(&["a", "b"]), "a, b");
        assert_eq!(thousands(1_234_567), "1,234,567");
    }

    #[test]
    fn did_you_mean_finds_typos_and_ignores_strangers() {
        assert_eq!(did_you_mean("levles", ["name", "levels"]), Some("levels"));
        assert_eq!(did_you_mean("zzz", ["name", "levels"]), None);
    }
}
