//! Starting (or resuming) a session, without any window: the schedule (the participant
//! number's, an overriding condition's, or the existing session's own), the stimulus check
//! against the manifest, storage, and every stimulus read and checked: images decoded, clips
//! probed (they stream from their files during their trials; see [`crate::stream`]). The
//! runner ([`crate::runner`]) plays what this returns.

use std::path::Path;

use protocols::Protocol;

use crate::session::{Session, SessionInfo};
use crate::storage::{self, SessionFile, Store};

/// What the experimenter asked for on the setup screen.
#[derive(Debug, Clone)]
pub struct LaunchRequest {
    pub participant_id: String,
    pub session_id: String,
    /// 1-based position in the balanced assignment sequence.
    pub participant_number: u32,
    /// `Some((level, reason))` overrides the assigned condition; the reason is logged.
    pub condition_override: Option<(String, String)>,
    pub pilot: bool,
    /// RFC 3339 UTC time, recorded in a new session's file.
    pub now_utc: String,
    /// Take over the session's lock if a dead process of this computer left it (the
    /// experimenter confirmed it on the setup screen).
    pub take_over_stale_lock: bool,
}

/// A stimulus as the session will show it.
#[derive(Debug)]
pub enum Stimulus {
    /// Decoded RGBA pixels.
    Image(image::RgbaImage),
    /// A clip, probed (container, format, size, first picture) but not decoded: its trial
    /// streams it from the file ([`crate::frames::ClipStream`]), so memory does not grow with
    /// its length.
    Clip {
        path: std::path::PathBuf,
        info: crate::frames::ClipInfo,
    },
}

/// A started session: the state machine, its storage and per trial its stimuli (one, or a
/// pair's two in place order).
#[derive(Debug)]
pub struct Launched {
    pub session: Session,
    pub store: Store,
    pub stimuli: Vec<Vec<Stimulus>>,
}

/// The lab machine's display profile (`<results>/display.toml`), required when the protocol
/// sizes its stimuli in degrees of visual angle.
pub fn display_for(
    protocol: &Protocol,
    results: &Path,
) -> Result<Option<protocols::display::DisplayProfile>, String> {
    let profile = protocols::display::read(results)?;
    if let protocols::texts::StimulusSize::Degrees(degrees) = protocol.timeline.stimulus_size
        && profile.is_none()
    {
        return Err(format!(
            "the protocol shows stimuli {degrees}° wide, so this computer needs its display profile: write {} with width_cm, height_cm (the visible picture), distance_cm (eyes to screen) and refresh_hz",
            results.join(protocols::display::DISPLAY_PROFILE).display()
        ));
    }
    Ok(profile)
}

/// The schedule of a new session: the participant number's order and assigned condition, or
/// the overriding condition's stimulus files.
pub fn new_schedule(
    protocol: &Protocol,
    seed: u64,
    request: &LaunchRequest,
) -> Result<protocols::Schedule, String> {
    let index = request.participant_number.saturating_sub(1);
    let mut schedule = protocols::schedule(protocol, seed, index).map_err(|e| e.to_string())?;
    if let Some((condition, _)) = &request.condition_override {
        schedule.reassign_condition(protocol, condition)?;
    }
    Ok(schedule)
}

/// Opens (or resumes) the session and reads every stimulus it will show.
pub fn launch(
    protocol: &Protocol,
    seed: u64,
    results: &Path,
    stimuli: &Path,
    request: &LaunchRequest,
) -> Result<Launched, String> {
    // An existing session resumes with its own schedule, whatever the number field says.
    let existing = storage::existing_session(
        results,
        &protocol.study.id,
        &request.participant_id,
        &request.session_id,
    );
    let mut schedule = match &existing {
        Some(file) => file.schedule.clone(),
        None => new_schedule(protocol, seed, request)?,
    };
    let display = display_for(protocol, results)?;
    // A new schedule's selected files are bound to the folder's; a resumed session keeps the
    // files it began with (verify checks they are still listed as the same stimuli).
    if existing.is_none() {
        let manifest = crate::stimuli::read_manifest(stimuli)?;
        crate::stimuli::bind(protocol, &manifest, &mut schedule)?;
    }
    let hashes = crate::stimuli::verify(protocol, stimuli, &schedule)?;
    if let Some(other) = schedule
        .trials
        .iter()
        .flat_map(|t| t.files())
        .find(|file| crate::media::kind_of(file).is_none())
    {
        // Never record ratings of a stimulus the participant could not see.
        return Err(format!("{other}: {}", crate::media::refusal(other)));
    }
    let file = SessionFile {
        study_id: protocol.study.id.clone(),
        protocol_sha256: protocol.sha256.clone(),
        app_version: crate::APP_VERSION.into(),
        participant_id: request.participant_id.clone(),
        session_id: request.session_id.clone(),
        created_utc: request.now_utc.clone(),
        condition_override: request
            .condition_override
            .as_ref()
            .map(|(level, reason)| format!("{level}: {}", reason.trim())),
        pilot: request.pilot,
        schedule,
        consent: None,
        display,
    };
    let store = storage::open_with(results, protocol, file, request.take_over_stale_lock)
        .map_err(|e| e.to_string())?;
    let session = session_for(protocol, &store, hashes).map_err(|e| e.to_string())?;
    let mut loaded = Vec::new();
    for trial in &store.session.schedule.trials {
        let mut members = Vec::new();
        for file in trial.files() {
            let path = stimuli.join(file);
            let located = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
            if crate::media::kind_of(file) == Some(crate::media::MediaKind::Clip) {
                let frame_rate = protocol
                    .stimulus_set(&trial.stimulus_set)
                    .and_then(|s| s.frame_rate);
                let info = crate::stream::probe(&path, frame_rate).map_err(|e| located(&e))?;
                members.push(Stimulus::Clip { path, info });
            } else {
                members.push(Stimulus::Image(crate::decode::decode_image(&path)?));
            }
        }
        loaded.push(members);
    }
    Ok(Launched {
        session,
        store,
        stimuli: loaded,
    })
}

/// The state machine of `store`'s session: its schedule from the first trial without a row,
/// the stimulus hashes verified at its start, the questionnaires it has answered already.
pub fn session_for(
    protocol: &Protocol,
    store: &Store,
    stimulus_hashes: std::collections::BTreeMap<String, String>,
) -> Result<Session, storage::StorageError> {
    let info = SessionInfo {
        app_version: crate::APP_VERSION.into(),
        participant_id: store.session.participant_id.clone(),
        session_id: store.session.session_id.clone(),
    };
    let answered = store.answered_questionnaires()?;
    Ok(Session::new(
        protocol,
        store.session.schedule.clone(),
        info,
        store.next_trial(),
    )
    .with_stimulus_hashes(stimulus_hashes)
    .with_answered_questionnaires(answered))
}
