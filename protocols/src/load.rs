//! Reading a protocol file: TOML parsing, then validation of every name and reference.
//!
//! All problems found are reported together, each with `file:line:column`, what is wrong and
//! what is expected. Nothing here panics on any input.

use std::fmt;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

use crate::diagnostic::{Diagnostic, SourceMap, suggestion_help};
use crate::format::RawProtocol;
use crate::model::Protocol;
use crate::validate::Validator;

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
    let mut validator = Validator::new(&map, *raw.format_version.get_ref());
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
