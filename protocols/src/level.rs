//! A level of a factor, an option of a question or a field: its name and the label shown.

use serde::Serialize;

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Level {
    pub name: String,
    pub label: String,
}
