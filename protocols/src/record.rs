//! The results-CSV row: one per presented trial, long format, and its JSON sidecar.
//!
//! Conventions (DESIGN.md, after BIDS `_beh.tsv`/`_beh.json` and Psych-DS): UTF-8 without BOM,
//! comma-separated, snake_case columns in a fixed order, `n/a` for a missing value, every
//! design factor on every row, and a sidecar that describes each column.

use std::fmt::Display;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value, json};

use crate::model::{Protocol, QuestionKind};

/// The text written for a missing value.
pub const MISSING: &str = "n/a";

/// The participant id of pilot sessions (`study-app run --pilot`): reserved for them, and
/// left out of the study report.
pub const PILOT_PARTICIPANT_ID: &str = "pilot";

/// Whether the participant answered the trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrialStatus {
    /// All questions answered.
    Completed,
    /// Skipped by the experimenter (logged with a reason in the session file); no responses.
    Skipped,
}

/// One row of `…_trials.csv`. Field order is column order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialRecord {
    pub study_id: String,
    pub app_version: String,
    pub protocol_sha256: String,
    pub participant_id: String,
    pub session_id: String,
    /// The between-participants level (media), or `n/a`.
    pub condition: String,
    pub seed: u64,
    pub is_practice: bool,
    pub trial_index: usize,
    pub trial_number: usize,
    pub stimulus_set: String,
    /// `human` or `character`.
    pub stimulus_kind: String,
    pub stimulus_id: String,
    pub stim_file: String,
    pub stim_sha256: String,
    #[serde(with = "na")]
    pub character: Option<String>,
    #[serde(with = "na")]
    pub character_role: Option<String>,
    #[serde(with = "na")]
    pub method: Option<String>,
    #[serde(with = "na")]
    pub target_emotion: Option<String>,
    #[serde(with = "na")]
    pub response_emotion: Option<String>,
    /// 1 when the response equals the target emotion, 0 otherwise.
    #[serde(with = "na")]
    pub correct: Option<u8>,
    #[serde(with = "na")]
    pub rating_intensity: Option<i64>,
    #[serde(with = "na")]
    pub rating_appeal: Option<i64>,
    #[serde(with = "na")]
    pub rt_choice_s: Option<f64>,
    #[serde(with = "na")]
    pub rt_intensity_s: Option<f64>,
    #[serde(with = "na")]
    pub rt_appeal_s: Option<f64>,
    #[serde(with = "na")]
    pub stim_onset_s: Option<f64>,
    pub frames_expected: u32,
    #[serde(with = "na")]
    pub frames_presented: Option<u32>,
    /// RFC 3339 UTC time the trial started, e.g. `2026-12-14T09:30:00.123Z`.
    pub trial_start_utc: String,
    pub status: TrialStatus,
}

/// The column names, in order.
pub const COLUMNS: &[&str] = &[
    "study_id",
    "app_version",
    "protocol_sha256",
    "participant_id",
    "session_id",
    "condition",
    "seed",
    "is_practice",
    "trial_index",
    "trial_number",
    "stimulus_set",
    "stimulus_kind",
    "stimulus_id",
    "stim_file",
    "stim_sha256",
    "character",
    "character_role",
    "method",
    "target_emotion",
    "response_emotion",
    "correct",
    "rating_intensity",
    "rating_appeal",
    "rt_choice_s",
    "rt_intensity_s",
    "rt_appeal_s",
    "stim_onset_s",
    "frames_expected",
    "frames_presented",
    "trial_start_utc",
    "status",
];

/// The CSV header line, without a line terminator.
pub fn csv_header() -> String {
    COLUMNS.join(",")
}

impl TrialRecord {
    /// The row as one CSV line (quoted where needed), without a line terminator.
    pub fn to_csv_line(&self) -> Result<String, csv::Error> {
        let mut writer = csv::WriterBuilder::new()
            .has_headers(false)
            .terminator(csv::Terminator::Any(b'\n'))
            .from_writer(Vec::new());
        writer.serialize(self)?;
        let bytes = writer.into_inner().map_err(|e| e.into_error())?;
        let mut line = String::from_utf8_lossy(&bytes).into_owned();
        if line.ends_with('\n') {
            line.pop();
        }
        Ok(line)
    }
}

/// `Option<T>` as `n/a` when missing; reads `n/a` or an empty field as missing.
mod na {
    use super::*;
    use serde::{Deserializer, Serializer, de::Error};

    pub fn serialize<T: Display, S: Serializer>(
        value: &Option<T>,
        s: S,
    ) -> Result<S::Ok, S::Error> {
        match value {
            Some(v) => s.collect_str(v),
            None => s.serialize_str(MISSING),
        }
    }

