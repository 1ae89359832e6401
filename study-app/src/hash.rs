//! Stimulus hashes as the manifest holds them: SHA-256 of a file, or of an image sequence's
//! frames' digests. One module, so a session's check, `study-app stimuli` and the simulator
//! hash a stimulus the same way.

use std::path::Path;

/// SHA-256 of a file, as lowercase hex (streamed: the file is never held whole).
pub fn sha256_file(path: &Path) -> std::io::Result<String> {
    protocols::hex_sha256_reader(std::fs::File::open(path)?)
}

/// A stimulus's SHA-256 as the manifest holds it: the file's, or an image sequence's
/// ([`sha256_sequence`]).
pub fn sha256_stimulus(path: &Path) -> std::io::Result<String> {
    if protocols::model::is_image_sequence(&path.to_string_lossy()) {
        sha256_sequence(path)
    } else {
        sha256_file(path)
    }
}

/// The sequence's SHA-256 for the manifest: of the frames' own SHA-256 digests (hex), one per
/// line in frame order — so a changed, added or removed frame changes it.
pub fn sha256_sequence(path: &Path) -> std::io::Result<String> {
    let files = crate::sequence::frames(path).map_err(std::io::Error::other)?;
    let mut digests = String::new();
    for file in &files {
        digests += &sha256_file(file)?;
        digests.push('\n');
    }
    protocols::hex_sha256_reader(digests.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sequence's hash changes with a changed or an added frame (its frames' bytes are all
    /// that count, so they need not be images here).
    #[test]
    fn a_changed_or_added_frame_changes_a_sequences_hash() {
        let dir = std::env::temp_dir().join(format!("mien-hash-sequence-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        for n in 1..=3 {
            std::fs::write(dir.join(format!("f_{n:04}.png")), [n]).expect("write");
        }
        let pattern = dir.join("f_####.png");
        let first = sha256_stimulus(&pattern).expect("hashes");
        assert_eq!(first, sha256_sequence(&pattern).expect("hashes"));
        std::fs::write(dir.join("f_0002.png"), [9]).expect("write");
        let changed = sha256_stimulus(&pattern).expect("hashes");
        assert_ne!(changed, first, "a changed frame changes the hash");
        std::fs::write(dir.join("f_0004.png"), [4]).expect("write");
        assert_ne!(
            sha256_stimulus(&pattern).expect("hashes"),
            changed,
            "an added frame changes the hash"
        );
        std::fs::remove_dir_all(&dir).expect("clean up");
    }
}
