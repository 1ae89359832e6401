//! A session's questionnaire answers on disk: one row per questionnaire in the session's
//! questionnaire CSV (with its sidecar), and the study's `participants.tsv` rebuilt from every
//! session's answers.

use std::fs::OpenOptions;
use std::io::Write;
use std::path::{Path, PathBuf};

use protocols::Protocol;

use super::{SessionPaths, StorageError, Store, io, replace_file, sync_dir};

/// The fixed columns of a questionnaire CSV, before one column per field of every
/// questionnaire of the protocol.
const QUESTIONNAIRE_COLUMNS: [&str; 4] = [
    "participant_id",
    "session_id",
    "questionnaire",
    "completed_utc",
];

/// The header of a protocol's questionnaire CSV.
pub fn questionnaire_header(protocol: &Protocol) -> Vec<String> {
    QUESTIONNAIRE_COLUMNS
        .iter()
        .map(|c| (*c).to_owned())
        .chain(
            protocol
                .questionnaires
                .iter()
                .flat_map(|q| q.fields.iter().map(|f| f.id.clone())),
        )
        .collect()
}

/// The sidecar of the questionnaire CSV and of `participants.tsv` (BIDS style): per field
/// column, its prompt, and its levels, range or length.
pub fn questionnaire_sidecar(protocol: &Protocol) -> serde_json::Value {
    use protocols::questionnaire::FieldKind;
    let mut columns = serde_json::Map::new();
    for q in &protocol.questionnaires {
        for f in &q.fields {
            let mut entry = serde_json::Map::new();
            entry.insert("Description".into(), f.prompt.clone().into());
            entry.insert("Questionnaire".into(), q.id.clone().into());
            entry.insert("Required".into(), f.required.into());
            match &f.kind {
                FieldKind::Number { min, max, integer } => {
                    entry.insert("Minimum".into(), (*min).into());
                    entry.insert("Maximum".into(), (*max).into());
                    entry.insert("Integer".into(), (*integer).into());
                }
                FieldKind::Choice { options } | FieldKind::Multiple { options } => {
                    let levels: serde_json::Map<String, serde_json::Value> = options
                        .iter()
                        .map(|o| (o.name.clone(), o.label.clone().into()))
                        .collect();
                    entry.insert("Levels".into(), levels.into());
                    if matches!(f.kind, FieldKind::Multiple { .. }) {
                        entry.insert(
                            "Delimiter".into(),
                            protocols::questionnaire::MULTIPLE_SEPARATOR
                                .to_string()
                                .into(),
                        );
                    }
                }
                FieldKind::Text { max_chars } => {
                    entry.insert("MaxCharacters".into(), (*max_chars).into());
                }
            }
            columns.insert(f.id.clone(), entry.into());
        }
    }
    columns.into()
}

/// The questionnaires answered in a session, from its questionnaire CSV (none if absent).
pub fn answered_questionnaires(paths: &SessionPaths) -> Result<Vec<String>, StorageError> {
    if !paths.questionnaire.exists() {
        return Ok(Vec::new());
    }
    let mut reader =
        csv::Reader::from_path(&paths.questionnaire).map_err(|e| StorageError::Io {
            path: paths.questionnaire.clone(),
            message: e.to_string(),
        })?;
    let mut ids = Vec::new();
    for (i, row) in reader.records().enumerate() {
        let row = row.map_err(|e| StorageError::Corrupt {
            path: paths.questionnaire.clone(),
            line: i + 2,
            message: e.to_string(),
        })?;
        ids.push(row.get(2).unwrap_or_default().to_owned());
    }
    Ok(ids)
}

/// The table of online sessions `study-app export` writes beside the participants.
pub const ONLINE_SESSIONS: &str = "online_sessions.tsv";

