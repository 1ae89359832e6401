//! `study-app export`: the study database as the lab's results. Each web session is written
//! through the lab's own storage (`storage::open_with`, `Store::append`, …), so its
//! `sub-<id>/…_trials.csv`, sidecar, session file and questionnaire file are exactly what a
//! lab session of the protocol writes and `analysis report` reads them alike; beside them
//! `online_sessions.tsv` says which participants took part online, their session's state,
//! their study link's parameters and their browser (its last page load), `online_frames.tsv`
//! each clip frame the browser presented (presented, due and late ms from the onset) and
//! `online_events.tsv` what happened to the page during each trial (blur, hidden, …). An export again adds only what is new: a session exported
//! whole is left alone, one exported in part gets its later rows.

use std::path::{Path, PathBuf};

use protocols::Protocol;
use protocols::questionnaire::Answer;

use super::db::Database;
use crate::runner::store::SessionStore;
use crate::storage::{self, Consent, SessionFile};

/// What an export wrote.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Exported {
    /// Sessions written or brought up to date, and rows added.
    pub sessions: usize,
    pub rows: usize,
    /// Sessions with nothing to export (declined before the consent).
    pub empty: usize,
    /// Sessions whose trials are all stored but whose participant is still answering the
    /// last questionnaires: exported by a later export.
    pub waiting: usize,
    pub table: PathBuf,
}

/// Writes every session of `db` under `results/<study>/`.
pub fn export(db: &Database, protocol: &Protocol, results: &Path) -> Result<Exported, String> {
    let mut exported = Exported::default();
    let study_dir = results.join(&protocol.study.id);
    let mut table =
        String::from("participant_id\tonline\tstate\tcreated_utc\tslot\tlink\tenvironment\n");
    let mut frames =
        String::from("participant_id\ttrial_index\tframe\tpresented_ms\tdue_ms\tlate_ms\n");
    let mut happenings = String::from("participant_id\ttrial_index\tevent\tat_ms\n");
    for token in db.tokens().map_err(|e| e.to_string())? {
        let Some(row) = db.session(&token).map_err(|e| e.to_string())? else {
            continue;
        };
        let link = serde_json::to_string(&row.link).unwrap_or_default();
        // The browser of the session's last page load.
        let environment = db
            .environments(&token)
            .map_err(|e| e.to_string())?
            .pop()
            .map(|(_, json)| json)
            .unwrap_or_default();
        table.push_str(&format!(
            "{}\t1\t{}\t{}\t{}\t{}\t{}\n",
            row.participant_id,
            row.state.as_str(),
            row.created_utc,
            row.slot,
            link.replace('\t', " "),
            environment.replace('\t', " ")
        ));
        for log in db.trial_logs(&token).map_err(|e| e.to_string())? {
            for (frame, presented, due) in log.frames.iter().flat_map(|f| &f.log) {
                frames.push_str(&format!(
                    "{}\t{}\t{frame}\t{presented:.3}\t{due:.3}\t{:.3}\n",
                    row.participant_id,
                    log.index,
                    presented - due
                ));
            }
            for happening in &log.page_events {
                happenings.push_str(&format!(
                    "{}\t{}\t{}\t{:.3}\n",
                    row.participant_id,
                    log.index,
                    happening.kind.replace(['\t', '\n'], " "),
                    happening.at_ms
                ));
            }
        }
        let Some((given_utc, text_sha256)) = row.consent.clone() else {
            exported.empty += 1;
            continue;
        };
        let trials = db.trials(&token).map_err(|e| e.to_string())?;
        let questionnaires = db.questionnaires(&token).map_err(|e| e.to_string())?;
        let complete = trials.len() >= row.schedule.trials.len();
        // Every trial stored but still active: the participant is on the `after`
        // questionnaires, and a complete session is never reopened, so it waits for the next
        // export (a session that returns is exported as it is).
        if complete && row.state == super::db::SessionState::Active {
            exported.waiting += 1;
            continue;
        }
        // Exported whole already: left alone (a complete session is never reopened).
        if complete
            && storage::recorded_rows(results, &protocol.study.id, &row.participant_id, "1")
                .is_some_and(|n| n >= trials.len())
        {
            continue;
        }
        let file = SessionFile {
            study_id: protocol.study.id.clone(),
            protocol_sha256: protocol.sha256.clone(),
            app_version: crate::APP_VERSION.into(),
            participant_id: row.participant_id.clone(),
            session_id: "1".into(),
            created_utc: row.created_utc.clone(),
            condition_override: None,
            pilot: false,
            schedule: row.schedule.clone(),
            consent: Some(Consent {
                given_utc,
                text_sha256,
            }),
            display: None,
        };
        let mut store = storage::open_with(results, protocol, file, true)
            .map_err(|e| format!("participant {}: {e}", row.participant_id))?;
        let answered = store.answered_questionnaires().map_err(|e| e.to_string())?;
        for stored in &questionnaires {
            if answered.contains(&stored.id) {
                continue;
            }
            let Some(questionnaire) = protocol.questionnaires.iter().find(|q| q.id == stored.id)
            else {
                continue;
            };
            // The stored cells, as the lab's file writes each answer (`Answer::to_cell`).
            let answers: Vec<Option<Answer>> = stored
                .cells
                .iter()
                .map(|c| c.clone().map(Answer::Text))
                .collect();
            store
                .record_questionnaire(protocol, questionnaire, &answers, &stored.completed_utc)
                .map_err(|e| e.to_string())?;
        }
        for record in trials.iter().skip(store.recorded_trials()) {
            store.append(record).map_err(|e| e.to_string())?;
            exported.rows += 1;
        }
        exported.sessions += 1;
    }
    std::fs::create_dir_all(&study_dir).map_err(|e| format!("{}: {e}", study_dir.display()))?;
    let table_path = study_dir.join(storage::questionnaires::ONLINE_SESSIONS);
    std::fs::write(&table_path, table).map_err(|e| format!("{}: {e}", table_path.display()))?;
    for (name, text) in [
        ("online_frames.tsv", frames),
        ("online_events.tsv", happenings),
    ] {
        let path = study_dir.join(name);
        std::fs::write(&path, text).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    if !protocol.questionnaires.is_empty() {
        storage::questionnaires::write_participants_tsv(&study_dir, protocol)
            .map_err(|e| e.to_string())?;
    }
    exported.table = table_path;
    Ok(exported)
}
