//! Expanding a protocol's phases into the trials they contain, in design order.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::model::{
    COPY_ATTRIBUTE, Phase, Protocol, STIMULUS_ID_ATTRIBUTE, STIMULUS_SET_ATTRIBUTE, StimulusKind,
    StimulusSet, Template,
};
use crate::pairs::Pairs;

/// One trial of the design: which stimulus, and the level of every factor it fixes.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct TrialSpec {
    pub stimulus_set: String,
    pub kind: StimulusKind,
    /// Factor name → level, for the factors this trial's set crosses or fixes (of a paired
    /// trial: its cell, without the compared factor).
    pub levels: BTreeMap<String, String>,
    /// A paired trial's id: its members' ids in canonical order, joined by `+`.
    pub stimulus_id: String,
    /// The two stimuli of a paired trial.
    pub pair: Option<PairSpec>,
}

/// A paired trial's members in the design's canonical order (the `against` level, or the
/// earlier level, first); the schedule decides which is shown in place `a`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct PairSpec {
    /// The compared factor; `None` for a stimulus against itself.
    pub factor: Option<String>,
    pub members: [Member; 2],
    /// Which member is known to be better (a catch pair), if one is.
    pub better: Option<usize>,
    /// The pair's position among its set's pairs, from 0, and the phase's repeat it is in
    /// (what counterbalancing alternates on).
    pub index: usize,
    pub repeat: usize,
}

/// One stimulus of a pair: its id and every level it has (the compared factor's included).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Member {
    pub stimulus_id: String,
    pub levels: BTreeMap<String, String>,
}

impl Member {
    /// The member's level of the compared factor (`None` for identical pairs).
    pub fn level(&self, factor: Option<&str>) -> Option<&str> {
        self.levels.get(factor?).map(String::as_str)
    }
}

impl TrialSpec {
    /// The value of an attribute used by constraints: a factor level, `stimulus_id` or
    /// `stimulus_set`. A factor the trial does not have (e.g. `character` on a human trial)
    /// reads as `None`, and two `None`s count as the same value.
    pub fn attribute(&self, name: &str) -> Option<&str> {
        attribute_of(name, &self.stimulus_id, &self.stimulus_set, &self.levels)
    }

    /// The stimulus file for a between-participants level (relative to the stimulus folder).
    /// For a set that selects its files by name, the pattern with this trial's levels written
    /// in: the file itself is bound by the folder's manifest ([`select_files`]).
    pub fn stimulus_file(&self, protocol: &Protocol, condition: &str) -> Option<String> {
        file_of(
            protocol,
            &self.stimulus_set,
            &self.levels,
            &self.stimulus_id,
            condition,
        )
    }

    /// The file of member `member` (0 or 1) of a paired trial, for a between level.
    pub fn member_file(
        &self,
        protocol: &Protocol,
        condition: &str,
        member: usize,
    ) -> Option<String> {
        let m = self.pair.as_ref()?.members.get(member)?;
        file_of(
            protocol,
            &self.stimulus_set,
            &m.levels,
            &m.stimulus_id,
            condition,
        )
    }
}

/// The file of a stimulus of `set_id` with these levels and id, for a between level.
fn file_of(
    protocol: &Protocol,
    set_id: &str,
    levels: &BTreeMap<String, String>,
    stimulus_id: &str,
    condition: &str,
) -> Option<String> {
    {
        let set = protocol.stimulus_set(set_id)?;
        let template = set
            .files
            .get(condition)
            .or_else(|| set.files.get("default"))?;
        let mut values = levels.clone();
        if let Some(between) = &protocol.between {
            values.insert(between.name.clone(), condition.to_owned());
        }
        if let Some(select) = &set.select {
            for (field, value) in &select.keep {
                values.insert(field.clone(), value.clone());
            }
            let encoded: BTreeMap<String, String> = values
                .iter()
                .map(|(field, value)| {
                    let text = select
                        .encode(field, value)
                        .unwrap_or_else(|| format!("{{{field}}}"));
                    (field.clone(), text)
                })
                .collect();
            return Some(render_keeping_unknown(template, &encoded));
        }
        values.insert(STIMULUS_ID_ATTRIBUTE.to_owned(), stimulus_id.to_owned());
        Some(template.render(&values))
    }
}

pub(crate) fn attribute_of<'a>(
    name: &str,
    stimulus_id: &'a str,
    stimulus_set: &'a str,
    levels: &'a BTreeMap<String, String>,
) -> Option<&'a str> {
    match name {
        STIMULUS_ID_ATTRIBUTE => Some(stimulus_id),
        STIMULUS_SET_ATTRIBUTE => Some(stimulus_set),
        factor => levels.get(factor).map(String::as_str),
    }
}

