//! Simulated participants: the answers the protocol's `[simulation]` table plants
//! ([`protocols::simulation`]), driven through the real [`Session`] state machine and written
//! through the real [`storage`](crate::storage), so a whole study's data can be made, checked
//! and analysed without a lab.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use protocols::Protocol;
use protocols::questionnaire::{Entry, Field, FieldKind};
use protocols::simulation::Participant;

use crate::session::{Screen, Session, SessionInfo};
use crate::storage::{self, SessionFile, StorageError};

#[derive(Debug, thiserror::Error)]
pub enum SimulateError {
    #[error(transparent)]
    Schedule(#[from] protocols::ScheduleError),
    #[error(transparent)]
    Storage(#[from] StorageError),
    #[error("participant {participant_id}: {message}")]
    Stimuli {
        participant_id: String,
        message: String,
    },
    #[error("simulated session got stuck: {0}")]
    Session(#[from] crate::session::SessionError),
    #[error("a simulated answer was refused: {0}")]
    Questionnaire(String),
}

/// The fixed wall-clock origin of simulated sessions (so reruns are byte-identical).
const SIMULATED_EPOCH_UTC: (i32, u8, u8) = (2026, 1, 1);

fn utc(seconds: f64) -> String {
    let (y, m, d) = SIMULATED_EPOCH_UTC;
    let date = time::Date::from_calendar_date(
        y,
        time::Month::try_from(m).unwrap_or(time::Month::January),
        d,
    )
    .unwrap_or(time::Date::MIN);
    let at = date.midnight().assume_utc() + time::Duration::seconds_f64(seconds);
    at.format(&time::format_description::well_known::Rfc3339)
        .unwrap_or_default()
}

/// Runs `participants` simulated sessions (ids `S01`, `S02`, …) into `results`. Returns the
/// participant ids. Existing complete sessions are refused, as for real participants.
///
/// With `stimuli`, each schedule is checked against that folder's manifest before its session
/// starts, exactly as a lab session is ([`crate::stimuli::verify`]), and every row records the
/// verified SHA-256 of its stimulus; without it, `stim_sha256` is left empty.
///
/// `trial_pause` is real time to wait after each stored trial (zero: as fast as possible); it
/// lets a crash test kill a session at moments spread over its whole length.
pub fn simulate(
    protocol: &Protocol,
    results: &Path,
    participants: u32,
    seed: u64,
    trial_pause: Duration,
    stimuli: Option<&Path>,
) -> Result<Vec<String>, SimulateError> {
    // Every schedule and its stimuli are checked before any session is written, so a bad
    // stimulus folder leaves no partial study behind.
    // Participants of one condition see the same files: each set is hashed once.
    let mut prepared = Vec::new();
    let mut verified: BTreeMap<String, BTreeMap<String, String>> = BTreeMap::new();
    let mut manifest: Option<protocols::manifest::Manifest> = None;
    for index in 0..participants {
        let participant_id = format!("S{:02}", index + 1);
        let mut schedule = protocols::schedule(protocol, seed, index)?;
        let hashes = match stimuli {
            None => BTreeMap::new(),
            Some(folder) => {
                let failed = |message| SimulateError::Stimuli {
                    participant_id: participant_id.clone(),
                    message,
                };
                if manifest.is_none() {
                    manifest = Some(crate::stimuli::read_manifest(folder).map_err(failed)?);
                }
                if let Some(manifest) = &manifest {
                    crate::stimuli::bind(protocol, manifest, &mut schedule).map_err(failed)?;
                }
                match verified.get(&schedule.condition) {
                    // Verified for this condition already: the same files.
                    Some(hashes) => hashes.clone(),
                    None => {
                        let hashes =
                            crate::stimuli::verify(protocol, folder, &schedule).map_err(failed)?;
                        verified.insert(schedule.condition.clone(), hashes.clone());
                        hashes
                    }
                }
            }
        };
        prepared.push((index, participant_id, schedule, hashes));
    }
    let spec = &protocol.simulation;
    let timeline = &protocol.timeline;
    let mut ids = Vec::new();
    for (index, participant_id, schedule, hashes) in prepared {
        let session_file = SessionFile {
            study_id: protocol.study.id.clone(),
            protocol_sha256: protocol.sha256.clone(),
            app_version: crate::APP_VERSION.to_owned(),
            participant_id: participant_id.clone(),
            session_id: "1".into(),
            created_utc: utc(0.0),
            condition_override: None,
            pilot: false,
            schedule: schedule.clone(),
            consent: None,
            display: None,
        };
        // A simulated session left open by a killed simulate resumes: its lock is taken over.
        let mut store = storage::open_with(results, protocol, session_file, true)?;
        let info = SessionInfo {
            app_version: crate::APP_VERSION.into(),
            participant_id: participant_id.clone(),
            session_id: "1".into(),
        };
        let answered = store.answered_questionnaires()?;
        let mut session = Session::new(protocol, schedule, info, store.next_trial())
            .with_stimulus_hashes(hashes)
            .with_answered_questionnaires(answered);
        let mut participant = Participant::new(protocol, seed, index);
        let mut clock = 0.0;
        session.accept_consent();
        session.begin();
        loop {
            match session.screen().clone() {
                Screen::End => break,
                Screen::Break { .. } => {
                    clock += spec.break_s;
                    session.end_break();
                }
                Screen::AfterPractice { .. } => {
                    clock += spec.iti_s;
                    session.end_break();
                }
                Screen::Consent | Screen::Instructions => {
                    session.accept_consent();
                    session.begin();
                }
                Screen::Questionnaire { .. } => {
                    let Some(questionnaire) = session.current_questionnaire().cloned() else {
                        break;
                    };
                    let entries: Vec<Entry> = questionnaire
                        .fields
                        .iter()
                        .map(|f| simulated_entry(f, index))
                        .collect();
                    let answers = session.check_questionnaire(&entries).map_err(|problems| {
                        SimulateError::Questionnaire(format!(
                            "questionnaire `{}`: {problems:?}",
                            questionnaire.id
                        ))
                    })?;
                    clock += 20.0;
                    store.record_questionnaire(protocol, &questionnaire, &answers, &utc(clock))?;
                    session.questionnaire_stored();
                }
                Screen::Trial { .. } => {
                    let trial = session
                        .current_trial()
                        .cloned()
                        .ok_or(crate::session::SessionError::NotInTrial)?;
                    clock += spec.iti_s;
                    // The protocol's timeline before the onset (nothing in the reference).
                    if trial.trial_index > 0 {
                        clock += timeline.iti_s;
                    }
                    clock += timeline.fixation_s;
                    session.stimulus_onset(clock, &utc(clock))?;
                    let onset = clock;
                    let simulated = participant.trial(&trial);
                    let closes = timeline.timeout_s.map(|t| onset + t);
                    for (question, answer) in simulated.answers.into_iter().enumerate() {
                        if let Some((value, after_first)) = answer {
                            let at = clock + simulated.first_answer_s + after_first;
                            // Answers after the response window closed are never given.
                            if closes.is_none_or(|closes| at < closes) {
                                session.answer(question, value, at)?;
                            }
                        }
                    }
                    clock += simulated.first_answer_s + simulated.continue_s;
                    let record = match closes {
                        Some(closes) if clock >= closes => {
                            clock = closes;
                            session.finish_timed_out()?
                        }
                        _ => session.finish_trial()?,
                    };
                    store.append(&record)?;
                    session.stored();
                    if !trial_pause.is_zero() {
                        std::thread::sleep(trial_pause);
                    }
                }
            }
        }
        ids.push(participant_id);
    }
    Ok(ids)
}

/// A simulated participant's entry in a questionnaire field, varied by participant and
/// drawn from no random stream (so the trials' answers are those of a protocol without
/// questionnaires): the `index`-th point or option in turn, a number's midpoint, a text only
/// where one is required.
fn simulated_entry(field: &Field, index: u32) -> Entry {
    let i = index as usize;
    match &field.kind {
        FieldKind::Number { min, max, integer } => {
            let value = if *integer {
                let span = (max.floor() - min.ceil()).max(0.0) as usize + 1;
                min.ceil() + (i % span) as f64
            } else {
                (min + max) / 2.0
            };
            Entry::Text(value.to_string())
        }
        FieldKind::Choice { options } => {
            Entry::Choice(Some(options[i % options.len()].name.clone()))
        }
        FieldKind::Multiple { options } => {
            Entry::Multiple(vec![options[i % options.len()].name.clone()])
        }
        FieldKind::Text { .. } => Entry::Text(if field.required {
            "simulated".to_owned()
        } else {
            String::new()
        }),
    }
}
