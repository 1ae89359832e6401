//! Simulated participants: seeded answers with planted effects, driven through the real
//! [`Session`] state machine and written through the real [`storage`](crate::storage), so a
//! whole study's data can be made, checked and analysed without a lab.

use std::collections::BTreeMap;
use std::path::Path;

use protocols::Protocol;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha20Rng;

use crate::session::{Answer, Screen, Session, SessionInfo};
use crate::storage::{self, SessionFile, StorageError};

/// The planted effects.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Probability of choosing the intended emotion, by method (`human` for human stimuli).
    pub accuracy: BTreeMap<String, f64>,
    /// Wrong answers to these emotions go to the paired one (e.g. fear ↔ surprise).
    pub confusions: Vec<(String, String)>,
    /// Mean intensity rating by method.
    pub intensity: BTreeMap<String, f64>,
    /// Real time to wait after each stored trial (zero: as fast as possible). Lets a crash
    /// test kill a session at moments spread over its whole length.
    pub trial_pause: std::time::Duration,
}

impl Default for Plan {
    /// One method clearly worse (the blendshape baseline), fear and surprise confused.
    fn default() -> Self {
        let per = |h, b, n, r| {
            BTreeMap::from([
                ("human".to_owned(), h),
                ("blendshape".to_owned(), b),
                ("nrt".to_owned(), n),
                ("rt".to_owned(), r),
            ])
        };
        Self {
            accuracy: per(0.85, 0.3, 0.75, 0.75),
            confusions: vec![
                ("fear".into(), "surprise".into()),
                ("surprise".into(), "fear".into()),
            ],
            intensity: per(5.0, 3.0, 5.0, 5.0),
            trial_pause: std::time::Duration::ZERO,
        }
    }
}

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
pub fn simulate(
    protocol: &Protocol,
    results: &Path,
    participants: u32,
    seed: u64,
    plan: &Plan,
    stimuli: Option<&Path>,
) -> Result<Vec<String>, SimulateError> {
    let options: Vec<String> = protocol.choice_names();
    // Every schedule and its stimuli are checked before any session is written, so a bad
    // stimulus folder leaves no partial study behind.
    // Participants of one condition see the same files: each set is hashed once.
    let mut prepared = Vec::new();
    let mut verified: BTreeMap<String, BTreeMap<String, String>> = BTreeMap::new();
    for index in 0..participants {
        let participant_id = format!("S{:02}", index + 1);
        let schedule = protocols::schedule(protocol, seed, index)?;
        let hashes = match (stimuli, verified.get(&schedule.condition)) {
            (None, _) => BTreeMap::new(),
            (Some(_), Some(hashes)) => hashes.clone(),
            (Some(folder), None) => {
                let hashes = crate::stimuli::verify(folder, &schedule).map_err(|message| {
                    SimulateError::Stimuli {
                        participant_id: participant_id.clone(),
                        message,
                    }
                })?;
                verified.insert(schedule.condition.clone(), hashes.clone());
                hashes
            }
        };
        prepared.push((index, participant_id, schedule, hashes));
    }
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
        };
        let mut store = storage::open(results, protocol, session_file)?;
        let info = SessionInfo {
            app_version: crate::APP_VERSION.into(),
            participant_id: participant_id.clone(),
            session_id: "1".into(),
        };
        let mut session =
            Session::new(protocol, schedule, info, store.next_trial()).with_stimulus_hashes(hashes);
        // Each participant's answers from their own stream of the study seed.
        let mut rng = ChaCha20Rng::seed_from_u64(seed ^ (u64::from(index) << 32) ^ 0x5349_4d55);
        let skill: f64 = rng.random_range(-0.08..0.08);
        let mut clock = 0.0;
        session.accept_consent();
        session.begin();
        loop {
            match session.screen().clone() {
                Screen::End => break,
                Screen::Break { .. } => {
                    clock += 30.0;
                    session.end_break();
                }
                Screen::Consent | Screen::Instructions => {
                    session.accept_consent();
                    session.begin();
                }
                Screen::Trial { .. } => {
                    let trial = session
                        .current_trial()
                        .cloned()
                        .ok_or(crate::session::SessionError::NotInTrial)?;
                    clock += 1.0;
                    session.stimulus_onset(clock, &utc(clock))?;
                    let source = trial
                        .levels
                        .get("method")
                        .cloned()
                        .unwrap_or_else(|| "human".into());
                    let target = trial.levels.get("emotion").cloned().unwrap_or_default();
                    let p = plan.accuracy.get(&source).copied().unwrap_or(0.7) + skill;
                    let choice = if rng.random::<f64>() < p {
                        target.clone()
                    } else if let Some((_, to)) =
                        plan.confusions.iter().find(|(from, _)| *from == target)
                    {
                        to.clone()
                    } else {
                        let others: Vec<&String> =
                            options.iter().filter(|o| **o != target).collect();
                        others[rng.random_range(0..others.len().max(1))].clone()
                    };
                    let mean = plan.intensity.get(&source).copied().unwrap_or(4.0);
                    let intensity =
                        (mean + rng.random_range(-1.5..1.5)).round().clamp(1.0, 7.0) as i64;
                    let appeal = (4.0 + rng.random_range(-2.0..2.0_f64))
                        .round()
                        .clamp(1.0, 7.0) as i64;
                    let rt = rng.random_range(1.2..3.5);
                    session.answer(Answer::Expression(choice), clock + rt)?;
                    session.answer(Answer::Intensity(intensity), clock + rt + 0.9)?;
                    session.answer(Answer::Appeal(appeal), clock + rt + 1.7)?;
                    clock += rt + 2.0;
                    let record = session.finish_trial()?;
                    store.append(&record)?;
                    session.stored();
                    if !plan.trial_pause.is_zero() {
                        std::thread::sleep(plan.trial_pause);
                    }
                }
            }
        }
        ids.push(participant_id);
    }
    Ok(ids)
}
