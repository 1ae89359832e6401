//! The experimenter's setup before a session, without any window: the form's fields, what the
//! disk says about them (an existing session's rows, a lock left by a study-app that died, the
//! stimulus folder's manifest), and the start that turns them into a [`Runner`]. The setup
//! screen (`gui::setup`) draws this and edits the form; it reads no file itself.

use std::path::{Path, PathBuf};

use protocols::Protocol;

use crate::launch::LaunchRequest;
use crate::runner::Runner;
use crate::storage::{self, LockInfo};

/// What the lab window was opened on: the same for every session it runs.
#[derive(Debug, Clone)]
pub struct Lab {
    pub protocol: Protocol,
    pub seed: u64,
    pub results: PathBuf,
    pub stimuli: PathBuf,
    /// Pilot mode: participant id `pilot`, sessions numbered on, data marked as pilot.
    pub pilot: bool,
    /// `run --frame-log`: a CSV of every clip frame's due and presentation time.
    pub frame_log: Option<PathBuf>,
    /// `<results>/display.toml`, as read when the window opened (or why it cannot be read).
    pub display: Result<Option<protocols::display::DisplayProfile>, String>,
}

/// What the experimenter fills in before the participant sits down.
#[derive(Debug, Clone, Default)]
pub struct Form {
    pub participant_id: String,
    pub session_id: String,
    /// 1-based participant number: the position in the balanced assignment sequence.
    pub participant_number: u32,
    /// `None` keeps the assigned condition.
    pub override_condition: Option<String>,
    pub override_reason: String,
    /// The experimenter confirmed taking over a lock left by a study-app that died.
    pub take_over_stale_lock: bool,
}

/// The setup screen's line about the stimulus folder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StimuliLine {
    pub text: String,
    /// Whether the folder has a manifest (else the line is a warning).
    pub found: bool,
}

/// The setup: the form and what the disk says about it, refreshed by [`Setup::refresh`].
#[derive(Debug, Clone)]
pub struct Setup {
    pub form: Form,
    /// Why the last start failed.
    pub message: Option<String>,
    /// (participant id, session id) → rows already recorded for that session, if it exists.
    existing: Option<((String, String), Option<usize>)>,
    /// A lock on the session left by a process of this computer that is no longer running.
    stale_lock: Option<LockInfo>,
    /// When the stimulus folder was last looked at, and what it holds.
    stimuli: Option<(f64, StimuliLine)>,
}

impl Setup {
    /// The form for the next participant (in pilot mode: id `pilot`, the next free session).
    pub fn new(lab: &Lab) -> Self {
        let study = &lab.protocol.study.id;
        let mut form = Form {
            session_id: "1".into(),
            participant_number: next_participant_number(&lab.results.join(study)),
            ..Form::default()
        };
        if lab.pilot {
            form.participant_id = storage::PILOT_ID.into();
            form.session_id = (1..)
                .map(|n: u32| n.to_string())
                .find(|session| {
                    storage::recorded_rows(&lab.results, study, storage::PILOT_ID, session)
                        .is_none()
                })
                .unwrap_or_else(|| "1".into());
        }
        Self {
            form,
            message: None,
            existing: None,
            stale_lock: None,
            stimuli: None,
        }
    }

    /// Looks at the disk again where the form changed or time passed: the session the ids
    /// name and a stale lock on it (when they change), the stimulus folder (at most once a
    /// second, at `now_s`).
    pub fn refresh(&mut self, lab: &Lab, now_s: f64) {
        let key = (
            self.form.participant_id.clone(),
            self.form.session_id.clone(),
        );
        if self.existing.as_ref().map(|e| &e.0) != Some(&key) {
            let rows = if self.ids_ok(lab) {
                storage::recorded_rows(&lab.results, &lab.protocol.study.id, &key.0, &key.1)
            } else {
                None
            };
            self.existing = Some((key, rows));
            self.stale_lock = self.message.as_ref().and_then(|_| self.stale_holder(lab));
        }
        if self.stimuli.as_ref().is_none_or(|(at, _)| now_s - at > 1.0) {
            self.stimuli = Some((now_s, stimuli_line(&lab.stimuli)));
        }
    }

    /// A lock on the form's session left by a study-app that crashed or was killed on this
    /// computer: offered for takeover, never taken silently. Looked at when a start fails and
    /// when the ids change, not on every paint.
    fn stale_holder(&self, lab: &Lab) -> Option<LockInfo> {
        let paths = storage::SessionPaths::new(
            &lab.results,
            &lab.protocol.study.id,
            &self.form.participant_id,
            &self.form.session_id,
        )
        .ok()?;
        match storage::lock_state(&paths.lock) {
            Ok(storage::LockState::Stale(holder)) => Some(holder),
            _ => None,
        }
    }

    /// Whether the participant id is one of letters, digits, - and _ (or still empty).
    pub fn id_invalid(&self) -> bool {
        !self.form.participant_id.is_empty() && !storage::valid_id(&self.form.participant_id)
    }

    /// Whether the id is `pilot` outside pilot mode (reserved for pilot runs).
    pub fn id_reserved(&self, lab: &Lab) -> bool {
        !lab.pilot
            && self
                .form
                .participant_id
                .eq_ignore_ascii_case(storage::PILOT_ID)
    }

