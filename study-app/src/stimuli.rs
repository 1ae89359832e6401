//! Checking a session's stimuli against the manifest before it starts: every file the
//! schedule shows must be listed, present and unchanged (SHA-256).

use std::collections::BTreeMap;
use std::path::Path;

use protocols::manifest::Manifest;
use protocols::{Protocol, Schedule};

/// The manifest's name inside a stimulus folder.
pub const MANIFEST: &str = "manifest.json";

/// SHA-256 of a file, as lowercase hex (streamed: the file is never held whole).
pub fn sha256_file(path: &Path) -> std::io::Result<String> {
    protocols::hex_sha256_reader(std::fs::File::open(path)?)
}

/// A stimulus's SHA-256 as the manifest holds it: the file's, or an image sequence's
/// ([`crate::sequence::sha256`]).
pub fn sha256_stimulus(path: &Path) -> std::io::Result<String> {
    if protocols::model::is_image_sequence(&path.to_string_lossy()) {
        crate::sequence::sha256(path)
    } else {
        sha256_file(path)
    }
}

/// stim_file → SHA-256 for every trial of `schedule`, or a message saying what is wrong and
/// what to do. The trials of sets that select their files by name are bound first: each
/// gets the file the manifest lists for its stimulus id (and the schedule's condition).
pub fn verify(
    protocol: &Protocol,
    stimuli: &Path,
    schedule: &mut Schedule,
) -> Result<BTreeMap<String, String>, String> {
    let manifest_path = stimuli.join(MANIFEST);
    let manifest = read_manifest(stimuli)?;
    bind(protocol, &manifest, schedule);
    let mut hashes = BTreeMap::new();
    let mut unlisted = Vec::new();
    let mut missing = Vec::new();
    let mut changed = Vec::new();
    for trial in &schedule.trials {
        let Some(entry) = manifest.entry_for_file(&trial.stim_file) else {
            unlisted.push(trial.stim_file.clone());
            continue;
        };
        let path = stimuli.join(&entry.file);
        match sha256_stimulus(&path) {
            Err(e) => missing.push(format!("{} ({e})", path.display())),
            Ok(hash) if hash != entry.sha256 => changed.push(path.display().to_string()),
            Ok(hash) => {
                hashes.insert(trial.stim_file.clone(), hash);
            }
        }
    }
    if !unlisted.is_empty() {
        return Err(format!(
            "{}: {} of the session's {} stimulus files are not in the manifest (first: {}). Render the stimuli for this protocol with stimuli-gen, or pass --stimuli with the folder rendered for it.",
            manifest_path.display(),
            unlisted.len(),
            schedule.trials.len(),
            unlisted[0]
        ));
    }
    if !missing.is_empty() {
        return Err(format!(
            "{} of the session's {} stimulus files cannot be read (first: {}). Render the stimuli again, or restore the folder.",
            missing.len(),
            schedule.trials.len(),
            missing[0]
        ));
    }
    if !changed.is_empty() {
        return Err(format!(
            "{} stimulus file(s) differ from the SHA-256 in {} (first: {}); the stimuli were changed after rendering. Re-render them, or restore the originals.",
            changed.len(),
            manifest_path.display(),
            changed[0]
        ));
    }
    Ok(hashes)
}

/// The folder's manifest, or what is wrong with it and what to do.
pub fn read_manifest(stimuli: &Path) -> Result<Manifest, String> {
    let manifest_path = stimuli.join(MANIFEST);
    let text = std::fs::read_to_string(&manifest_path).map_err(|e| {
        format!("{}: cannot read the stimuli manifest ({e}). Render the stimuli with stimuli-gen, or pass --stimuli with the folder that holds them.", manifest_path.display())
    })?;
    Manifest::parse(&manifest_path, &text).map_err(|d| d.to_string())
}

/// Gives each trial of a selecting set ([`protocols::model::Selection`]) the file the
/// manifest binds to its stimulus id in the schedule's condition. A trial already bound (a
/// resumed session's schedule) keeps its file when the manifest agrees; one the manifest does
/// not bind keeps its pattern, which `verify` then reports as not in the manifest.
pub fn bind(protocol: &Protocol, manifest: &Manifest, schedule: &mut Schedule) {
    let between = protocol.between.as_ref().map(|b| b.name.as_str());
    for trial in &mut schedule.trials {
        let selects = protocol
            .stimulus_set(&trial.stimulus_set)
            .is_some_and(|s| s.select.is_some());
        if !selects {
            continue;
        }
        let bound = manifest
            .entry_for_file(&trial.stim_file)
            .is_some_and(|e| e.stimulus_id == trial.stimulus_id);
        if bound {
            continue;
        }
        let entry = manifest.stimuli.iter().find(|e| {
            e.stimulus_id == trial.stimulus_id
                && between.is_none_or(|b| {
                    e.labels
                        .get(b)
                        .is_none_or(|level| *level == schedule.condition)
                })
        });
        if let Some(entry) = entry {
            trial.stim_file = entry.file.clone();
        }
    }
}