/// A template with the given placeholders filled and the others left as `{name}`.
fn render_keeping_unknown(template: &Template, values: &BTreeMap<String, String>) -> String {
    let mut all = values.clone();
    for name in template.placeholders().unwrap_or_default() {
        all.entry(name.to_owned())
            .or_insert_with(|| format!("{{{name}}}"));
    }
    template.render(&all)
}

/// Every combination of the set's crossed factors, the first factor varying slowest; a set
/// selecting `per_cell` > 1 files gives that many stimuli per combination (`{copy}` 1, 2, …);
/// a paired set gives its pairs instead ([`PairSpec`]).
pub fn set_trials(protocol: &Protocol, set: &StimulusSet) -> Vec<TrialSpec> {
    let mut combinations: Vec<BTreeMap<String, String>> = vec![set.fixed.clone()];
    for factor_name in &set.cross {
        let Some(factor) = protocol.factor(factor_name) else {
            continue;
        };
        combinations = combinations
            .into_iter()
            .flat_map(|partial| {
                factor.levels.iter().map(move |level| {
                    let mut next = partial.clone();
                    next.insert(factor_name.clone(), level.name.clone());
                    next
                })
            })
            .collect();
    }
    let copies = set.select.as_ref().map_or(1, |s| s.per_cell);
    let singles: Vec<TrialSpec> = combinations
        .into_iter()
        .flat_map(|levels| {
            (1..=copies).map(move |copy| {
                let mut values = levels.clone();
                if copies > 1 {
                    values.insert(COPY_ATTRIBUTE.to_owned(), copy.to_string());
                }
                TrialSpec {
                    stimulus_set: set.id.clone(),
                    kind: set.kind,
                    stimulus_id: set.stimulus_id.render(&values),
                    levels: levels.clone(),
                    pair: None,
                }
            })
        })
        .collect();
    match &set.pairs {
        Some(pairs) => paired_trials(set, pairs, singles),
        None => singles,
    }
}

/// A paired set's trials: per cell of its factors other than the compared one (in the
/// crossing's order), one trial per pair of compared levels; or each stimulus against itself.
fn paired_trials(set: &StimulusSet, pairs: &Pairs, singles: Vec<TrialSpec>) -> Vec<TrialSpec> {
    let member = |t: &TrialSpec| Member {
        stimulus_id: t.stimulus_id.clone(),
        levels: t.levels.clone(),
    };
    let paired = |cell: BTreeMap<String, String>, members: [Member; 2], better, index| TrialSpec {
        stimulus_set: set.id.clone(),
        kind: set.kind,
        stimulus_id: format!("{}+{}", members[0].stimulus_id, members[1].stimulus_id),
        levels: cell,
        pair: Some(PairSpec {
            factor: pairs.factor().map(str::to_owned),
            members,
            better,
            index,
            repeat: 0,
        }),
    };
    let Some(factor) = pairs.factor() else {
        return singles
            .iter()
            .enumerate()
            .map(|(index, t)| paired(t.levels.clone(), [member(t), member(t)], None, index))
            .collect();
    };
    // Cells in the order their first stimulus comes in the crossing.
    let mut cells: Vec<(BTreeMap<String, String>, Vec<&TrialSpec>)> = Vec::new();
    for t in &singles {
        let mut cell = t.levels.clone();
        cell.remove(factor);
        match cells.iter_mut().find(|(c, _)| *c == cell) {
            Some((_, members)) => members.push(t),
            None => cells.push((cell, vec![t])),
        }
    }
    let mut out = Vec::new();
    for (cell, stimuli) in cells {
        let of = |level: &str| {
            stimuli
                .iter()
                .find(|t| t.levels.get(factor).is_some_and(|l| l == level))
        };
        for (first, second) in pairs.level_pairs().into_iter().flatten() {
            let (Some(x), Some(y)) = (of(&first), of(&second)) else {
                continue;
            };
            let better = pairs.better().map(|b| if b == first { 0 } else { 1 });
            let index = out.len();
            out.push(paired(cell.clone(), [member(x), member(y)], better, index));
        }
    }
    out
}

/// A selected file: the stimulus it shows, the file, and every field its name gave (after
/// the codes), factors and others alike (`statement`, `repetition`, …) — the manifest keeps
/// them as labels.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SelectedFile {
    pub stimulus_id: String,
    pub file: String,
    pub fields: BTreeMap<String, String>,
}

