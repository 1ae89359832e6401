//! A manifest for any stimulus folder: stimuli rendered in Maya or Blender, or recorded video,
//! checked against what the protocol names and written as the `manifest.json` a session
//! verifies — the same file `stimuli-gen render` writes for its own stimuli.
//!
//! [`take`] looks at every file the protocol's templates name (each stimulus, in each between
//! level): present, of a kind the app shows, readable (an image's header, a clip's probe), and
//! its SHA-256; it also lists the files of the folder that no stimulus uses. [`write`] writes
//! the manifest only when nothing named is missing or unreadable.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use protocols::Protocol;
use protocols::manifest::{MANIFEST_VERSION, Manifest, StimulusEntry};

/// What is wrong with one file the protocol names.
#[derive(Debug, Clone, PartialEq)]
pub enum Problem {
    /// Not in the folder; the stimulus ids that name it.
    Missing { file: String, stimuli: Vec<String> },
    /// A kind the app does not show (by its extension).
    WrongKind { file: String, message: String },
    /// There, but it does not open, decode or hash.
    Unreadable { file: String, message: String },
    /// A cell of a set that selects files by name has fewer files than it needs.
    ShortCell {
        set: String,
        pattern: String,
        cell: String,
        stimuli: Vec<String>,
        found: Vec<String>,
    },
    /// A cell of a selecting set has more files than `per_cell`.
    CrowdedCell {
        set: String,
        cell: String,
        per_cell: usize,
        files: Vec<String>,
    },
}

impl std::fmt::Display for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Problem::Missing { file, stimuli } => write!(
                f,
                "{file}: missing (named by {})",
                protocols::diagnostic::short_list(stimuli)
            ),
            Problem::WrongKind { file, message } | Problem::Unreadable { file, message } => {
                write!(f, "{file}: {message}")
            }
            Problem::ShortCell {
                set,
                pattern,
                cell,
                stimuli,
                found,
            } => write!(
                f,
                "set `{set}`, {cell}: no file matching `{pattern}` for {}{}",
                protocols::diagnostic::short_list(stimuli),
                if found.is_empty() {
                    String::new()
                } else {
                    format!(
                        " (it has only {})",
                        protocols::diagnostic::short_list(found)
                    )
                }
            ),
            Problem::CrowdedCell {
                set,
                cell,
                per_cell,
                files,
            } => write!(
                f,
                "set `{set}`, {cell}: {} files where the set takes {per_cell}: {} — narrow them with `keep`, or raise `per_cell`",
                files.len(),
                protocols::diagnostic::short_list(files)
            ),
        }
    }
}

/// The folder as the protocol sees it.
#[derive(Debug, Clone, Default)]
pub struct Inventory {
    /// One entry per named file that is fine, in the protocol's order.
    pub entries: Vec<StimulusEntry>,
    pub problems: Vec<Problem>,
    /// Files of the folder no stimulus names (the manifest and stimuli-gen's `tracks/` and
    /// contact sheet left out), relative, sorted.
    pub unused: Vec<String>,
    /// Named clips with an audio track, which the session does not play (silent studies).
    pub with_audio: Vec<String>,
    /// Files a selecting set's pattern matched but no stimulus uses, with why (not repeated
    /// in `unused`).
    pub passed_over: Vec<String>,
}

/// Every file the protocol's templates name: file → (stimulus id, labels), first naming kept.
fn named_files(protocol: &Protocol) -> Vec<(String, Vec<String>, BTreeMap<String, String>)> {
    let conditions: Vec<Option<&str>> = match &protocol.between {
        Some(b) => b.levels.iter().map(|l| Some(l.name.as_str())).collect(),
        None => vec![None],
    };
    let mut order: Vec<String> = Vec::new();
    let mut named: BTreeMap<String, (Vec<String>, BTreeMap<String, String>)> = BTreeMap::new();
    for set in protocol.stimulus_sets.iter().filter(|s| s.select.is_none()) {
        for trial in protocols::design::set_trials(protocol, set) {
            for condition in &conditions {
                let Some(file) = trial.stimulus_file(protocol, condition.unwrap_or("default"))
                else {
                    continue;
                };
                let entry = named.entry(file.clone()).or_insert_with(|| {
                    order.push(file.clone());
                    let mut labels = trial.levels.clone();
                    labels.insert("stimulus_set".into(), trial.stimulus_set.clone());
                    labels.insert("kind".into(), trial.kind.as_str().into());
                    if let (Some(between), Some(level)) = (&protocol.between, condition) {
                        labels.insert(between.name.clone(), (*level).to_owned());
                    }
                    (Vec::new(), labels)
                });
                if !entry.0.contains(&trial.stimulus_id) {
                    entry.0.push(trial.stimulus_id.clone());
                }
            }
        }
    }
    order
        .into_iter()
        .map(|file| {
            let (ids, labels) = named.remove(&file).unwrap_or_default();
            (file, ids, labels)
        })
        .collect()
}

