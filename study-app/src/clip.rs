//! Clip stimuli: H.264 MP4 — stimuli-gen's clips, or human videos such as RAVDESS — demuxed
//! with `mp4` and decoded with openh264. Decoding runs without a flush after each packet
//! (`Flush::NoFlush`), so Main/High-profile streams with B-frames decode in order
//! (shared/notes/rendering-and-video.md §4).

use openh264::OpenH264API;
use openh264::decoder::{Decoder, DecoderConfig, Flush};
use openh264::formats::YUVSource;

/// A decoded clip: RGBA frames in presentation order.
#[derive(Debug, Clone)]
pub struct Clip {
    pub fps: f64,
    pub width: u32,
    pub height: u32,
    pub frames: Vec<Vec<u8>>,
}

/// Appends an AVCC sample's NAL units (4-byte big-endian lengths) as Annex B.
fn annex_b(sample: &[u8], out: &mut Vec<u8>) -> Result<(), String> {
    let mut rest = sample;
    while !rest.is_empty() {
        if rest.len() < 4 {
            return Err("a sample ends inside a NAL length".into());
        }
        let len = u32::from_be_bytes([rest[0], rest[1], rest[2], rest[3]]) as usize;
        rest = &rest[4..];
        if len == 0 || len > rest.len() {
            return Err(format!(
                "a NAL unit claims {len} bytes, {} remain",
                rest.len()
            ));
        }
        out.extend_from_slice(&[0, 0, 0, 1]);
        out.extend_from_slice(&rest[..len]);
        rest = &rest[len..];
    }
    Ok(())
}

/// Decodes the first H.264 track of an MP4. Errors say what is wrong with the file.
pub fn decode(bytes: &[u8]) -> Result<Clip, String> {
    decode_frames(bytes, None)
}

/// Checks that a clip will play: its container, its H.264 track and its first frame decode.
/// Cheap enough to run on every clip of a session before it starts.
pub fn probe(bytes: &[u8]) -> Result<(), String> {
    decode_frames(bytes, Some(1)).map(|_| ())
}

fn decode_frames(bytes: &[u8], limit: Option<u32>) -> Result<Clip, String> {
    let size = bytes.len() as u64;
    let mut reader = mp4::Mp4Reader::read_header(std::io::Cursor::new(bytes), size)
        .map_err(|e| format!("not a readable MP4: {e}"))?;
    let (track_id, samples, duration, mut head) = {
        let (id, track) = reader
            .tracks()
            .iter()
            .find(|(_, t)| matches!(t.media_type(), Ok(mp4::MediaType::H264)))
            .ok_or(
                "the MP4 has no H.264 video track (re-encode with -c:v libx264 -pix_fmt yuv420p)",
            )?;
        let mut head = vec![];
        for ps in [
            track.sequence_parameter_set(),
            track.picture_parameter_set(),
        ] {
            let ps = ps.map_err(|e| format!("the H.264 track has no parameter sets: {e}"))?;
            head.extend_from_slice(&[0, 0, 0, 1]);
            head.extend_from_slice(ps);
        }
        (
            *id,
            track.sample_count(),
            track.duration().as_secs_f64(),
            head,
        )
    };
    if samples == 0 {
        return Err("the video track has no frames".into());
    }
    let config = DecoderConfig::new().flush_after_decode(Flush::NoFlush);
    let mut decoder = Decoder::with_api_config(OpenH264API::from_source(), config)
        .map_err(|e| format!("H.264 decoder: {e}"))?;
    let mut frames = vec![];
    let mut dims = (0u32, 0u32);
    let mut keep = |yuv: &openh264::decoder::DecodedYUV<'_>, frames: &mut Vec<Vec<u8>>| {
        let (w, h) = yuv.dimensions();
        dims = (w as u32, h as u32);
        let mut rgba = vec![0; w * h * 4];
        yuv.write_rgba8(&mut rgba);
        frames.push(rgba);
    };
    let last = limit.map_or(samples, |l| l.min(samples));
    for i in 1..=last {
        let sample = reader
            .read_sample(track_id, i)
            .map_err(|e| format!("frame {i}: {e}"))?
            .ok_or_else(|| format!("frame {i} is missing"))?;
        let mut unit = std::mem::take(&mut head);
        annex_b(&sample.bytes, &mut unit).map_err(|e| format!("frame {i}: {e}"))?;
        match decoder.decode(&unit) {
            Ok(Some(yuv)) => keep(&yuv, &mut frames),
            Ok(None) => {}
            Err(e) => {
                return Err(format!(
                    "frame {i} does not decode ({e}); 4:4:4 and 10-bit H.264 are not supported — re-encode with -pix_fmt yuv420p"
                ));
            }
        }
    }
    for yuv in decoder
        .flush_remaining()
        .map_err(|e| format!("H.264 decoder: {e}"))?
    {
        keep(&yuv, &mut frames);
    }
    // A probe may see no picture yet: the decoder holds frames back for reordering.
    if frames.is_empty() && limit.is_none() {
        return Err("no frame decoded".into());
    }
    let fps = if duration > 0.0 {
        samples as f64 / duration
    } else {
        24.0
    };
    Ok(Clip {
        fps,
        width: dims.0,
        height: dims.1,
        frames,
    })
}

