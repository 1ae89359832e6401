//! The stimuli manifest (`stimuli/<protocol>/manifest.json`): every rendered or imported
//! stimulus with its file and SHA-256, written by `stimuli-gen` and checked by `study-app`
//! before a session starts. Parsing only; hashing the files is the reader's job.

use std::collections::BTreeMap;
use std::path::{Component, Path};

use serde::{Deserialize, Serialize};

use crate::diagnostic::{Diagnostic, SourceMap};

/// The manifest format version this build reads.
pub const MANIFEST_VERSION: u32 = 1;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub format_version: u32,
    pub study_id: String,
    /// SHA-256 of the protocol file the stimuli were made for.
    pub protocol_sha256: String,
    /// What made the stimuli, for the methods section; absent for hand-made manifests.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generator: Option<Generator>,
    pub stimuli: Vec<StimulusEntry>,
}

/// The generator that rendered the stimuli and the settings that make the run reproducible.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Generator {
    pub name: String,
    pub version: String,
    /// Seed of the synthetic performances.
    pub seed: u64,
    /// Image side in pixels.
    pub size: u32,
    pub fps: f64,
    /// The graphics adapter, backend and driver (output is byte-identical only on the same one).
    pub renderer: String,
}

/// One stimulus file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StimulusEntry {
    /// The protocol's stimulus id (e.g. `mira_anger_nrt`).
    pub stimulus_id: String,
    /// Condition labels: factor → level, plus the media.
    #[serde(default)]
    pub labels: BTreeMap<String, String>,
    /// Relative to the manifest's folder; forward slashes.
    pub file: String,
    pub sha256: String,
    /// 1 for an image.
    pub frames: u32,
    pub fps: Option<f64>,
    pub duration_s: Option<f64>,
    pub apex_frame: Option<u32>,
    /// A clip's sound track, where the render muxed the performer's voice into it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub audio: Option<ClipAudio>,
}

/// The sound of a rendered clip: where it came from and how it is coded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClipAudio {
    /// The recording, as the render found it beside the performance.
    pub source: String,
    /// `aac-lc`.
    pub codec: String,
    pub sample_rate: u32,
    pub channels: u16,
    /// Where in the recording the clip's first frame is, and how long the span is (the
    /// clip's own duration).
    pub start_s: f64,
    pub duration_s: f64,
}

impl Manifest {
    /// Parses and checks a manifest; errors carry the file, line and column.
    pub fn parse(path: &Path, text: &str) -> Result<Self, Diagnostic> {
        let at = |line: usize, column: usize, message: String, help: Option<String>| Diagnostic {
            path: path.to_path_buf(),
            line,
            column,
            message,
            help,
        };
        let manifest: Manifest = serde_json::from_str(text).map_err(|e| {
            at(
                e.line(),
                e.column(),
                e.to_string(),
                Some(
                    "the manifest is written by stimuli-gen; regenerate it rather than editing it"
                        .into(),
                ),
            )
        })?;
        // Where a value sits in the text: the `nth` occurrence of it as a JSON string.
        let map = SourceMap::new(path, text);
        let place = |value: &str, nth: usize| -> (usize, usize) {
            let quoted = serde_json::to_string(value).unwrap_or_default();
            text.match_indices(&quoted)
                .nth(nth)
                .map_or((1, 1), |(offset, _)| map.line_column(offset))
        };
        if manifest.format_version != MANIFEST_VERSION {
            let (line, column) = place("format_version", 0);
            return Err(at(
                line,
                column,
                format!(
                    "unsupported manifest format_version {}; this Mien reads {MANIFEST_VERSION}",
                    manifest.format_version
                ),
                None,
            ));
        }
        let mut seen = BTreeMap::new();
        for (index, entry) in manifest.stimuli.iter().enumerate() {
            let escapes = Path::new(&entry.file).is_absolute()
                || Path::new(&entry.file)
                    .components()
                    .any(|c| !matches!(c, Component::Normal(_) | Component::CurDir));
            if escapes || entry.file.contains('\\') {
                let (line, column) = place(&entry.file, 0);
                return Err(at(
                    line,
                    column,
                    format!(
                        "stimuli[{index}].file `{}` leaves the stimulus folder",
                        entry.file
                    ),
                    Some("files are relative to the manifest, without `..`".into()),
                ));
            }
            if entry.sha256.len() != 64 || !entry.sha256.chars().all(|c| c.is_ascii_hexdigit()) {
                let (line, column) = place(&entry.sha256, 0);
                return Err(at(
                    line,
                    column,
                    format!("stimuli[{index}].sha256 is not a SHA-256 hex digest"),
                    None,
                ));
            }
            if let Some(previous) = seen.insert(entry.file.as_str(), index) {
                let (line, column) = place(&entry.file, 1);
                return Err(at(
                    line,
                    column,
                    format!(
                        "stimuli[{index}] repeats the file of stimuli[{previous}] ({})",
                        entry.file
                    ),
                    None,
                ));
            }
        }
        Ok(manifest)
    }

    pub fn entry_for_file(&self, file: &str) -> Option<&StimulusEntry> {
        self.stimuli.iter().find(|e| e.file == file)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn text(file: &str, sha: &str) -> String {
        format!(
            r#"{{"format_version":1,"study_id":"miencap","protocol_sha256":"ab","stimuli":[{{"stimulus_id":"x","file":"{file}","sha256":"{sha}","frames":1}}]}}"#
        )
    }

    #[test]
    fn a_good_manifest_parses() {
        let m =
            Manifest::parse(Path::new("m.json"), &text("images/x.png", &"a".repeat(64))).unwrap();
        assert_eq!(m.entry_for_file("images/x.png").unwrap().stimulus_id, "x");
    }

    #[test]
    fn bad_manifests_are_located_and_explained() {
        let bad = Manifest::parse(
            Path::new("m.json"),
            "{\n  \"format_version\": 1,\n  \"study\": 2\n}",
        )
        .unwrap_err();
        assert_eq!((bad.line, bad.path.to_str()), (3, Some("m.json")), "{bad}");
        assert!(
            Manifest::parse(Path::new("m.json"), &text("../x.png", &"a".repeat(64)))
                .unwrap_err()
                .message
                .contains("leaves the stimulus folder")
        );
        assert!(
            Manifest::parse(Path::new("m.json"), &text("x.png", "nothex"))
                .unwrap_err()
                .message
                .contains("SHA-256")
        );
    }
}