/// Looks at the folder. `progress` is told each file as it is probed and hashed.
pub fn take(protocol: &Protocol, dir: &Path, progress: &mut dyn FnMut(&str)) -> Inventory {
    let mut inventory = Inventory::default();
    let everything = folder_files(dir);
    let mut used: BTreeSet<String> = BTreeSet::new();
    for (file, stimuli, labels) in named_files(protocol) {
        used.insert(file.clone());
        let sequence = protocols::model::is_image_sequence(&file);
        if !sequence && !dir.join(&file).is_file() {
            inventory.problems.push(Problem::Missing { file, stimuli });
            continue;
        }
        let stimulus_id = stimuli.first().cloned().unwrap_or_default();
        let frame_rate = labels
            .get("stimulus_set")
            .and_then(|id| protocol.stimulus_set(id))
            .and_then(|s| s.frame_rate);
        used.extend(look_at(
            dir,
            file,
            stimulus_id,
            labels,
            frame_rate,
            &mut inventory,
            progress,
        ));
    }
    let conditions: Vec<&str> = match &protocol.between {
        Some(b) => b.levels.iter().map(|l| l.name.as_str()).collect(),
        None => vec!["default"],
    };
    let mut passed_over = BTreeMap::new();
    for set in protocol.stimulus_sets.iter().filter(|s| s.select.is_some()) {
        for condition in &conditions {
            let selection = protocols::design::select_files(protocol, set, condition, &everything);
            let pattern = set
                .files
                .get(*condition)
                .or_else(|| set.files.get("default"))
                .map_or_else(String::new, |t| t.0.clone());
            for (cell, stimuli, found) in selection.short {
                inventory.problems.push(Problem::ShortCell {
                    set: set.id.clone(),
                    pattern: pattern.clone(),
                    cell,
                    stimuli,
                    found,
                });
            }
            for (cell, files) in selection.crowded {
                used.extend(files.iter().cloned());
                inventory.problems.push(Problem::CrowdedCell {
                    set: set.id.clone(),
                    cell,
                    per_cell: set.select.as_ref().map_or(1, |s| s.per_cell),
                    files,
                });
            }
            for (file, why) in selection.passed_over {
                passed_over.entry(file).or_insert(why);
            }
            for chosen in selection.selected {
                if !used.insert(chosen.file.clone()) {
                    continue; // the same file for another condition: listed once
                }
                let mut labels = chosen.fields;
                labels.insert("stimulus_set".into(), set.id.clone());
                labels.insert("kind".into(), set.kind.as_str().into());
                if let Some(between) = &protocol.between
                    && *condition != "default"
                    && set.files.contains_key(*condition)
                {
                    labels.insert(between.name.clone(), (*condition).to_owned());
                }
                look_at(
                    dir,
                    chosen.file,
                    chosen.stimulus_id,
                    labels,
                    set.frame_rate,
                    &mut inventory,
                    progress,
                );
            }
        }
    }
    let passed_over: BTreeMap<String, String> = passed_over
        .into_iter()
        .filter(|(file, _)| !used.contains(file))
        .collect();
    inventory.passed_over = passed_over
        .iter()
        .map(|(file, why)| format!("{file} ({why})"))
        .collect();
    inventory.unused = everything
        .into_iter()
        .filter(|f| !used.contains(f) && !passed_over.contains_key(f))
        .filter(|f| f != crate::stimuli::MANIFEST && !f.starts_with("tracks/"))
        .filter(|f| f != "contact-sheet.png")
        .collect();
    inventory
}

