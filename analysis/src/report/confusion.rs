//! Confusion matrices of a scored choice: rows the levels of the factor it is scored against
//! (the intended answer), columns the options, cells row percentages (as scikit-learn's
//! `confusion_matrix(..., normalize="true")` × 100).

use serde::Serialize;

use super::trials::Trial;

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConfusionMatrix {
    /// The choice question's id.
    pub question: String,
    /// The factor the answers are scored against (the rows).
    pub target_factor: String,
    /// The between level, or `all`.
    pub group: String,
    /// The panel: a stimulus set's id, or a level of the plan's `rows` factor.
    pub panel: String,
    /// Display title, e.g. "NRT MienCap".
    pub title: String,
    /// With the plan's `columns`: the level of that factor this panel is across.
    pub column_level: Option<String>,
    /// For a split matrix: the `per` factor and its level.
    pub split: Option<(String, String)>,
    /// Levels of the target factor (row labels).
    pub rows: Vec<String>,
    /// Options (column labels).
    pub columns: Vec<String>,
    pub counts: Vec<Vec<u64>>,
    /// Row percentages; a row without trials is all zeros.
    pub percent: Vec<Vec<f64>>,
    /// Trials without an answer (not counted above).
    pub unanswered: u64,
    /// Prefix of the file stem (the question's id when a protocol has several figures).
    #[serde(skip)]
    pub prefix: String,
    /// Accuracy against chance, unbiased hit rates, κ and χ² of the matrix (not of a split
    /// one: those are figures only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recognition: Option<crate::recognition::Recognition>,
}

impl ConfusionMatrix {
    #[allow(clippy::too_many_arguments)] // One call site; every argument is a plain label.
    pub fn of(
        question: &str,
        question_index: usize,
        target_factor: &str,
        prefix: &str,
        group: &str,
        panel: &str,
        title: &str,
        split: Option<(&str, &str)>,
        trials: &[&Trial],
        rows: &[String],
        columns: &[String],
    ) -> Self {
        let mut counts = vec![vec![0u64; columns.len()]; rows.len()];
        let mut unanswered = 0;
        for t in trials {
            match cell(t, question_index, target_factor, rows, columns) {
                Some((r, c)) => counts[r][c] += 1,
                None => unanswered += 1,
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
            question: question.to_owned(),
            target_factor: target_factor.to_owned(),
            group: group.to_owned(),
            panel: panel.to_owned(),
            title: title.to_owned(),
            column_level: None,
            split: split.map(|(f, l)| (f.to_owned(), l.to_owned())),
            rows: rows.to_vec(),
            columns: columns.to_vec(),
            counts,
            percent,
            unanswered,
            prefix: prefix.to_owned(),
            recognition: None,
        }
    }

    /// Each participant's counts over `trials` (answered trials only), in the matrix's rows and
    /// columns, participants in order of first appearance.
    pub fn participant_counts(
        &self,
        question_index: usize,
        trials: &[&Trial],
    ) -> Vec<crate::recognition::ParticipantCounts> {
        let mut out: Vec<crate::recognition::ParticipantCounts> = Vec::new();
        // Participant → index into `out`: a report may have thousands of participants.
        let mut index: std::collections::HashMap<&str, usize> = std::collections::HashMap::new();
        for t in trials {
            let Some((r, c)) = cell(
                t,
                question_index,
                &self.target_factor,
                &self.rows,
                &self.columns,
            ) else {
                continue;
            };
            let i = *index.entry(t.participant.as_str()).or_insert_with(|| {
                out.push(crate::recognition::ParticipantCounts {
                    participant: t.participant.clone(),
                    counts: vec![vec![0; self.columns.len()]; self.rows.len()],
                });
                out.len() - 1
            });
            out[i].counts[r][c] += 1;
        }
        out
    }

    pub fn file_stem(&self) -> String {
        let mut stem = format!("confusion_{}{}_{}", self.prefix, self.group, self.panel);
        for level in self
            .column_level
            .iter()
            .chain(self.split.as_ref().map(|s| &s.1))
        {
            stem.push('_');
            stem.push_str(level);
        }
        stem
    }
}

/// A trial's cell: its level of the scored factor (row) and its answer (column); `None` when
/// unanswered or outside the matrix.
fn cell(
    t: &Trial,
    question_index: usize,
    target_factor: &str,
    rows: &[String],
    columns: &[String],
) -> Option<(usize, usize)> {
    let row = t
        .levels
        .get(target_factor)
        .and_then(|level| rows.iter().position(|r| r == level))?;
    let column = t.answers[question_index]
        .as_ref()
        .and_then(|a| columns.iter().position(|c| c == a))?;
    Some((row, column))
}