    /// Whether the ids can name a session.
    pub fn ids_ok(&self, lab: &Lab) -> bool {
        storage::valid_id(&self.form.participant_id)
            && storage::valid_id(&self.form.session_id)
            && !self.id_reserved(lab)
    }

    /// Whether an overridden condition has its reason.
    pub fn reason_ok(&self) -> bool {
        self.form.override_condition.is_none() || !self.form.override_reason.trim().is_empty()
    }

    /// Rows already recorded for the session the ids name, if it exists.
    pub fn existing_rows(&self) -> Option<usize> {
        self.existing.as_ref().and_then(|(_, rows)| *rows)
    }

    /// The lock a dead study-app left on this session, offered for takeover.
    pub fn stale_lock(&self) -> Option<&LockInfo> {
        self.stale_lock.as_ref()
    }

    /// What the stimulus folder holds.
    pub fn stimuli_line(&self) -> Option<&StimuliLine> {
        self.stimuli.as_ref().map(|(_, line)| line)
    }

    /// Opens (or resumes) the session the form names ([`crate::launch`]) and its runner; the
    /// second value is a line for the experimenter's terminal saying what the start cost. On
    /// failure, [`Setup::message`] says why.
    pub fn start(&mut self, lab: &Lab) -> Option<(Runner, String)> {
        let started = std::time::Instant::now();
        let form = &self.form;
        let request = LaunchRequest {
            participant_id: form.participant_id.clone(),
            session_id: form.session_id.clone(),
            participant_number: form.participant_number,
            condition_override: form
                .override_condition
                .clone()
                .map(|level| (level, form.override_reason.clone())),
            pilot: lab.pilot,
            now_utc: storage::utc_now(),
            take_over_stale_lock: form.take_over_stale_lock,
        };
        match crate::launch::launch(
            &lab.protocol,
            lab.seed,
            &lab.results,
            &lab.stimuli,
            &request,
        ) {
            Ok(launched) => {
                let trials = launched.store.session.schedule.trials.len();
                let runner = crate::runner::lab_runner(launched, lab.frame_log.as_deref());
                // For the experimenter's terminal (and BENCHMARKS.md): what the start cost.
                let note = format!(
                    "session {} of {}: {trials} stimuli verified (SHA-256) and preloaded in {:.2} s",
                    form.session_id,
                    form.participant_id,
                    started.elapsed().as_secs_f64()
                );
                self.message = None;
                self.stale_lock = None;
                Some((runner, note))
            }
            Err(message) => {
                self.message = Some(message);
                self.stale_lock = self.stale_holder(lab);
                None
            }
        }
    }
}

/// The stimulus folder's manifest: its size and maker (naming the first start's reduced set as
/// such), or what to do without one.
fn stimuli_line(stimuli: &Path) -> StimuliLine {
    match crate::stimuli::read_manifest(stimuli) {
        Ok(manifest) => {
            let made = manifest.generator.as_ref().map_or_else(String::new, |g| {
                let reduced = if g.size == crate::stimuli::REDUCED_SIZE {
                    " — the first start's reduced set; `stimuli-gen render` makes the full one"
                } else {
                    ""
                };
                format!(
                    ", rendered by {} {} at {} px{reduced}",
                    g.name, g.version, g.size
                )
            });
            StimuliLine {
                text: format!(
                    "Stimuli: {} files in {}{made}",
                    manifest.stimuli.len(),
                    stimuli.display()
                ),
                found: true,
            }
        }
        Err(_) => StimuliLine {
            text: format!(
                "No stimuli manifest in {}: render the stimuli, or write the manifest of a folder made elsewhere with `study-app stimuli`.",
                stimuli.display()
            ),
            found: false,
        },
    }
}

/// One more than the number of participant folders already in the study's results.
fn next_participant_number(study_results: &Path) -> u32 {
    let count = std::fs::read_dir(study_results)
        .map(|d| {
            d.filter_map(Result::ok)
                .filter(|e| {
                    let name = e.file_name().to_string_lossy().into_owned();
                    name.starts_with("sub-") && name != format!("sub-{}", storage::PILOT_ID)
                })
                .count()
        })
        .unwrap_or(0);
    u32::try_from(count).unwrap_or(0) + 1
}

/// The refresh rate from paint times of a continuously repainted (vsynced) window: the median
/// interval's inverse, robust to the odd late frame.
pub fn refresh_rate(paint_times_s: &[f64]) -> Option<f64> {
    let mut intervals: Vec<f64> = paint_times_s
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0)
        .collect();
    if intervals.is_empty() {
        return None;
    }
    intervals.sort_by(f64::total_cmp);
    Some(1.0 / intervals[intervals.len() / 2])
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_refresh_rate_is_the_median_paint_interval() {
        // 60 Hz with one late frame and one repeated timestamp.
        let mut times: Vec<f64> = (0..30).map(|k| f64::from(k) / 60.0).collect();
        times.push(times[29] + 0.05);
        times.push(times[30]);
        let hz = super::refresh_rate(&times).expect("a rate");
        assert!((hz - 60.0).abs() < 1e-6, "{hz}");
        assert_eq!(super::refresh_rate(&[1.0]), None);
    }
}
