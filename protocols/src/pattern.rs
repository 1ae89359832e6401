//! File-name patterns that read values from a path: `sub-{participant}/ses-{session}_*.tsv`.
//!
//! The syntax is the stimulus templates' (`{name}` placeholders, [`crate::model::Template`])
//! with `*` for any text, read in the other direction: a template renders a path from levels;
//! a pattern parses levels from a path. `analysis` reads participant ids and factor levels
//! from other tools' file and folder names with it.
//!
//! Matching rules, so a pattern means one thing:
//! - a pattern of k `/`-separated parts matches the last k parts of a path (`\` counts as `/`);
//! - `{name}` matches one or more characters, `*` zero or more, neither crosses a `/`;
//! - of several ways to match, the one whose placeholders are shortest from the left wins
//!   (`{a}_{b}` on `x_y_z` gives a = `x`, b = `y_z`);
//! - a name used twice must match the same text both times (`sub-{p}/sub-{p}_beh.tsv`).

use std::collections::BTreeMap;

/// A parsed pattern.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PathPattern {
    text: String,
    /// Per `/`-separated part, its pieces.
    parts: Vec<Vec<Piece>>,
}

#[derive(Debug, Clone, PartialEq, Eq)]
enum Piece {
    Literal(String),
    Field(String),
    Any,
}

/// Why a pattern cannot be used; `column` is the 1-based character position in the pattern.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("pattern `{pattern}`, character {column}: {message}")]
pub struct PatternError {
    pub pattern: String,
    pub column: usize,
    pub message: String,
}

impl PathPattern {
    /// Parses `text`; a placeholder's name is a Mien name (letters, digits, `_`, `-`).
    pub fn parse(text: &str) -> Result<Self, PatternError> {
        let fail = |at: usize, message: String| PatternError {
            pattern: text.to_owned(),
            column: text[..at].chars().count() + 1,
            message,
        };
        let normalized = text.replace('\\', "/");
        if normalized.trim().is_empty() {
            return Err(fail(0, "the pattern is empty".into()));
        }
        let mut parts = Vec::new();
        let mut offset = 0;
        for part in normalized.split('/') {
            let mut pieces: Vec<Piece> = Vec::new();
            let mut literal = String::new();
            let mut chars = part.char_indices().peekable();
            while let Some((i, c)) = chars.next() {
                match c {
                    '{' => {
                        let rest = &part[i + 1..];
                        let Some(close) = rest.find('}') else {
                            return Err(fail(offset + i, "`{` is not closed by `}`".into()));
                        };
                        let name = &rest[..close];
                        if !crate::names::is_identifier(name) {
                            return Err(fail(
                                offset + i,
                                format!(
                                    "`{{{name}}}`: a placeholder names a column with letters, digits, `_` or `-`"
                                ),
                            ));
                        }
                        if matches!(pieces.last(), Some(Piece::Field(_) | Piece::Any))
                            && literal.is_empty()
                        {
                            return Err(fail(
                                offset + i,
                                format!(
                                    "`{{{name}}}` follows another placeholder or `*` directly: where one ends and the next begins is ambiguous; put text between them"
                                ),
                            ));
                        }
                        if !literal.is_empty() {
                            pieces.push(Piece::Literal(std::mem::take(&mut literal)));
                        }
                        pieces.push(Piece::Field(name.to_owned()));
                        // Skip the name and the closing brace.
                        for _ in 0..name.chars().count() + 1 {
                            chars.next();
                        }
                    }
                    '}' => return Err(fail(offset + i, "`}` without `{`".into())),
                    '*' => {
                        if !literal.is_empty() {
                            pieces.push(Piece::Literal(std::mem::take(&mut literal)));
                        }
                        if !matches!(pieces.last(), Some(Piece::Any)) {
                            pieces.push(Piece::Any);
                        }
                    }
                    _ => literal.push(c),
                }
            }
            if !literal.is_empty() {
                pieces.push(Piece::Literal(literal));
            }
            if pieces.is_empty() {
                return Err(fail(
                    offset,
                    "an empty part (`//`, or a `/` at an end)".into(),
                ));
            }
            parts.push(pieces);
            offset += part.len() + 1;
        }
        Ok(Self {
            text: text.to_owned(),
            parts,
        })
    }

    /// The pattern as written.
    pub fn text(&self) -> &str {
        &self.text
    }

    /// The placeholder names, each once, in order of first appearance.
    pub fn fields(&self) -> Vec<&str> {
        let mut names: Vec<&str> = Vec::new();
        for piece in self.parts.iter().flatten() {
            if let Piece::Field(name) = piece
                && !names.contains(&name.as_str())
            {
                names.push(name);
            }
        }
        names
    }

