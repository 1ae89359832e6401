//! Confusion matrices of perceived expression: rows the intended emotion, columns the chosen
//! response (including `other`), cells row percentages (as scikit-learn's
//! `confusion_matrix(..., normalize="true")` × 100).

use serde::Serialize;

use super::trials::Trial;

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConfusionMatrix {
    pub media: String,
    /// `human` or a method level.
    pub source: String,
    /// Display title, e.g. "NRT MienCap".
    pub title: String,
    /// Set for a per-character matrix.
    pub character: Option<String>,
    /// Intended emotions (row labels).
    pub rows: Vec<String>,
    /// Response options (column labels).
    pub columns: Vec<String>,
    pub counts: Vec<Vec<u64>>,
    /// Row percentages; a row without trials is all zeros.
    pub percent: Vec<Vec<f64>>,
    /// Trials without a response, or whose response is not an option (not counted above).
    pub unanswered: u64,
}

impl ConfusionMatrix {
    pub fn of(
        media: &str,
        source: &str,
        title: &str,
        character: Option<&str>,
        trials: &[&Trial],
        rows: &[String],
        columns: &[String],
    ) -> Self {
        let mut counts = vec![vec![0u64; columns.len()]; rows.len()];
        let mut unanswered = 0;
        for t in trials {
            let row = rows.iter().position(|r| r == &t.target);
            let column = t
                .response
                .as_ref()
                .and_then(|r| columns.iter().position(|c| c == r));
            match (row, column) {
                (Some(r), Some(c)) => counts[r][c] += 1,
                _ => unanswered += 1,
            }
        }
        let percent = counts
            .iter()
            .map(|row| {
                let total: u64 = row.iter().sum();
                row.iter()
                    .map(|&c| {
                        if total == 0 {
                            0.0
                        } else {
                            100.0 * c as f64 / total as f64
                        }
                    })
                    .collect()
            })
            .collect();
        Self {
            media: media.to_owned(),
            source: source.to_owned(),
            title: title.to_owned(),
            character: character.map(str::to_owned),
            rows: rows.to_vec(),
            columns: columns.to_vec(),
            counts,
            percent,
            unanswered,
        }
    }

    pub fn file_stem(&self) -> String {
        match &self.character {
            None => format!("confusion_{}_{}", self.media, self.source),
            Some(c) => format!("confusion_{}_{}_{c}", self.media, self.source),
        }
    }
}