/// Which frame of a clip playing since `onset_s` is due at `now_s` (held on the last).
pub fn frame_due(clip_frames: usize, fps: f64, onset_s: f64, now_s: f64) -> usize {
    let elapsed = (now_s - onset_s).max(0.0);
    ((elapsed * fps).floor() as usize).min(clip_frames.saturating_sub(1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_due_at_the_clip_rate_and_held_at_the_end() {
        assert_eq!(frame_due(84, 24.0, 10.0, 10.0), 0);
        assert_eq!(frame_due(84, 24.0, 10.0, 10.0 + 1.0 / 24.0 + 1e-9), 1);
        assert_eq!(frame_due(84, 24.0, 10.0, 13.4), 81);
        assert_eq!(frame_due(84, 24.0, 10.0, 99.0), 83);
        assert_eq!(frame_due(84, 24.0, 10.0, 9.0), 0);
    }

    /// A real-world-style stream (made by ffmpeg/libx264, High profile, 3 B-frames between
    /// P-frames; tests/data/make_bframes.sh): every frame comes out, in presentation order.
    #[test]
    fn a_b_frame_stream_decodes_in_presentation_order() {
        let clip = decode(include_bytes!("../tests/data/bframes-64x64-24fps.mp4")).unwrap();
        assert_eq!((clip.width, clip.height, clip.frames.len()), (64, 64, 24));
        assert!((clip.fps - 24.0).abs() < 1e-6, "{}", clip.fps);
        let brightness: Vec<f64> = clip
            .frames
            .iter()
            .map(|rgba| rgba.chunks(4).map(|p| f64::from(p[0])).sum::<f64>() / (64.0 * 64.0))
            .collect();
        for (n, pair) in brightness.windows(2).enumerate() {
            // Each source frame is 9 grey levels brighter than the one before.
            assert!(
                (pair[1] - pair[0] - 9.0 * 255.0 / 219.0).abs() < 3.0,
                "frames {n} and {} out of order: {brightness:?}",
                n + 1
            );
        }
        assert!(probe(include_bytes!("../tests/data/bframes-64x64-24fps.mp4")).is_ok());
    }

    #[test]
    fn malformed_files_are_explained() {
        assert!(
            decode(b"not an mp4")
                .unwrap_err()
                .contains("not a readable MP4")
        );
        let mut out = vec![];
        assert!(
            annex_b(&[0, 0, 0, 9, 1, 2], &mut out)
                .unwrap_err()
                .contains("claims 9 bytes")
        );
    }
}