    pub fn deserialize<'de, T, D>(d: D) -> Result<Option<T>, D::Error>
    where
        T: FromStr,
        T::Err: Display,
        D: Deserializer<'de>,
    {
        let text = String::deserialize(d)?;
        let text = text.trim();
        if text.is_empty() || text == MISSING {
            return Ok(None);
        }
        text.parse()
            .map(Some)
            .map_err(|e| D::Error::custom(format!("`{text}`: {e}")))
    }
}

/// The JSON sidecar (`…_trials.json`) describing every column, with the levels the protocol
/// declares. Shaped like a BIDS `_beh.json`: one entry per column with `Description`, and
/// `Levels` or `Units` where they apply.
pub fn sidecar(protocol: &Protocol) -> Value {
    let factor_levels = |name: &str| -> Option<Value> {
        let factor = protocol.factor(name)?;
        Some(Value::Object(
            factor
                .levels
                .iter()
                .map(|l| (l.name.clone(), Value::String(l.label.clone())))
                .collect(),
        ))
    };
    let mut columns = Map::new();
    let mut put = |name: &str, description: String, extra: Option<(&str, Value)>| {
        let mut entry = Map::new();
        entry.insert("Description".into(), Value::String(description));
        if let Some((key, value)) = extra {
            entry.insert(key.into(), value);
        }
        columns.insert(name.into(), Value::Object(entry));
    };
    let seconds = |v: &str| Some(("Units", json!(v)));
    put(
        "study_id",
        "Study identifier from the protocol file.".into(),
        None,
    );
    put(
        "app_version",
        "Version of the Mien study app that recorded the row.".into(),
        None,
    );
    put(
        "protocol_sha256",
        "SHA-256 of the protocol file the session ran.".into(),
        None,
    );
    put(
        "participant_id",
        "Participant identifier (letters, digits, - and _).".into(),
        None,
    );
    put(
        "session_id",
        "Session identifier within the participant.".into(),
        None,
    );
    let condition_levels = protocol.between.as_ref().map(|b| {
        (
            "Levels",
            Value::Object(
                b.levels
                    .iter()
                    .map(|l| (l.name.clone(), Value::String(l.label.clone())))
                    .collect(),
            ),
        )
    });
    let condition_name = protocol
        .between
        .as_ref()
        .map_or("none".to_owned(), |b| b.name.clone());
    put(
        "condition",
        format!(
            "Between-participants condition (`{condition_name}`), assigned by the protocol's scheme."
        ),
        condition_levels,
    );
    put(
        "seed",
        "Study seed from which this participant's order was derived.".into(),
        None,
    );
    put(
        "is_practice",
        "true for practice trials, which analyses exclude.".into(),
        Some(("Levels", json!({"true": "practice", "false": "main"}))),
    );
    put(
        "trial_index",
        "Position in the session, counting practice trials, from 0.".into(),
        None,
    );
    put(
        "trial_number",
        "Position within the phase (practice or main), from 1.".into(),
        None,
    );
    put(
        "stimulus_set",
        "Stimulus set of the protocol the trial came from.".into(),
        None,
    );
    put(
        "stimulus_kind",
        "What the stimulus shows.".into(),
        Some((
            "Levels",
            json!({"human": "the human performance", "character": "a character driven by a capture method"}),
        )),
    );
    put(
        "stimulus_id",
        "Stimulus identifier (stimuli manifest key).".into(),
        None,
    );
    put(
        "stim_file",
        "Stimulus file, relative to the stimulus folder.".into(),
        None,
    );
    put(
        "stim_sha256",
        "SHA-256 of the stimulus file as presented.".into(),
        None,
    );
    put(
        "character",
        "Character shown; n/a for human stimuli.".into(),
        factor_levels("character").map(|v| ("Levels", v)),
    );
    let roles = json!({"primary": "the character the capture methods target", "secondary": "driven through the multi-character adaptation"});
    put(
        "character_role",
        "Role of the character in the design; n/a for human stimuli.".into(),
        Some(("Levels", roles)),
    );
    put(
        "method",
        "Capture method that drove the character; n/a for human stimuli.".into(),
        factor_levels("method").map(|v| ("Levels", v)),
    );
    put(
        "target_emotion",
        "Emotion the performer expressed (the intended expression).".into(),
        factor_levels("emotion").map(|v| ("Levels", v)),
    );
    let response_levels = protocol.questions.iter().find_map(|q| match &q.kind {
        QuestionKind::Choice { options, .. } if q.column == "response_emotion" => {
            Some(Value::Object(
                options
                    .iter()
                    .map(|o| (o.name.clone(), Value::String(o.label.clone())))
                    .collect(),
            ))
        }
        _ => None,
    });
    put(
        "response_emotion",
        "Expression the participant chose.".into(),
        response_levels.map(|v| ("Levels", v)),
    );
    put(
        "correct",
        "1 if response_emotion equals target_emotion, else 0.".into(),
        Some(("Levels", json!({"0": "incorrect", "1": "correct"}))),
    );
    for q in &protocol.questions {
        if let QuestionKind::Scale {
            min,
            max,
            min_label,
            max_label,
        } = &q.kind
        {
            put(
                &q.column,
                format!("{} ({min} = {min_label}, {max} = {max_label}).", q.prompt),
                Some(("Units", json!("rating"))),
            );
        }
    }
    put(
        "rt_choice_s",
        "Time from stimulus onset to the last expression choice.".into(),
        seconds("s"),
    );
    put(
        "rt_intensity_s",
        "Time from stimulus onset to the last intensity rating.".into(),
        seconds("s"),
    );
    put(
        "rt_appeal_s",
        "Time from stimulus onset to the last appeal rating.".into(),
        seconds("s"),
    );
    put(
        "stim_onset_s",
        "Stimulus onset on the session's monotonic clock.".into(),
        seconds("s"),
    );
    put(
        "frames_expected",
        "Frames the stimulus should show (1 for an image).".into(),
        None,
    );
    put(
        "frames_presented",
        "Frames actually presented.".into(),
        None,
    );
    put(
        "trial_start_utc",
        "Wall-clock start of the trial, RFC 3339 UTC.".into(),
        None,
    );
    put(
        "status",
        "Whether the trial was answered.".into(),
        Some((
            "Levels",
            json!({"completed": "all questions answered", "skipped": "skipped by the experimenter; no responses"}),
        )),
    );
    Value::Object(columns)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn example() -> TrialRecord {
        TrialRecord {
            study_id: "miencap".into(),
            app_version: "0.1.0".into(),
            protocol_sha256: "ab".repeat(32),
            participant_id: "P01".into(),
            session_id: "1".into(),
            condition: "video".into(),
            seed: 7,
            is_practice: false,
            trial_index: 3,
            trial_number: 2,
            stimulus_set: "human".into(),
            stimulus_kind: "human".into(),
            stimulus_id: "human_anger".into(),
            stim_file: "clips/human_anger.mp4".into(),
            stim_sha256: "cd".repeat(32),
            character: None,
            character_role: None,
            method: None,
            target_emotion: Some("anger".into()),
            response_emotion: Some("disgust".into()),
            correct: Some(0),
            rating_intensity: Some(5),
            rating_appeal: Some(3),
            rt_choice_s: Some(1.25),
            rt_intensity_s: Some(2.5),
            rt_appeal_s: Some(3.75),
            stim_onset_s: Some(12.0),
            frames_expected: 84,
            frames_presented: Some(84),
            trial_start_utc: "2026-12-14T09:30:00.123Z".into(),
            status: TrialStatus::Completed,
        }
    }

    #[test]
    fn header_lists_the_design_columns_in_order() {
        let design = [
            "study_id",
            "app_version",
            "protocol_sha256",
            "participant_id",
            "session_id",
            "condition",
            "seed",
            "is_practice",
            "trial_index",
            "trial_number",
            "stimulus_id",
            "stim_file",
            "stim_sha256",
            "character",
            "character_role",
            "method",
            "target_emotion",
            "response_emotion",
            "correct",
            "rating_intensity",
            "rating_appeal",
            "rt_choice_s",
            "rt_intensity_s",
            "rt_appeal_s",
            "stim_onset_s",
            "frames_expected",
            "frames_presented",
            "trial_start_utc",
            "status",
        ];
        for column in design {
            assert!(COLUMNS.contains(&column), "{column} missing");
        }
        // The serialized header (from the struct's fields) is exactly COLUMNS.
        let mut writer = csv::Writer::from_writer(Vec::new());
        writer.serialize(example()).unwrap();
        let text = String::from_utf8(writer.into_inner().unwrap()).unwrap();
        assert_eq!(text.lines().next().unwrap(), csv_header());
    }

    #[test]
    fn rows_round_trip_and_write_na_for_missing() {
        let line = example().to_csv_line().unwrap();
        assert!(line.contains(",n/a,n/a,n/a,anger,disgust,0,5,3,"), "{line}");
        let text = format!("{}\n{line}\n", csv_header());
        let mut reader = csv::Reader::from_reader(text.as_bytes());
        let back: TrialRecord = reader.deserialize().next().unwrap().unwrap();
        assert_eq!(back, example());
    }

    #[test]
    fn sidecar_describes_every_column() {
        let protocol = crate::miencap().unwrap();
        let sidecar = sidecar(&protocol);
        for column in COLUMNS {
            assert!(sidecar[*column]["Description"].is_string(), "{column}");
        }
        assert_eq!(sidecar["response_emotion"]["Levels"]["other"], "Other");
        assert_eq!(sidecar["condition"]["Levels"]["video"], "Video");
        assert_eq!(sidecar.as_object().unwrap().len(), COLUMNS.len());
    }
}
