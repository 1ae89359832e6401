//! Names a protocol gives: usable in file paths, CSV cells and template placeholders.

/// Names usable in file paths, CSV cells and template placeholders.
pub fn is_identifier(s: &str) -> bool {
    !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}
