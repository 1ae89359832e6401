//! Simulated participants: the answers the protocol's `[simulation]` table plants
//! ([`protocols::simulation`]), given through the session runner ([`crate::runner`]) that the
//! lab window drives, on a simulated clock, and stored by the real
//! [`storage`](crate::storage), so a whole study's data can be made, checked and analysed
//! without a lab.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use protocols::Protocol;
use protocols::questionnaire::{Entry, Field, FieldKind};
use protocols::simulation::Participant;

use crate::runner::clock::{Clock, ManualClock};
use crate::runner::{Event, Refusal, Runner};
use crate::session::{Screen, SessionError};
use crate::storage::{self, SessionFile, StorageError, Store};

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
    Session(#[from] SessionError),
    #[error("simulated session got stuck: {0}")]
    Refused(#[from] Refusal),
    #[error("a simulated session could not be stored: {0}")]
    Write(String),
    #[error("a simulated answer was refused: {0}")]
    Questionnaire(String),
}

/// The fixed wall-clock origin of simulated sessions (so reruns are byte-identical).
const SIMULATED_EPOCH_UTC: (i32, u8, u8) = (2026, 1, 1);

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
    let mut ids = Vec::new();
    for (index, participant_id, schedule, hashes) in prepared {
        // Effects naming the between factor apply to the participant's assigned level.
        let condition = protocol
            .between
            .as_ref()
            .map(|_| schedule.condition.clone());
        let session_file = SessionFile {
            study_id: protocol.study.id.clone(),
            protocol_sha256: protocol.sha256.clone(),
            app_version: crate::APP_VERSION.to_owned(),
            participant_id: participant_id.clone(),
            session_id: "1".into(),
            created_utc: ManualClock::new(epoch()).utc(),
            condition_override: None,
            pilot: false,
            schedule,
            consent: None,
            display: None,
        };
        // A simulated session left open by a killed simulate resumes: its lock is taken over.
        let store = storage::open_with(results, protocol, session_file, true)?;
        let session = crate::launch::session_for(protocol, &store, hashes)?;
        let mut runner = Runner::new(session, store, ManualClock::new(epoch()));
        let mut participant = Participant::new(protocol, seed, index, condition.as_deref());
        run_participant(protocol, &mut runner, &mut participant, index, trial_pause)?;
        ids.push(participant_id);
    }
    Ok(ids)
}

/// The wall-clock time at the start of every simulated session (so reruns are
/// byte-identical).
fn epoch() -> time::OffsetDateTime {
    let (y, m, d) = SIMULATED_EPOCH_UTC;
    time::Date::from_calendar_date(
        y,
        time::Month::try_from(m).unwrap_or(time::Month::January),
        d,
    )
    .unwrap_or(time::Date::MIN)
    .midnight()
    .assume_utc()
}

/// One simulated participant's session, through the runner: every screen's button, each
/// questionnaire filled in, each trial answered at the times `participant` plans.
fn run_participant(
    protocol: &Protocol,
    runner: &mut Runner<Store, ManualClock>,
    participant: &mut Participant,
    index: u32,
    trial_pause: Duration,
) -> Result<(), SimulateError> {
    let spec = &protocol.simulation;
    let mut clock = 0.0;
    loop {
        if let Some(error) = runner.consent_error() {
            return Err(SimulateError::Write(error.to_owned()));
        }
        match runner.session().screen().clone() {
            Screen::End => return Ok(()),
            Screen::Consent | Screen::Instructions => runner.handle(Event::Continue)?,
            Screen::Break { .. } => {
                clock += spec.break_s;
                runner.clock_mut().set(clock);
                runner.handle(Event::Continue)?;
            }
            Screen::AfterPractice { .. } => {
                clock += spec.iti_s;
                runner.clock_mut().set(clock);
                runner.handle(Event::Continue)?;
            }
            Screen::Questionnaire { .. } => {
                let Some(questionnaire) = runner.session().current_questionnaire().cloned() else {
                    return Ok(());
                };
                let entries: Vec<Entry> = questionnaire
                    .fields
                    .iter()
                    .map(|f| simulated_entry(f, index))
                    .collect();
                clock += 20.0;
                runner.clock_mut().set(clock);
                match runner.handle(Event::Questionnaire(entries)) {
                    Err(Refusal::Questionnaire(problems)) => {
                        return Err(SimulateError::Questionnaire(format!(
                            "questionnaire `{}`: {problems:?}",
                            questionnaire.id
                        )));
                    }
                    other => other?,
                }
                if let (_, Some(error)) = runner.questionnaire_feedback() {
                    return Err(SimulateError::Write(error.to_owned()));
                }
            }
            Screen::Trial { .. } => {
                simulated_trial(protocol, runner, participant, &mut clock)?;
                if let Some(error) = runner.session().write_error() {
                    return Err(SimulateError::Write(error.to_owned()));
                }
                if !trial_pause.is_zero() {
                    std::thread::sleep(trial_pause);
                }
            }
        }
    }
}

/// One trial: the participant's interval, the protocol's timeline to the onset, each answer
/// at its planned time (none after the response window closed), then Continue — or the
/// window closing first.
fn simulated_trial(
    protocol: &Protocol,
    runner: &mut Runner<Store, ManualClock>,
    participant: &mut Participant,
    clock: &mut f64,
) -> Result<(), SimulateError> {
    let trial = runner
        .session()
        .current_trial()
        .cloned()
        .ok_or(SessionError::NotInTrial)?;
    *clock += protocol.simulation.iti_s;
    runner.clock_mut().set(*clock);
    runner.handle(Event::Tick)?;
    // The protocol's interval and fixation before the onset (none in the reference).
    if let Some(due) = runner.session().stimulus_due_s() {
        *clock = due;
        runner.clock_mut().set(*clock);
        runner.handle(Event::Tick)?;
    }
    // A sequential pair: its first member's time, then the gap, before the onset.
    while runner.session().onset_s().is_none() {
        let Some(due) = runner.sequential_due_s() else {
            break;
        };
        *clock = due;
        runner.clock_mut().set(*clock);
        runner.handle(Event::Tick)?;
    }
    let onset = runner.session().onset_s().ok_or(SessionError::NoOnset)?;
    let simulated = participant.trial(&trial);
    let closes = protocol.timeline.timeout_s.map(|t| onset + t);
    for (question, answer) in simulated.answers.into_iter().enumerate() {
        if let Some((value, after_first)) = answer {
            let at = onset + simulated.first_answer_s + after_first;
            // Answers after the response window closed are never given.
            if closes.is_none_or(|closes| at < closes) {
                runner.clock_mut().set(at);
                runner.handle(Event::Answer { question, value })?;
            }
        }
    }
    *clock = onset + (simulated.first_answer_s + simulated.continue_s);
    match closes {
        // The window closes first: the runner stores the trial as timed out.
        Some(closes) if *clock >= closes => {
            *clock = closes;
            runner.clock_mut().set(closes);
            runner.handle(Event::Tick)?;
        }
        _ => {
            runner.clock_mut().set(*clock);
            runner.handle(Event::Continue)?;
        }
    }
    Ok(())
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
