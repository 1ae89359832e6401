//! Checking a session's stimuli against the manifest before it starts: every file the
//! schedule shows must be listed, present and unchanged (SHA-256).

use std::collections::BTreeMap;
use std::path::Path;

use protocols::manifest::Manifest;
use protocols::{Protocol, Schedule};

/// The manifest's name inside a stimulus folder.
pub const MANIFEST: &str = "manifest.json";

/// The image side of the first start's reduced render (the setup screen names it, so a lab
/// does not run real sessions on it unawares).
pub const REDUCED_SIZE: u32 = 256;

/// stim_file → SHA-256 for every trial of `schedule`, or a message saying what is wrong and
/// what to do. A selected file (a set that selects files by name, bound by [`bind`]) must be
/// listed for the trial's own stimulus id.
pub fn verify(
    protocol: &Protocol,
    stimuli: &Path,
    schedule: &Schedule,
) -> Result<BTreeMap<String, String>, String> {
    let manifest_path = stimuli.join(MANIFEST);
    let manifest = read_manifest(stimuli)?;
    let mut hashes = BTreeMap::new();
    let mut unlisted = Vec::new();
    let mut missing = Vec::new();
    let mut changed = Vec::new();
    let mut files = 0;
    for trial in &schedule.trials {
        for (file, stimulus_id) in trial.files().into_iter().zip(trial.stimulus_ids()) {
            files += 1;
            if hashes.contains_key(file) {
                continue; // a pair's member seen on an earlier trial
            }
            let Some(entry) = manifest.entry_for_file(file) else {
                unlisted.push(file.to_owned());
                continue;
            };
            if selects(protocol, &trial.stimulus_set) && entry.stimulus_id != stimulus_id {
                return Err(format!(
                    "{}: {} is listed for stimulus {}, but this session shows it as {}: the folder's files were bound again after the session's schedule was made. Restore the manifest the session began with, or start a new session.",
                    manifest_path.display(),
                    file,
                    entry.stimulus_id,
                    stimulus_id
                ));
            }
            let path = stimuli.join(&entry.file);
            match crate::hash::sha256_stimulus(&path) {
                Err(e) => missing.push(format!("{} ({e})", path.display())),
                Ok(hash) if hash != entry.sha256 => changed.push(path.display().to_string()),
                Ok(hash) => {
                    hashes.insert(file.to_owned(), hash);
                }
            }
        }
    }
    if !unlisted.is_empty() {
        return Err(format!(
            "{}: {} of the session's {} stimulus files are not in the manifest (first: {}). Render the stimuli for this protocol with stimuli-gen, or write the manifest of a folder of stimuli made elsewhere with `study-app stimuli --stimuli <folder>`, or pass --stimuli with the folder made for it.",
            manifest_path.display(),
            unlisted.len(),
            files,
            unlisted[0]
        ));
    }
    if !missing.is_empty() {
        return Err(format!(
            "{} of the session's {} stimulus files cannot be read (first: {}). Render the stimuli again, or restore the folder.",
            missing.len(),
            files,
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

/// Whether a stimulus set selects its files by name.
fn selects(protocol: &Protocol, set: &str) -> bool {
    protocol
        .stimulus_set(set)
        .is_some_and(|s| s.select.is_some())
}

/// Gives each trial of a new schedule's selecting sets ([`protocols::model::Selection`]) its
/// file: the protocol's selection applied to the files the manifest lists, for the
/// schedule's condition — the same binding `study-app stimuli` made, unless the protocol's
/// codes, `keep` or pattern changed since, which is refused: the manifest would show one
/// stimulus as another.
pub fn bind(
    protocol: &Protocol,
    manifest: &Manifest,
    schedule: &mut Schedule,
) -> Result<(), String> {
    let files: Vec<String> = manifest.stimuli.iter().map(|e| e.file.clone()).collect();
    let condition = if protocol.between.is_some() {
        schedule.condition.as_str()
    } else {
        "default"
    };
    let mut chosen: BTreeMap<String, String> = BTreeMap::new();
    for set in protocol.stimulus_sets.iter().filter(|s| s.select.is_some()) {
        for selected in protocols::design::select_files(protocol, set, condition, &files).selected {
            let listed = manifest
                .entry_for_file(&selected.file)
                .map(|e| e.stimulus_id.as_str());
            if listed != Some(selected.stimulus_id.as_str()) {
                return Err(format!(
                    "the stimuli manifest lists {} for stimulus {}, but the protocol's selection now picks it for {}: the protocol changed after the manifest was written. Write it again with `study-app stimuli`.",
                    selected.file,
                    listed.unwrap_or("none"),
                    selected.stimulus_id
                ));
            }
            chosen.insert(selected.stimulus_id, selected.file);
        }
    }
    for trial in &mut schedule.trials {
        if let Some(file) = chosen.get(&trial.stimulus_id)
            && selects(protocol, &trial.stimulus_set)
        {
            trial.stim_file = file.clone();
        }
    }
    Ok(())
}