    /// The placeholders' values if `path` matches (its last parts; see the module rules).
    pub fn matches(&self, path: &str) -> Option<BTreeMap<String, String>> {
        let normalized = path.replace('\\', "/");
        let components: Vec<&str> = normalized.split('/').filter(|c| !c.is_empty()).collect();
        if components.len() < self.parts.len() {
            return None;
        }
        let tail = &components[components.len() - self.parts.len()..];
        let mut values = BTreeMap::new();
        for (pieces, component) in self.parts.iter().zip(tail) {
            if !match_part(pieces, component, &mut values) {
                return None;
            }
        }
        Some(values)
    }
}

/// Backtracking match of one part, placeholders shortest first.
fn match_part(pieces: &[Piece], text: &str, values: &mut BTreeMap<String, String>) -> bool {
    let Some((first, rest)) = pieces.split_first() else {
        return text.is_empty();
    };
    match first {
        Piece::Literal(literal) => text
            .strip_prefix(literal.as_str())
            .is_some_and(|after| match_part(rest, after, values)),
        Piece::Any | Piece::Field(_) => {
            let minimum = usize::from(matches!(first, Piece::Field(_)));
            let ends: Vec<usize> = text
                .char_indices()
                .map(|(i, _)| i)
                .chain(std::iter::once(text.len()))
                .collect();
            for &end in &ends {
                if text[..end].chars().count() < minimum {
                    continue;
                }
                let taken = &text[..end];
                if let Piece::Field(name) = first {
                    match values.get(name) {
                        Some(earlier) if earlier != taken => continue,
                        Some(_) => {
                            if match_part(rest, &text[end..], values) {
                                return true;
                            }
                            continue;
                        }
                        None => {
                            values.insert(name.clone(), taken.to_owned());
                            if match_part(rest, &text[end..], values) {
                                return true;
                            }
                            values.remove(name);
                            continue;
                        }
                    }
                }
                if match_part(rest, &text[end..], values) {
                    return true;
                }
            }
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn values(pattern: &str, path: &str) -> Option<Vec<(String, String)>> {
        PathPattern::parse(pattern)
            .unwrap_or_else(|e| panic!("{e}"))
            .matches(path)
            .map(|v| v.into_iter().collect())
    }

    fn pair(a: &str, b: &str) -> (String, String) {
        (a.to_owned(), b.to_owned())
    }

    #[test]
    fn folder_and_file_names_give_values() {
        assert_eq!(
            values("{participant}/subject.csv", "/data/lab/P07/subject.csv"),
            Some(vec![pair("participant", "P07")])
        );
        assert_eq!(
            values(
                "sub-{participant}_ses-{session}_*.csv",
                "sub-03_ses-2_task-faces.csv"
            ),
            Some(vec![pair("participant", "03"), pair("session", "2")])
        );
        // RAVDESS names: seven fields separated by dashes.
        assert_eq!(
            values(
                "{modality}-{channel}-{emotion}-{intensity}-{statement}-{repetition}-{actor}.mp4",
                "Actor_12/02-01-06-01-02-01-12.mp4"
            ),
            Some(vec![
                pair("actor", "12"),
                pair("channel", "01"),
                pair("emotion", "06"),
                pair("intensity", "01"),
                pair("modality", "02"),
                pair("repetition", "01"),
                pair("statement", "02"),
            ])
        );
        assert_eq!(values("{participant}/subject.csv", "P07/other.csv"), None);
        assert_eq!(values("{a}/{b}/x.csv", "x.csv"), None);
        assert_eq!(
            values("{p}\\x.csv", "C:\\data\\S1\\x.csv"),
            Some(vec![pair("p", "S1")])
        );
    }

    #[test]
    fn shortest_from_the_left_and_repeated_names_agree() {
        assert_eq!(
            values("{a}_{b}", "x_y_z"),
            Some(vec![pair("a", "x"), pair("b", "y_z")])
        );
        assert_eq!(
            values("sub-{p}/sub-{p}_beh.tsv", "sub-04/sub-04_beh.tsv"),
            Some(vec![pair("p", "04")])
        );
        assert_eq!(
            values("sub-{p}/sub-{p}_beh.tsv", "sub-04/sub-05_beh.tsv"),
            None
        );
        // A placeholder is never empty; `*` may be.
        assert_eq!(values("{p}.csv", ".csv"), None);
        assert_eq!(values("data*.csv", "data.csv"), Some(vec![]));
    }

    #[test]
    fn malformed_patterns_are_refused_with_a_position() {
        for (pattern, column, part) in [
            ("{participant/x.csv", 1, "not closed"),
            ("a}.csv", 2, "without `{`"),
            ("{a b}.csv", 1, "letters, digits"),
            ("{a}{b}.csv", 4, "ambiguous"),
            ("*{b}.csv", 2, "ambiguous"),
            ("a//b.csv", 3, "empty part"),
            ("", 1, "empty"),
        ] {
            let e = PathPattern::parse(pattern).expect_err(pattern);
            assert_eq!(e.column, column, "{pattern}: {e}");
            assert!(e.message.contains(part), "{pattern}: {e}");
        }
        assert_eq!(
            PathPattern::parse("sub-{p}/ses-{s}_{p}.csv")
                .unwrap()
                .fields(),
            vec!["p", "s"]
        );
    }
}
