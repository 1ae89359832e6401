//! A clip stimulus of either kind — an H.264 file ([`crate::clip`]) or an image sequence
//! ([`crate::sequence`]) — probed before a session starts and streamed during its trial.

use std::path::Path;

use crate::frames::{ClipInfo, ClipStream};

/// [`crate::clip::probe`] for any clip stimulus: an image sequence (at `frame_rate`, its set's) or a file.
pub fn probe(path: &Path, frame_rate: Option<f64>) -> Result<ClipInfo, String> {
    if protocols::model::is_image_sequence(&path.to_string_lossy()) {
        let fps = frame_rate.ok_or_else(|| {
            format!(
                "{}: an image sequence, but its stimulus set has no frame_rate",
                path.display()
            )
        })?;
        crate::sequence::probe(path, fps)
    } else {
        crate::clip::probe(path)
    }
}

/// Starts decoding `path` (already probed as `info`) on a worker thread; `looping` decodes it
/// again and again, without a gap between passes.
pub fn start(path: &Path, info: ClipInfo, looping: bool) -> Result<ClipStream, String> {
    let path = path.to_path_buf();
    ClipStream::spawn(info, move |queue| {
        if protocols::model::is_image_sequence(&path.to_string_lossy()) {
            crate::sequence::decode_into(&path, looping, queue)
        } else {
            crate::clip::decode_into(&path, looping, queue)
        }
    })
}