/// Rewrites `<study results>/participants.tsv` (BIDS: `participant_id` as `sub-<id>`, one
/// row per participant, one column per questionnaire field; a field answered in several
/// sessions shows its latest session's answer) and `participants.json`, from every session's
/// questionnaire CSV (withdrawn participants' are not read). Written whole under a temporary
/// name and renamed; the sessions' own files are the data, this is their summary. Where
/// [`ONLINE_SESSIONS`] lists online sessions, a last column `online` says 1 or 0.
pub fn write_participants_tsv(
    study_results: &Path,
    protocol: &Protocol,
) -> Result<PathBuf, StorageError> {
    let fields: Vec<String> = questionnaire_header(protocol)
        .into_iter()
        .skip(QUESTIONNAIRE_COLUMNS.len())
        .collect();
    let mut files = Vec::new();
    if study_results.is_dir() {
        for entry in std::fs::read_dir(study_results).map_err(io(study_results))? {
            let dir = entry.map_err(io(study_results))?.path();
            let is_participant = dir
                .file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("sub-"));
            if !dir.is_dir() || !is_participant {
                continue;
            }
            for file in std::fs::read_dir(&dir).map_err(io(&dir))? {
                let file = file.map_err(io(&dir))?.path();
                if file
                    .file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.ends_with("_questionnaire.csv"))
                {
                    files.push(file);
                }
            }
        }
    }
    // Sessions in name order, so a later session's answer wins.
    files.sort();
    let mut rows: std::collections::BTreeMap<String, Vec<String>> = Default::default();
    for file in &files {
        let mut reader = csv::Reader::from_path(file).map_err(|e| StorageError::Io {
            path: file.clone(),
            message: e.to_string(),
        })?;
        let header: Vec<String> = reader
            .headers()
            .map_err(|e| StorageError::Corrupt {
                path: file.clone(),
                line: 1,
                message: e.to_string(),
            })?
            .iter()
            .map(str::to_owned)
            .collect();
        for (i, record) in reader.records().enumerate() {
            let record = record.map_err(|e| StorageError::Corrupt {
                path: file.clone(),
                line: i + 2,
                message: e.to_string(),
            })?;
            let participant = record.get(0).unwrap_or_default().to_owned();
            let row = rows
                .entry(participant)
                .or_insert_with(|| vec![protocols::record::MISSING.to_owned(); fields.len()]);
            for (value, column) in record.iter().zip(&header) {
                if let Some(k) = fields.iter().position(|f| f == column)
                    && value != protocols::record::MISSING
                {
                    row[k] = value.to_owned();
                }
            }
        }
    }
    std::fs::create_dir_all(study_results).map_err(io(study_results))?;
    // Where `study-app export` wrote online sessions, a column says who took part online.
    let online: Option<std::collections::BTreeSet<String>> =
        std::fs::read_to_string(study_results.join(ONLINE_SESSIONS))
            .ok()
            .map(|text| {
                text.lines()
                    .skip(1)
                    .filter_map(|l| l.split('\t').next().map(str::to_owned))
                    .collect()
            });
    let tsv = study_results.join("participants.tsv");
    let mut text = std::iter::once("participant_id".to_owned())
        .chain(fields.iter().cloned())
        .chain(online.as_ref().map(|_| "online".to_owned()))
        .collect::<Vec<_>>()
        .join("\t");
    text.push('\n');
    for (participant, values) in &rows {
        text.push_str(&format!("sub-{participant}"));
        for value in values {
            text.push('\t');
            text.push_str(&value.replace(['\t', '\n', '\r'], " "));
        }
        if let Some(online) = &online {
            text.push_str(if online.contains(participant) {
                "\t1"
            } else {
                "\t0"
            });
        }
        text.push('\n');
    }
    replace_file(&tsv, text.as_bytes())?;
    let mut sidecar = questionnaire_sidecar(protocol);
    if let Some(map) = sidecar.as_object_mut() {
        map.insert(
            "participant_id".into(),
            serde_json::json!({"Description": "The participant's id, as sub-<id>"}),
        );
        if online.is_some() {
            map.insert(
                "online".into(),
                serde_json::json!({"Description": "1: the session ran in the participant's browser (study-app serve); 0: in the lab"}),
            );
        }
    }
    replace_file(
        &study_results.join("participants.json"),
        serde_json::to_string_pretty(&sidecar)
            .unwrap_or_default()
            .as_bytes(),
    )?;
    Ok(tsv)
}

impl Store {
    /// The questionnaires answered in this session so far.
    pub fn answered_questionnaires(&self) -> Result<Vec<String>, StorageError> {
        answered_questionnaires(&self.paths)
    }

    /// Appends one questionnaire's checked answers as a row of the session's questionnaire
    /// CSV (created with its header and sidecar on the first), fsynced, then refreshes the
    /// study's `participants.tsv`. A questionnaire is recorded once per session.
    pub fn record_questionnaire(
        &mut self,
        protocol: &Protocol,
        questionnaire: &protocols::questionnaire::Questionnaire,
        answers: &[Option<protocols::questionnaire::Answer>],
        completed_utc: &str,
    ) -> Result<(), StorageError> {
        let path = self.paths.questionnaire.clone();
        if self.answered_questionnaires()?.contains(&questionnaire.id) {
            return Err(StorageError::Io {
                path,
                message: format!(
                    "questionnaire `{}` is recorded already; answers are never overwritten",
                    questionnaire.id
                ),
            });
        }
        let header = questionnaire_header(protocol);
        let mut row = vec![protocols::record::MISSING.to_owned(); header.len()];
        row[0] = self.session.participant_id.clone();
        row[1] = self.session.session_id.clone();
        row[2] = questionnaire.id.clone();
        row[3] = completed_utc.to_owned();
        for (field, answer) in questionnaire.fields.iter().zip(answers) {
            if let (Some(k), Some(answer)) = (header.iter().position(|h| h == &field.id), answer) {
                row[k] = answer.to_cell();
            }
        }
        let line = |cells: &[String]| -> Result<String, StorageError> {
            let mut writer = csv::WriterBuilder::new()
                .terminator(csv::Terminator::Any(b'\n'))
                .from_writer(Vec::new());
            writer.write_record(cells).map_err(|e| StorageError::Io {
                path: path.clone(),
                message: e.to_string(),
            })?;
            writer
                .into_inner()
                .map(|bytes| String::from_utf8_lossy(&bytes).into_owned())
                .map_err(|e| StorageError::Io {
                    path: path.clone(),
                    message: e.to_string(),
                })
        };
        if !path.exists() {
            // The sidecar, then the header atomically: a file that exists has a whole header.
            replace_file(
                &self.paths.questionnaire_sidecar,
                serde_json::to_string_pretty(&questionnaire_sidecar(protocol))
                    .unwrap_or_default()
                    .as_bytes(),
            )?;
            replace_file(&path, line(&header)?.as_bytes())?;
            sync_dir(&self.paths.dir)?;
        }
        let mut file = OpenOptions::new()
            .append(true)
            .open(&path)
            .map_err(io(&path))?;
        file.write_all(line(&row)?.as_bytes())
            .and_then(|()| file.sync_data())
            .map_err(io(&path))?;
        let study_results = self
            .paths
            .dir
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default();
        write_participants_tsv(&study_results, protocol)?;
        Ok(())
    }
}
