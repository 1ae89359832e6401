//! The results-CSV row: one per presented trial, long format, and its JSON sidecar.
//!
//! Conventions (DESIGN.md, after BIDS `_beh.tsv`/`_beh.json` and Psych-DS): UTF-8 without BOM,
//! comma-separated, snake_case columns in a fixed order, `n/a` for a missing value, every
//! design factor on every row, and a sidecar that describes each column.
//!
//! The columns follow the protocol ([`RecordLayout`]): Mien's metadata, the between factor's
//! column (when there is one), one column per within factor (and `<column>_role` for a factor
//! with roles), then per question its answer (and, for a choice with `correct_factor`, its 1/0
//! correctness), the questions' response times, and the presentation metadata. A factor that
//! some choice is scored against is written last among the factors, next to the answers.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::columns::{HEAD, PAIR, PAIR_TIMING, TAIL, TRIAL, role_column};
use crate::model::{Protocol, Question, QuestionKind};
use crate::pairs::TIE;

mod sidecar;
mod withdrawals;
pub use sidecar::sidecar;
pub use withdrawals::{
    WITHDRAWALS_HEADER, WITHDRAWALS_LOG, WITHDRAWN_FOLDER, Withdrawal, parse_withdrawals,
};

/// The text written for a missing value.
pub const MISSING: &str = "n/a";

/// The participant id of pilot sessions (`study-app run --pilot`): reserved for them, and
/// left out of the study report.
pub const PILOT_PARTICIPANT_ID: &str = "pilot";

/// Whether the participant answered the trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrialStatus {
    /// Every required question answered.
    Completed,
    /// Skipped by the experimenter (logged with a reason in the session file); no responses.
    Skipped,
    /// The response window (`[timeline] timeout_ms`) closed first; what was answered is kept.
    TimedOut,
}

impl TrialStatus {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Completed => "completed",
            Self::Skipped => "skipped",
            Self::TimedOut => "timed_out",
        }
    }
}

/// An answer to one question.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ResponseValue {
    /// A choice: the option's name.
    Option(String),
    /// A scale: the point chosen.
    Point(i64),
    /// A slider: the position, in the slider's units.
    Position(f64),
}

impl std::fmt::Display for ResponseValue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Option(name) => f.write_str(name),
            Self::Point(point) => write!(f, "{point}"),
            Self::Position(position) => write!(f, "{position}"),
        }
    }
}

/// An answer and when it was given, in seconds from the stimulus onset (the last change, if
/// the participant changed it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Response {
    pub value: ResponseValue,
    pub rt_s: f64,
}

/// One row of `…_trials.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialRecord {
    pub study_id: String,
    pub app_version: String,
    pub protocol_sha256: String,
    pub participant_id: String,
    pub session_id: String,
    /// The participant's level of the between factor; `None` when the protocol has none.
    pub condition: Option<String>,
    pub seed: u64,
    pub is_practice: bool,
    pub trial_index: usize,
    pub trial_number: usize,
    pub stimulus_set: String,
    /// The stimulus set's kind (`human` or `character`).
    pub stimulus_kind: String,
    pub stimulus_id: String,
    pub stim_file: String,
    pub stim_sha256: String,
    /// Factor name → level, for the factors the trial's set crosses or fixes.
    pub levels: BTreeMap<String, String>,
    /// One entry per question of the protocol, in its order; `None` when unanswered.
    pub responses: Vec<Option<Response>>,
    pub stim_onset_s: Option<f64>,
    pub frames_expected: u32,
    pub frames_presented: Option<u32>,
    /// RFC 3339 UTC time the trial started, e.g. `2026-12-14T09:30:00.123Z`.
    pub trial_start_utc: String,
    pub status: TrialStatus,
    /// A paired trial's members, as presented; `None` on a single-stimulus trial.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pair: Option<PairRecord>,
}

/// A paired trial's members in their places (`a`: left; `b`: right).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairRecord {
    /// How the pair was shown (`side_by_side`).
    pub layout: String,
    pub a: MemberRecord,
    pub b: MemberRecord,
    /// How much later `b`'s first frame was presented than `a`'s, in ms.
    pub onset_difference_ms: Option<f64>,
}