/// What a set's pattern made of a folder's files, for one between level.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FileSelection {
    /// One per stimulus of the set whose cell has its files, in design order.
    pub selected: Vec<SelectedFile>,
    /// Cells with fewer files than `per_cell`: the cell (`factor=level, …`), the stimulus ids
    /// left without a file, and the files the cell did get.
    pub short: Vec<(String, Vec<String>, Vec<String>)>,
    /// Cells with more files than `per_cell`: the cell and all of its files.
    pub crowded: Vec<(String, Vec<String>)>,
    /// Files the pattern matches that no cell uses, each with why (a code the set does not
    /// define, a `keep` it fails, a level the set does not cross…).
    pub passed_over: Vec<(String, String)>,
}

/// Binds a selecting set's stimuli to `files` (relative paths with `/`, as in the folder):
/// each file matching the set's pattern for `condition` whose fields pass the set's codes,
/// `keep`, fixed levels and condition gives its cell's levels; within a cell the files go to
/// copies 1, 2, … in path order. Pure: the caller lists the folder.
pub fn select_files(
    protocol: &Protocol,
    set: &StimulusSet,
    condition: &str,
    files: &[String],
) -> FileSelection {
    let mut out = FileSelection::default();
    let (Some(select), Some(template)) = (
        &set.select,
        set.files
            .get(condition)
            .or_else(|| set.files.get("default")),
    ) else {
        return out;
    };
    let Ok(pattern) = crate::pattern::PathPattern::parse(&template.0) else {
        return out;
    };
    let depth = template.0.replace('\\', "/").split('/').count();
    let between = protocol.between.as_ref().map(|b| b.name.as_str());
    // Cell (factor, level pairs in `cross` order) → its files with their fields.
    type Cell = Vec<(String, String)>;
    type Found = Vec<(String, BTreeMap<String, String>)>;
    let mut by_cell: BTreeMap<Cell, Found> = BTreeMap::new();
    let mut sorted: Vec<&String> = files.iter().collect();
    sorted.sort();
    'files: for file in sorted {
        if file.split('/').count() != depth {
            continue;
        }
        let Some(raw) = pattern.matches(file) else {
            continue;
        };
        let mut fields = BTreeMap::new();
        for (field, text) in &raw {
            match select.decode(field, text) {
                Some(value) => {
                    fields.insert(field.clone(), value.to_owned());
                }
                None => {
                    out.passed_over.push((
                        file.clone(),
                        format!("`{text}` is not one of the codes of {{{field}}}"),
                    ));
                    continue 'files;
                }
            }
        }
        for (field, wanted) in select.keep.iter().chain(set.fixed.iter()) {
            if let Some(value) = fields.get(field)
                && value != wanted
            {
                out.passed_over.push((
                    file.clone(),
                    format!("{field} is `{value}`, not `{wanted}`"),
                ));
                continue 'files;
            }
        }
        if let Some(between) = between
            && let Some(value) = fields.get(between)
            && value != condition
        {
            continue; // another condition's file
        }
        let mut cell = Vec::new();
        for factor_name in &set.cross {
            let value = fields.get(factor_name).cloned().unwrap_or_default();
            let declared = protocol
                .factor(factor_name)
                .is_some_and(|f| f.level_names().any(|l| l == value));
            if !declared {
                out.passed_over.push((
                    file.clone(),
                    format!("{factor_name} `{value}` is not a level of the factor"),
                ));
                continue 'files;
            }
            cell.push((factor_name.clone(), value));
        }
        by_cell
            .entry(cell)
            .or_default()
            .push((file.clone(), fields));
    }
    let trials = set_trials(protocol, set);
    for chunk in trials.chunks(select.per_cell.max(1)) {
        let Some(first) = chunk.first() else { continue };
        let cell: Vec<(String, String)> = set
            .cross
            .iter()
            .map(|f| (f.clone(), first.levels.get(f).cloned().unwrap_or_default()))
            .collect();
        let describe = || {
            cell.iter()
                .map(|(f, l)| format!("{f}={l}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let found = by_cell.remove(&cell).unwrap_or_default();
        if found.len() > chunk.len() {
            out.crowded
                .push((describe(), found.into_iter().map(|(f, _)| f).collect()));
            continue;
        }
        if found.len() < chunk.len() {
            out.short.push((
                describe(),
                chunk[found.len()..]
                    .iter()
                    .map(|t| t.stimulus_id.clone())
                    .collect(),
                found.iter().map(|(f, _)| f.clone()).collect(),
            ));
        }
        for (trial, (file, fields)) in chunk.iter().zip(found) {
            out.selected.push(SelectedFile {
                stimulus_id: trial.stimulus_id.clone(),
                file,
                fields,
            });
        }
    }
    out
}

/// The trials of a phase in design order: sets in order, each repeated `repeat` times.
pub fn phase_trials(protocol: &Protocol, phase: &Phase) -> Vec<TrialSpec> {
    let one_pass: Vec<TrialSpec> = phase
        .sets
        .iter()
        .filter_map(|id| protocol.stimulus_set(id))
        .flat_map(|set| set_trials(protocol, set))
        .collect();
    let mut trials = Vec::with_capacity(one_pass.len() * phase.repeat);
    for repeat in 0..phase.repeat {
        trials.extend(one_pass.iter().cloned().map(|mut t| {
            if let Some(pair) = &mut t.pair {
                pair.repeat = repeat;
            }
            t
        }));
    }
    trials
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ravdess() -> Protocol {
        crate::load::parse_bytes(
            std::path::Path::new("ravdess-recognition.toml"),
            include_bytes!("../examples/ravdess-recognition.toml"),
        )
        .unwrap()
    }

    /// RAVDESS names, read back: codes, keep, a name field used twice (folder and file), two
    /// files per cell in path order, and the names passed over with their reasons.
    #[test]
    fn files_are_selected_by_their_names() {
        let protocol = ravdess();
        let set = protocol.stimulus_set("ravdess").unwrap();
        let mut files = vec![];
        for actor in ["01", "02"] {
            for emotion in ["01", "03", "04", "05", "06", "07", "08"] {
                for repetition in ["02", "01"] {
                    files.push(format!(
                        "Actor_{actor}/02-01-{emotion}-01-01-{repetition}-{actor}.mp4"
                    ));
                }
            }
        }
        files.push("Actor_01/02-01-02-01-01-01-01.mp4".into()); // calm: no code
        files.push("Actor_01/02-01-03-01-02-01-01.mp4".into()); // statement 02
        files.push("Actor_02/02-01-03-01-01-01-01.mp4".into()); // actor 01 in actor 02's folder
        files.push("README.txt".into());
        let selection = select_files(&protocol, set, "default", &files);
        assert_eq!(selection.selected.len(), 28);
        assert!(selection.short.is_empty() && selection.crowded.is_empty());
        let first = &selection.selected[0];
        assert_eq!(first.stimulus_id, "neutral_01_1");
        assert_eq!(
            first.file, "Actor_01/02-01-01-01-01-01-01.mp4",
            "repetition 01 first"
        );
        assert_eq!(first.fields["statement"], "kids");
        assert_eq!(first.fields["repetition"], "01");
        assert_eq!(
            selection.selected[1].file,
            "Actor_01/02-01-01-01-01-02-01.mp4"
        );
        let passed: Vec<&str> = selection
            .passed_over
            .iter()
            .map(|(f, _)| f.as_str())
            .collect();
        assert_eq!(
            passed,
            [
                "Actor_01/02-01-02-01-01-01-01.mp4",
                "Actor_01/02-01-03-01-02-01-01.mp4"
            ]
        );
        assert!(
            selection.passed_over[1]
                .1
                .contains("statement is `dogs`, not `kids`")
        );

        // One file short of a cell, and a third repetition crowding another.
        files.retain(|f| f != "Actor_02/02-01-05-01-01-02-02.mp4");
        files.push("Actor_01/02-01-04-01-01-03-01.mp4".into());
        let selection = select_files(&protocol, set, "default", &files);
        assert_eq!(
            selection.short,
            [(
                "emotion=angry, actor=02".to_owned(),
                vec!["angry_02_2".to_owned()],
                vec!["Actor_02/02-01-05-01-01-01-02.mp4".to_owned()]
            )]
        );
        assert_eq!(selection.crowded.len(), 1);
        assert_eq!(selection.crowded[0].0, "emotion=sad, actor=01");
        assert_eq!(selection.crowded[0].1.len(), 3);
        assert_eq!(selection.selected.len(), 28 - 2 - 1);
    }

    /// Before a folder binds them, a selected trial's file reads as its pattern with the
    /// trial's levels and the kept values written in.
    #[test]
    fn an_unbound_file_shows_its_pattern_with_what_is_known() {
        let protocol = ravdess();
        let set = protocol.stimulus_set("ravdess").unwrap();
        let trials = set_trials(&protocol, set);
        assert_eq!(trials.len(), 28);
        assert_eq!(trials[0].stimulus_id, "neutral_01_1");
        assert_eq!(trials[1].stimulus_id, "neutral_01_2");
        assert_eq!(
            trials[0].stimulus_file(&protocol, "default").unwrap(),
            "Actor_01/02-01-01-01-01-{repetition}-01.mp4"
        );
    }
}