/// Probes and hashes one stimulus the protocol uses, into the inventory's entries or
/// problems; returns the frames of an image sequence (files of the folder it uses).
fn look_at(
    dir: &Path,
    file: String,
    stimulus_id: String,
    labels: BTreeMap<String, String>,
    frame_rate: Option<f64>,
    inventory: &mut Inventory,
    progress: &mut dyn FnMut(&str),
) -> Vec<String> {
    let path = dir.join(&file);
    progress(&file);
    let mut frames = Vec::new();
    if protocols::model::is_image_sequence(&file) {
        match crate::sequence::frames(&path) {
            Ok(files) => {
                frames = files
                    .iter()
                    .filter_map(|f| f.strip_prefix(dir).ok())
                    .map(|f| f.to_string_lossy().replace('\\', "/"))
                    .collect();
            }
            Err(message) => {
                inventory.problems.push(Problem::Unreadable {
                    message: strip_path(&message, &path),
                    file,
                });
                return frames;
            }
        }
    }
    let probed = match crate::media::kind_of(&file) {
        Some(crate::media::MediaKind::Image) => {
            crate::decode::decode_image_header(&path).map(|_| (1, None, None))
        }
        Some(crate::media::MediaKind::Clip) => {
            crate::stream::probe(&path, frame_rate).map(|info| {
                if info.has_audio {
                    inventory.with_audio.push(file.clone());
                }
                (info.frames, Some(info.fps), Some(info.duration_s))
            })
        }
        None => {
            inventory.problems.push(Problem::WrongKind {
                message: crate::media::refusal(&file),
                file,
            });
            return frames;
        }
    };
    let probed = probed.map_err(|e| strip_path(&e, &path));
    let hashed = crate::hash::sha256_stimulus(&path).map_err(|e| e.to_string());
    match (probed, hashed) {
        (Ok((frames, fps, duration_s)), Ok(sha256)) => {
            inventory.entries.push(StimulusEntry {
                stimulus_id,
                labels,
                file,
                sha256,
                frames,
                fps,
                duration_s,
                apex_frame: None,
                audio: None,
            });
        }
        (Err(message), _) | (_, Err(message)) => {
            inventory
                .problems
                .push(Problem::Unreadable { file, message });
        }
    }
    frames
}

/// A message without its leading `path: ` (the report names the file already).
fn strip_path(message: &str, path: &Path) -> String {
    let prefix = format!("{}: ", path.display());
    message.strip_prefix(&prefix).unwrap_or(message).to_owned()
}

/// Every file below `dir`, relative with `/`, sorted; unreadable folders and links to folders
/// are skipped (a link to a parent would loop; the named files are checked one by one anyway).
fn folder_files(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let mut stack: Vec<PathBuf> = vec![dir.to_path_buf()];
    while let Some(folder) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&folder) else {
            continue;
        };
        for entry in entries.flatten() {
            let path = entry.path();
            let Ok(kind) = entry.file_type() else {
                continue;
            };
            if kind.is_dir() {
                stack.push(path);
            } else if kind.is_symlink() && path.is_dir() {
                continue;
            } else if let Ok(relative) = path.strip_prefix(dir) {
                let parts: Vec<String> = relative
                    .components()
                    .map(|c| c.as_os_str().to_string_lossy().into_owned())
                    .collect();
                out.push(parts.join("/"));
            }
        }
    }
    out.sort();
    out
}

/// Writes `dir/manifest.json` for the inventory's entries (a temporary file renamed into
/// place, so a session never reads half a manifest). Refused while any named file has a
/// problem: a manifest vouches for every stimulus of the protocol.
pub fn write(protocol: &Protocol, dir: &Path, inventory: &Inventory) -> Result<PathBuf, String> {
    if !inventory.problems.is_empty() {
        return Err(format!(
            "{}: no manifest written: {} of the protocol's stimulus files have problems",
            dir.display(),
            inventory.problems.len()
        ));
    }
    let manifest = Manifest {
        format_version: MANIFEST_VERSION,
        study_id: protocol.study.id.clone(),
        protocol_sha256: protocol.sha256.clone(),
        generator: None,
        stimuli: inventory.entries.clone(),
    };
    let text = serde_json::to_string_pretty(&manifest).map_err(|e| e.to_string())?;
    let path = dir.join(crate::stimuli::MANIFEST);
    let temporary = dir.join(format!(".{}.partial", crate::stimuli::MANIFEST));
    std::fs::write(&temporary, text + "\n")
        .and_then(|()| std::fs::rename(&temporary, &path))
        .map_err(|e| {
            let _ = std::fs::remove_file(&temporary);
            format!("{}: cannot write: {e}", path.display())
        })?;
    Ok(path)
}
