//! Confusion matrices of a scored choice: rows the levels of the factor it is scored against
//! (the intended answer), columns the options, cells row percentages (as scikit-learn's
//! `confusion_matrix(..., normalize="true")` × 100).

use serde::Serialize;

use protocols::Protocol;
use protocols::analyses::ConfusionSpec;

use super::trials::Trial;
use super::{ALL, level_names};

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

/// The confusion matrices of one `[[confusions]]` entry: per group, a panel per set without
/// the `rows` factor and per level of it (or per set when there is no `rows`), and the same
/// again per level of `per`.
pub(super) fn confusions(
    protocol: &Protocol,
    spec: &ConfusionSpec,
    extra_per: Option<&str>,
    prefix: &str,
    groups: &[String],
    main: &[&Trial],
) -> Vec<ConfusionMatrix> {
    let Some(question) = protocol
        .questions
        .iter()
        .position(|q| q.id == spec.question)
    else {
        return Vec::new();
    };
    let q = &protocol.questions[question];
    let Some(target) = q.correct_factor() else {
        return Vec::new();
    };
    let rows = level_names(protocol, target);
    let columns = q.option_names();
    // The sets whose trials have a level of the scored factor.
    let sets: Vec<&protocols::model::StimulusSet> = protocol
        .main
        .sets
        .iter()
        .filter_map(|s| protocol.stimulus_set(s))
        .filter(|s| s.cross.iter().any(|f| f == target) || s.fixed.contains_key(target))
        .collect();
    // Panels: (name, title, which trials).
    type Select<'a> = Box<dyn Fn(&Trial) -> bool + 'a>;
    let mut panels: Vec<(String, String, Select)> = Vec::new();
    match &spec.rows {
        Some(factor) => {
            for set in sets
                .iter()
                .filter(|s| !s.cross.contains(factor) && !s.fixed.contains_key(factor))
            {
                let id = set.id.clone();
                panels.push((
                    set.id.clone(),
                    super::capitalise(&set.id),
                    Box::new(move |t: &Trial| t.stimulus_set == id),
                ));
            }
            if let Some(f) = protocol.factor(factor) {
                for level in &f.levels {
                    let (factor, name) = (factor.clone(), level.name.clone());
                    panels.push((
                        level.name.clone(),
                        level.label.clone(),
                        Box::new(move |t: &Trial| t.levels.get(&factor) == Some(&name)),
                    ));
                }
            }
        }
        None => {
            for set in &sets {
                let id = set.id.clone();
                panels.push((
                    set.id.clone(),
                    super::capitalise(&set.id),
                    Box::new(move |t: &Trial| t.stimulus_set == id),
                ));
            }
        }
    }
    let per: Vec<&str> = spec
        .per
        .as_deref()
        .into_iter()
        .chain(extra_per.filter(|p| spec.per.as_deref() != Some(*p)))
        .collect();
    let mut out = Vec::new();
    for group in groups {
        let in_group: Vec<&Trial> = main
            .iter()
            .copied()
            .filter(|t| group == ALL || t.group.as_deref() == Some(group.as_str()))
            .collect();
        // With `columns`: each panel again per level of that factor.
        let column_levels: Vec<Option<String>> = match &spec.columns {
            Some(factor) => level_names(protocol, factor)
                .into_iter()
                .map(Some)
                .collect(),
            None => vec![None],
        };
        for (name, title, select) in &panels {
            // A panel whose trials lack the column factor (a set without it) is one matrix.
            let across = spec.columns.as_ref().is_some_and(|factor| {
                in_group
                    .iter()
                    .any(|t| select(t) && t.levels.contains_key(factor))
            });
            let levels_here: &[Option<String>] = if across { &column_levels } else { &[None] };
            for column_level in levels_here {
                let chosen: Vec<&Trial> = in_group
                    .iter()
                    .copied()
                    .filter(|t| select(t))
                    .filter(|t| match (&spec.columns, column_level) {
                        (Some(factor), Some(level)) => t.levels.get(factor) == Some(level),
                        _ => true,
                    })
                    .collect();
                let matrix = |split: Option<(&str, &str)>, trials: &[&Trial]| {
                    let mut m = ConfusionMatrix::of(
                        &spec.question,
                        question,
                        target,
                        prefix,
                        group,
                        name,
                        title,
                        split,
                        trials,
                        &rows,
                        &columns,
                    );
                    m.column_level = column_level.clone();
                    m
                };
                let mut whole = matrix(None, &chosen);
                let counts = whole.participant_counts(question, &chosen);
                if !counts.is_empty() {
                    whole.recognition = Some(crate::recognition::recognition(
                        target, &rows, &columns, &counts,
                    ));
                }
                out.push(whole);
                for factor in &per {
                    // Only panels whose trials have the factor split by it.
                    if chosen.iter().all(|t| !t.levels.contains_key(*factor)) {
                        continue;
                    }
                    for level in level_names(protocol, factor) {
                        let split: Vec<&Trial> = chosen
                            .iter()
                            .copied()
                            .filter(|t| t.levels.get(*factor) == Some(&level))
                            .collect();
                        out.push(matrix(Some((factor, &level)), &split));
                    }
                }
            }
        }
    }
    // χ² tests of one `[[confusions]]` entry form one family: Bonferroni over its matrices.
    let tested = out.iter().filter(|m| m.recognition.is_some()).count();
    for m in &mut out {
        if let Some(r) = &mut m.recognition {
            r.chi_square.p_bonferroni = (r.chi_square.p * tested as f64).min(1.0);
        }
    }
    out
}