/// One member of a recorded pair.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct MemberRecord {
    pub stimulus_id: String,
    pub stim_file: String,
    pub stim_sha256: String,
    /// Its level of the compared factor (`n/a` for a stimulus against itself).
    pub level: String,
}

impl PairRecord {
    /// The member in place `place` (`a` or `b`).
    pub fn member(&self, place: &str) -> Option<&MemberRecord> {
        match place {
            "a" => Some(&self.a),
            "b" => Some(&self.b),
            _ => None,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Column {
    Metadata(&'static str),
    Between,
    /// Index into the protocol's factors.
    Factor(usize),
    Role(usize),
    /// Index into the protocol's questions.
    Answer(usize),
    Correct(usize),
    ResponseTime(usize),
    /// One of [`PAIR`]'s member columns.
    Pair(&'static str),
    /// The chosen member's level of a preference question.
    PreferredLevel(usize),
    PairTiming,
}

/// The results columns of one protocol, and the conversion of records to and from rows.
#[derive(Debug, Clone)]
pub struct RecordLayout {
    pub(crate) names: Vec<String>,
    pub(crate) columns: Vec<Column>,
    protocol: Protocol,
}

impl RecordLayout {
    pub fn new(protocol: &Protocol) -> Self {
        let mut columns: Vec<Column> = HEAD.iter().map(|c| Column::Metadata(c)).collect();
        if protocol.between.is_some() {
            columns.push(Column::Between);
        }
        columns.extend(TRIAL.iter().map(|c| Column::Metadata(c)));
        let paired = protocol.stimulus_sets.iter().any(|s| s.pairs.is_some());
        if paired {
            columns.extend(PAIR.iter().map(|c| Column::Pair(c)));
        }
        let scored = |name: &str| {
            protocol
                .questions
                .iter()
                .any(|q| q.correct_factor() == Some(name))
        };
        let (unscored, scored): (Vec<usize>, Vec<usize>) =
            (0..protocol.factors.len()).partition(|&i| !scored(&protocol.factors[i].name));
        for i in unscored.into_iter().chain(scored) {
            columns.push(Column::Factor(i));
            if protocol.factors[i].roles.is_some() {
                columns.push(Column::Role(i));
            }
        }
        for (i, q) in protocol.questions.iter().enumerate() {
            columns.push(Column::Answer(i));
            if matches!(
                q.kind,
                QuestionKind::Choice {
                    correct_column: Some(_),
                    ..
                }
            ) {
                columns.push(Column::Correct(i));
            }
            if q.preference.is_some() {
                columns.push(Column::PreferredLevel(i));
            }
        }
        columns.extend((0..protocol.questions.len()).map(Column::ResponseTime));
        for c in TAIL {
            columns.push(Column::Metadata(c));
            if paired && *c == "frames_presented" {
                columns.push(Column::PairTiming);
            }
        }
        let names = columns
            .iter()
            .map(|c| match c {
                Column::Metadata(name) => (*name).to_owned(),
                Column::Between => protocol
                    .between
                    .as_ref()
                    .map_or_else(String::new, |b| b.column.clone()),
                Column::Factor(i) => protocol.factors[*i].column.clone(),
                Column::Role(i) => role_column(&protocol.factors[*i].column),
                Column::Answer(i) => protocol.questions[*i].column.clone(),
                Column::Correct(i) => match &protocol.questions[*i].kind {
                    QuestionKind::Choice {
                        correct_column: Some(c),
                        ..
                    } => c.clone(),
                    _ => String::new(),
                },
                Column::ResponseTime(i) => protocol.questions[*i].rt_column.clone(),
                Column::Pair(name) => (*name).to_owned(),
                Column::PreferredLevel(i) => protocol.questions[*i]
                    .preference
                    .as_ref()
                    .map_or_else(String::new, |p| p.level_column.clone()),
                Column::PairTiming => PAIR_TIMING.to_owned(),
            })
            .collect();
        Self {
            names,
            columns,
            protocol: protocol.clone(),
        }
    }

    /// The column names, in order.
    pub fn columns(&self) -> &[String] {
        &self.names
    }

    /// The CSV header line, without a line terminator.
    pub fn csv_header(&self) -> String {
        self.names.join(",")
    }

    /// 1 when a choice's answer equals the trial's level of the scored factor, 0 when not;
    /// `None` when unanswered or when the trial has no level of that factor.
    pub fn correct(&self, question: usize, record: &TrialRecord) -> Option<u8> {
        let factor = self.protocol.questions.get(question)?.correct_factor()?;
        let target = record.levels.get(factor)?;
        match record.responses.get(question)?.as_ref()?.value {
            ResponseValue::Option(ref answer) => Some(u8::from(answer == target)),
            _ => None,
        }
    }

    /// The row's fields as text, in column order.
    pub fn fields(&self, record: &TrialRecord) -> Vec<String> {
        let missing = || MISSING.to_owned();
        let opt = |v: Option<String>| v.unwrap_or_else(missing);
        self.columns
            .iter()
            .map(|column| match column {
                Column::Metadata(name) => match *name {
                    "study_id" => record.study_id.clone(),
                    "app_version" => record.app_version.clone(),
                    "protocol_sha256" => record.protocol_sha256.clone(),
                    "participant_id" => record.participant_id.clone(),
                    "session_id" => record.session_id.clone(),
                    "seed" => record.seed.to_string(),
                    "is_practice" => record.is_practice.to_string(),
                    "trial_index" => record.trial_index.to_string(),
                    "trial_number" => record.trial_number.to_string(),
                    "stimulus_set" => record.stimulus_set.clone(),
                    "stimulus_kind" => record.stimulus_kind.clone(),
                    "stimulus_id" => record.stimulus_id.clone(),
                    "stim_file" => record.stim_file.clone(),
                    "stim_sha256" => record.stim_sha256.clone(),
                    "stim_onset_s" => opt(record.stim_onset_s.map(|v| v.to_string())),
                    "frames_expected" => record.frames_expected.to_string(),
                    "frames_presented" => opt(record.frames_presented.map(|v| v.to_string())),
                    "trial_start_utc" => record.trial_start_utc.clone(),
                    _ => record.status.as_str().to_owned(),
                },
                Column::Between => opt(record.condition.clone()),
                Column::Factor(i) => {
                    opt(record.levels.get(&self.protocol.factors[*i].name).cloned())
                }
                Column::Role(i) => {
                    let factor = &self.protocol.factors[*i];
                    opt(record
                        .levels
                        .get(&factor.name)
                        .and_then(|level| factor.role_of(level))
                        .map(|r| r.as_str().to_owned()))
                }
                Column::Answer(i) => opt(response(record, *i).map(|r| r.value.to_string())),
                Column::Correct(i) => opt(self.correct(*i, record).map(|c| c.to_string())),
                Column::ResponseTime(i) => opt(response(record, *i).map(|r| r.rt_s.to_string())),
                Column::Pair(name) => opt(record.pair.as_ref().map(|p| pair_field(p, name))),
                Column::PreferredLevel(i) => opt(self.preferred_level(*i, record)),
                Column::PairTiming => opt(record
                    .pair
                    .as_ref()
                    .and_then(|p| p.onset_difference_ms)
                    .map(|v| v.to_string())),
            })
            .collect()
    }

    /// The level of the member a preference question's answer chose, or `tie`.
    pub fn preferred_level(&self, question: usize, record: &TrialRecord) -> Option<String> {
        self.protocol.questions.get(question)?.preference.as_ref()?;
        let ResponseValue::Option(place) = &response(record, question)?.value else {
            return None;
        };
        if place == TIE {
            return Some(TIE.to_owned());
        }
        Some(record.pair.as_ref()?.member(place)?.level.clone())
    }

    /// The row's fields by column name.
    pub fn named_fields(&self, record: &TrialRecord) -> BTreeMap<String, String> {
        self.names
            .iter()
            .cloned()
            .zip(self.fields(record))
            .collect()
    }

    /// The row as one CSV line (quoted where needed), without a line terminator.
    pub fn to_csv_line(&self, record: &TrialRecord) -> Result<String, csv::Error> {
        let mut writer = csv::WriterBuilder::new()
            .has_headers(false)
            .terminator(csv::Terminator::Any(b'\n'))
            .from_writer(Vec::new());
        writer.write_record(self.fields(record))?;
        let bytes = writer.into_inner().map_err(|e| e.into_error())?;
        let mut line = String::from_utf8_lossy(&bytes).into_owned();
        if line.ends_with('\n') {
            line.pop();
        }
        Ok(line)
    }

    /// Reads one row written with this layout back into a record. The header must be this
    /// layout's; derived columns (roles, correctness) are recomputed, not read.
    pub fn parse(&self, row: &csv::StringRecord) -> Result<TrialRecord, String> {
        if row.len() != self.names.len() {
            return Err(format!(
                "{} fields where this protocol's rows have {}",
                row.len(),
                self.names.len()
            ));
        }
        let field = |i: usize| row.get(i).unwrap_or_default().trim();
        let present = |i: usize| Some(field(i)).filter(|t| !t.is_empty() && *t != MISSING);
        let number = |i: usize| -> Result<Option<f64>, String> {
            present(i)
                .map(|t| {
                    t.parse::<f64>()
                        .map_err(|e| format!("column `{}`: `{t}`: {e}", self.names[i]))
                })
                .transpose()
        };
        fn integer<T: std::str::FromStr>(name: &str, text: &str) -> Result<T, String>
        where
            T::Err: std::fmt::Display,
        {
            text.parse()
                .map_err(|e| format!("column `{name}`: `{text}`: {e}"))
        }
        let mut record = TrialRecord {
            study_id: String::new(),
            app_version: String::new(),
            protocol_sha256: String::new(),
            participant_id: String::new(),
            session_id: String::new(),
            condition: None,
            seed: 0,
            is_practice: false,
            trial_index: 0,
            trial_number: 0,
            stimulus_set: String::new(),
            stimulus_kind: String::new(),
            stimulus_id: String::new(),
            stim_file: String::new(),
            stim_sha256: String::new(),
            levels: BTreeMap::new(),
            responses: vec![None; self.protocol.questions.len()],
            stim_onset_s: None,
            frames_expected: 0,
            frames_presented: None,
            trial_start_utc: String::new(),
            status: TrialStatus::Completed,
            pair: None,
        };
        let mut pair_fields: BTreeMap<&str, String> = BTreeMap::new();
        let mut onset_difference_ms = None;
        let mut values: Vec<Option<ResponseValue>> = vec![None; self.protocol.questions.len()];
        let mut times: Vec<Option<f64>> = vec![None; self.protocol.questions.len()];
        for (i, column) in self.columns.iter().enumerate() {
            let text = field(i).to_owned();
            let name = self.names[i].as_str();
            match column {
                Column::Metadata(meta) => match *meta {
                    "study_id" => record.study_id = text,
                    "app_version" => record.app_version = text,
                    "protocol_sha256" => record.protocol_sha256 = text,
                    "participant_id" => record.participant_id = text,
                    "session_id" => record.session_id = text,
                    "seed" => record.seed = integer(name, &text)?,
                    "is_practice" => record.is_practice = integer(name, &text)?,
                    "trial_index" => record.trial_index = integer(name, &text)?,
                    "trial_number" => record.trial_number = integer(name, &text)?,
                    "stimulus_set" => record.stimulus_set = text,
                    "stimulus_kind" => record.stimulus_kind = text,
                    "stimulus_id" => record.stimulus_id = text,
                    "stim_file" => record.stim_file = text,
                    "stim_sha256" => record.stim_sha256 = text,
                    "stim_onset_s" => record.stim_onset_s = number(i)?,
                    "frames_expected" => record.frames_expected = integer(name, &text)?,
                    "frames_presented" => {
                        record.frames_presented =
                            present(i).map(|t| integer(name, t)).transpose()?
                    }
                    "trial_start_utc" => record.trial_start_utc = text,
                    _ => {
                        record.status = match text.as_str() {
                            "completed" => TrialStatus::Completed,
                            "skipped" => TrialStatus::Skipped,
                            "timed_out" => TrialStatus::TimedOut,
                            other => {
                                return Err(format!("column `{name}`: unknown status `{other}`"));
                            }
                        }
                    }
                },
                Column::Between => record.condition = present(i).map(str::to_owned),
                Column::Factor(f) => {
                    if let Some(level) = present(i) {
                        record
                            .levels
                            .insert(self.protocol.factors[*f].name.clone(), level.to_owned());
                    }
                }
                Column::Role(_) | Column::Correct(_) | Column::PreferredLevel(_) => {}
                Column::Pair(name) => {
                    pair_fields.insert(name, text);
                }
                Column::PairTiming => onset_difference_ms = number(i)?,
                Column::Answer(q) => {
                    values[*q] = present(i)
                        .map(|t| parse_value(&self.protocol.questions[*q], name, t))
                        .transpose()?;
                }
                Column::ResponseTime(q) => times[*q] = number(i)?,
            }
        }
        if !pair_fields.is_empty() {
            let mut take = |name: &str| pair_fields.remove(name).unwrap_or_default();
            let mut member = |place: &str| MemberRecord {
                stimulus_id: take(&format!("{place}_stimulus_id")),
                stim_file: take(&format!("{place}_stim_file")),
                stim_sha256: take(&format!("{place}_stim_sha256")),
                level: take(&format!("{place}_level")),
            };
            let (a, b) = (member("a"), member("b"));
            record.pair = Some(PairRecord {
                layout: take("pair_layout"),
                a,
                b,
                onset_difference_ms,
            });
        }
        for (q, (value, time)) in values.into_iter().zip(times).enumerate() {
            record.responses[q] = match (value, time) {
                (Some(value), Some(rt_s)) => Some(Response { value, rt_s }),
                (None, None) => None,
                _ => {
                    return Err(format!(
                        "question `{}` has an answer without a response time, or a time without an answer",
                        self.protocol.questions[q].id
                    ));
                }
            };
        }
        Ok(record)
    }
}

/// A results CSV as one map of column → value per row: how tools and tests that know only
/// the column names read any Mien trials file.
pub fn rows_by_column(text: &str) -> Result<Vec<BTreeMap<String, String>>, csv::Error> {
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    let header: Vec<String> = reader.headers()?.iter().map(str::to_owned).collect();
    reader
        .records()
        .map(|row| {
            Ok(header
                .iter()
                .cloned()
                .zip(row?.iter().map(str::to_owned))
                .collect())
        })
        .collect()
}

/// A [`PAIR`] column's value.
fn pair_field(pair: &PairRecord, name: &str) -> String {
    let (place, field) = match name.split_once('_') {
        Some((place @ ("a" | "b"), field)) => (place, field),
        _ => return pair.layout.clone(),
    };
    let Some(member) = pair.member(place) else {
        return String::new();
    };
    match field {
        "stimulus_id" => member.stimulus_id.clone(),
        "stim_file" => member.stim_file.clone(),
        "stim_sha256" => member.stim_sha256.clone(),
        _ => member.level.clone(),
    }
}

fn response(record: &TrialRecord, question: usize) -> Option<&Response> {
    record.responses.get(question).and_then(Option::as_ref)
}

fn parse_value(question: &Question, column: &str, text: &str) -> Result<ResponseValue, String> {
    match &question.kind {
        QuestionKind::Choice { .. } => Ok(ResponseValue::Option(text.to_owned())),
        QuestionKind::Scale { .. } => text
            .parse()
            .map(ResponseValue::Point)
            .map_err(|e| format!("column `{column}`: `{text}`: {e}")),
        QuestionKind::Slider { .. } => text
            .parse()
            .map(ResponseValue::Position)
            .map_err(|e| format!("column `{column}`: `{text}`: {e}")),
    }
}
