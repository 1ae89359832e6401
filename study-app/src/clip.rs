//! Clip stimuli: H.264 MP4 — stimuli-gen's clips, or human videos such as RAVDESS — demuxed
//! with `mp4` and decoded with openh264.
//!
//! A clip is never held whole in memory. [`probe`] reads the container's header and decodes
//! the first picture (the session start runs it on every clip); [`decode_into`], the worker
//! of a [`crate::frames::ClipStream`], decodes from the file into a [`FrameQueue`] that holds
//! at most a quarter of a second of frames, and the runner takes each frame as it falls due.
//! Memory is therefore bounded by the queue, whatever the clip's length (a 1280 × 720 clip of
//! 60 s is 6.6 GB of RGBA frames).
//!
//! Decoding runs without a flush after each packet (`Flush::NoFlush`), so Main/High-profile
//! streams with B-frames decode in order (shared/notes/rendering-and-video.md §4).

use crate::frames::{ClipInfo, Frame, FrameQueue, MAX_CLIP_SIDE};
use std::fs::File;
use std::io::BufReader;
use std::path::Path;

use openh264::OpenH264API;
use openh264::decoder::{DecodedYUV, Decoder, DecoderConfig, Flush};
use openh264::formats::YUVSource;

/// The MP4's first H.264 track, ready to read samples from.
struct Demuxer {
    reader: mp4::Mp4Reader<BufReader<File>>,
    track_id: u32,
    samples: u32,
    /// SPS and PPS as Annex B, sent before the first sample of each pass.
    parameter_sets: Vec<u8>,
    info: ClipInfo,
}

impl Demuxer {
    fn open(path: &Path) -> Result<Demuxer, String> {
        let file = File::open(path).map_err(|e| e.to_string())?;
        let size = file.metadata().map_err(|e| e.to_string())?.len();
        let reader = mp4::Mp4Reader::read_header(BufReader::new(file), size).map_err(|e| {
            let text = e.to_string();
            // The mp4 crate reads ISO sound sample entries only; a QuickTime (MOV) sound
            // description stops it before the video track is reached. The session plays clips
            // silently, so the audio can go.
            if text.contains("mp4a") || text.contains("sowt") || text.contains("lpcm") {
                format!(
                    "not a readable MP4/MOV: its audio track is in a form the reader does not parse ({text}); the session plays clips silently, so drop the audio: `ffmpeg -i in.mov -an -c:v copy out.mov`"
                )
            } else {
                format!("not a readable MP4: {text}")
            }
        })?;
        let has_audio = reader
            .tracks()
            .values()
            .any(|t| matches!(t.track_type(), Ok(mp4::TrackType::Audio)));
        let (&track_id, track) = reader
            .tracks()
            .iter()
            .filter(|(_, t)| matches!(t.media_type(), Ok(mp4::MediaType::H264)))
            .min_by_key(|(id, _)| **id)
            .ok_or(
                "the MP4 has no H.264 video track (re-encode with `ffmpeg -i in -c:v libx264 -pix_fmt yuv420p out.mp4`)",
            )?;
        let mut parameter_sets = vec![];
        let sps = track
            .sequence_parameter_set()
            .map_err(|e| format!("the H.264 track has no sequence parameter set: {e}"))?;
        let pps = track
            .picture_parameter_set()
            .map_err(|e| format!("the H.264 track has no picture parameter set: {e}"))?;
        for ps in [sps, pps] {
            parameter_sets.extend_from_slice(&[0, 0, 0, 1]);
            parameter_sets.extend_from_slice(ps);
        }
        let format = sps_format(sps)?;
        let samples = track.sample_count();
        if samples == 0 {
            return Err("the video track has no frames".into());
        }
        // mp4's duration() divides by the timescale: a zero one would panic.
        let duration_s = if track.timescale() > 0 {
            track.duration().as_secs_f64()
        } else {
            0.0
        };
        // `read_sample` allocates what the sample table claims: a claim past the file's size is
        // refused before any frame is read.
        let stsz = &track.trak.mdia.minf.stbl.stsz;
        let largest = if stsz.sample_size > 0 {
            u64::from(stsz.sample_size)
        } else {
            stsz.sample_sizes.iter().copied().max().map_or(0, u64::from)
        };
        if largest > size {
            return Err(format!(
                "the sample table claims a frame of {largest} bytes in a file of {size}; the file is damaged (re-encode it)"
            ));
        }
        let (width, height) = (u32::from(track.width()), u32::from(track.height()));
        if width > MAX_CLIP_SIDE || height > MAX_CLIP_SIDE {
            return Err(format!(
                "the clip is {width} × {height} pixels; a stimulus clip has at most {MAX_CLIP_SIDE} pixels a side (scale it down: `ffmpeg -i in.mp4 -vf \"scale='min(1920,iw)':-2\" -c:v libx264 -pix_fmt yuv420p out.mp4`)"
            ));
        }
        let fps = if duration_s > 0.0 {
            f64::from(samples) / duration_s
        } else {
            24.0
        };
        let info = ClipInfo {
            codec: format,
            width,
            height,
            fps,
            frames: samples,
            duration_s,
            has_audio,
        };
        Ok(Demuxer {
            reader,
            track_id,
            samples,
            parameter_sets,
            info,
        })
    }

    /// Sample `i` (1-based) as Annex B; the parameter sets go before sample 1.
    fn sample(&mut self, i: u32) -> Result<Vec<u8>, String> {
        let sample = self
            .reader
            .read_sample(self.track_id, i)
            .map_err(|e| format!("frame {i}: {e}"))?
            .ok_or_else(|| format!("frame {i} is missing"))?;
        let mut unit = if i == 1 {
            self.parameter_sets.clone()
        } else {
            Vec::new()
        };
        annex_b(&sample.bytes, &mut unit).map_err(|e| format!("frame {i}: {e}"))?;
        Ok(unit)
    }
}

fn new_decoder() -> Result<Decoder, String> {
    let config = DecoderConfig::new().flush_after_decode(Flush::NoFlush);
    Decoder::with_api_config(OpenH264API::from_source(), config)
        .map_err(|e| format!("H.264 decoder: {e}"))
}

fn undecodable(i: u32, e: impl std::fmt::Display) -> String {
    format!(
        "frame {i} does not decode ({e}); re-encode the clip: `ffmpeg -i in.mp4 -c:v libx264 -pix_fmt yuv420p out.mp4`"
    )
}

fn to_rgba(yuv: &DecodedYUV<'_>) -> Result<(u32, u32, Vec<u8>), String> {
    let (w, h) = yuv.dimensions();
    if w as u64 > u64::from(MAX_CLIP_SIDE) || h as u64 > u64::from(MAX_CLIP_SIDE) {
        return Err(format!(
            "a decoded frame is {w} × {h} pixels; a stimulus clip has at most {MAX_CLIP_SIDE} a side"
        ));
    }
    let mut out = vec![0; w * h * 4];
    yuv.write_rgba8(&mut out);
    Ok((w as u32, h as u32, out))
}

/// Checks that a clip will play and says what it is: the container, the H.264 track's format
/// (4:2:0, 8-bit), its size against [`MAX_CLIP_SIDE`], and its first picture decoding — without
/// decoding the rest. Run on every clip of a session before it starts.
pub fn probe(path: &Path) -> Result<ClipInfo, String> {
    let mut demuxer = Demuxer::open(path)?;
    let mut decoder = new_decoder()?;
    // The decoder holds pictures back for reordering: feed samples until one comes out (a
    // B-frame stream's first picture appears within its reorder depth, at most 16).
    for i in 1..=demuxer.samples.min(17) {
        let unit = demuxer.sample(i)?;
        if let Some(yuv) = decoder.decode(&unit).map_err(|e| undecodable(i, e))? {
            to_rgba(&yuv)?;
            return Ok(demuxer.info);
        }
    }
    let remaining = decoder
        .flush_remaining()
        .map_err(|e| format!("H.264 decoder: {e}"))?;
    match remaining.first() {
        Some(yuv) => {
            to_rgba(yuv)?;
            Ok(demuxer.info)
        }
        None => Err("no frame decoded".into()),
    }
}

/// The worker thread's loop: every picture of the clip in presentation order, pushed into
/// `queue` (waiting while it is full), once or — `looping` — again and again. Returns when the
/// clip ends, the consumer closes the queue, or a frame does not decode.
pub fn decode_into(path: &Path, looping: bool, queue: &FrameQueue) -> Result<(), String> {
    let mut demuxer = Demuxer::open(path)?;
    let mut index = 0u64;
    loop {
        let first_of_pass = index;
        // A fresh decoder per pass: the reorder buffer starts empty at sample 1's IDR frame.
        let mut decoder = new_decoder()?;
        let push = |yuv: &DecodedYUV<'_>, index: &mut u64| -> Result<bool, String> {
            let (width, height, rgba) = to_rgba(yuv)?;
            let frame = Frame {
                index: *index,
                width,
                height,
                rgba,
            };
            *index += 1;
            Ok(queue.push(frame))
        };
        for i in 1..=demuxer.samples {
            let unit = demuxer.sample(i)?;
            if let Some(yuv) = decoder.decode(&unit).map_err(|e| undecodable(i, e))?
                && !push(&yuv, &mut index)?
            {
                return Ok(());
            }
        }
        for yuv in decoder
            .flush_remaining()
            .map_err(|e| format!("H.264 decoder: {e}"))?
        {
            if !push(&yuv, &mut index)? {
                return Ok(());
            }
        }
        if index == first_of_pass {
            return Err("no frame decoded".into());
        }
        if !looping {
            return Ok(());
        }
    }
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

/// The profile, chroma format and bit depth of an H.264 sequence parameter set (ITU-T H.264
/// §7.3.2.1.1), so a 4:2:2/4:4:4 or 10-bit clip (openh264 decodes 8-bit 4:2:0 only) is refused
/// with the conversion before any frame is decoded. Hand-written: four fields of one header;
/// a crate for the whole bitstream syntax would be heavier than these lines.
fn sps_format(sps: &[u8]) -> Result<String, String> {
    // Emulation-prevention bytes (00 00 03) are removed before reading bits.
    let mut rbsp = Vec::with_capacity(sps.len());
    let mut zeros = 0;
    for &b in sps.iter().skip(1) {
        if zeros >= 2 && b == 3 {
            zeros = 0;
            continue;
        }
        zeros = if b == 0 { zeros + 1 } else { 0 };
        rbsp.push(b);
    }
    let mut bits = Bits { data: &rbsp, at: 0 };
    let truncated = || "the H.264 sequence parameter set is truncated".to_string();
    let profile = bits.fixed(8).ok_or_else(truncated)?;
    bits.fixed(16).ok_or_else(truncated)?; // constraint flags, level
    bits.exp_golomb().ok_or_else(truncated)?; // seq_parameter_set_id
    let (mut chroma, mut depth) = (1, 8);
    if [100, 110, 122, 244, 44, 83, 86, 118, 128, 138, 139, 134, 135].contains(&profile) {
        let invalid = || "the H.264 sequence parameter set is invalid".to_string();
        chroma = bits.exp_golomb().ok_or_else(truncated)?;
        if chroma > 3 {
            return Err(invalid());
        }
        if chroma == 3 {
            bits.fixed(1).ok_or_else(truncated)?; // separate_colour_plane_flag
        }
        // bit_depth_luma_minus8 and bit_depth_chroma_minus8 lie in 0..=6 (§7.4.2.1.1).
        let luma = bits.exp_golomb().ok_or_else(truncated)?;
        let chroma_depth = bits.exp_golomb().ok_or_else(truncated)?;
        if luma > 6 || chroma_depth > 6 {
            return Err(invalid());
        }
        depth = 8 + luma.max(chroma_depth);
    }
    let profile_name = match profile {
        66 => "Baseline",
        77 => "Main",
        88 => "Extended",
        100 => "High",
        110 => "High 10",
        122 => "High 4:2:2",
        244 => "High 4:4:4",
        _ => "profile",
    };
    let chroma_name = match chroma {
        0 => "4:0:0",
        1 => "4:2:0",
        2 => "4:2:2",
        _ => "4:4:4",
    };
    let codec = format!("H.264 {profile_name} ({profile}) {chroma_name} {depth}-bit");
    if chroma != 1 || depth != 8 {
        return Err(format!(
            "the clip is {codec}; the study app plays 8-bit 4:2:0 H.264 — convert it: `ffmpeg -i in.mp4 -c:v libx264 -pix_fmt yuv420p -c:a copy out.mp4`"
        ));
    }
    Ok(codec)
}

/// A most-significant-bit-first reader over an RBSP.
struct Bits<'a> {
    data: &'a [u8],
    at: usize,
}

impl Bits<'_> {
    fn bit(&mut self) -> Option<u32> {
        let byte = self.data.get(self.at / 8)?;
        let bit = (byte >> (7 - self.at % 8)) & 1;
        self.at += 1;
        Some(u32::from(bit))
    }

    fn fixed(&mut self, n: u32) -> Option<u32> {
        (0..n).try_fold(0, |acc, _| Some((acc << 1) | self.bit()?))
    }

    /// ue(v): leading zeros, a one, then as many bits.
    fn exp_golomb(&mut self) -> Option<u32> {
        let mut zeros = 0;
        while self.bit()? == 0 {
            zeros += 1;
            if zeros > 31 {
                return None;
            }
        }
        Some((1u32 << zeros) - 1 + self.fixed(zeros)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::ClipStream;

    const BFRAMES: &str = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/bframes-64x64-24fps.mp4"
    );

    /// The test clip streamed as a session streams it.
    fn stream(info: ClipInfo, looping: bool) -> ClipStream {
        ClipStream::spawn(info, move |queue| {
            decode_into(Path::new(BFRAMES), looping, queue)
        })
        .unwrap()
    }

    /// Every frame of a stream, taken from the queue in order.
    fn drain(stream: &ClipStream, frames: usize) -> Vec<Frame> {
        let mut out = Vec::new();
        let started = std::time::Instant::now();
        while out.len() < frames {
            match stream.queue().pop() {
                Some(frame) => out.push(frame),
                None => {
                    if let Some(Err(e)) = stream.queue().finished() {
                        panic!("decoding failed: {e}");
                    }
                    assert!(started.elapsed().as_secs() < 30, "the decoder stalled");
                    std::thread::yield_now();
                }
            }
        }
        out
    }

    fn mean_red(frame: &Frame) -> f64 {
        frame.rgba.chunks(4).map(|p| f64::from(p[0])).sum::<f64>()
            / f64::from(frame.width * frame.height)
    }

    /// A real-world-style stream (made by ffmpeg/libx264, High profile, 3 B-frames between
    /// P-frames; tests/data/make_bframes.sh): probed from its header and first picture, then
    /// streamed, every frame comes out in presentation order.
    #[test]
    fn a_b_frame_stream_is_probed_and_streams_in_presentation_order() {
        let info = probe(Path::new(BFRAMES)).unwrap();
        assert_eq!((info.width, info.height, info.frames), (64, 64, 24));
        assert!((info.fps - 24.0).abs() < 1e-6, "{}", info.fps);
        assert!((info.duration_s - 1.0).abs() < 1e-6, "{}", info.duration_s);
        assert_eq!(info.codec, "H.264 High (100) 4:2:0 8-bit");
        assert!(!info.has_audio);
        let stream = stream(info, false);
        let frames = drain(&stream, 24);
        let brightness: Vec<f64> = frames.iter().map(mean_red).collect();
        for (n, pair) in brightness.windows(2).enumerate() {
            // Each source frame is 9 grey levels brighter than the one before.
            assert!(
                (pair[1] - pair[0] - 9.0 * 255.0 / 219.0).abs() < 3.0,
                "frames {n} and {} out of order: {brightness:?}",
                n + 1
            );
        }
        assert_eq!(
            frames.iter().map(|f| f.index).collect::<Vec<_>>(),
            (0..24).collect::<Vec<_>>()
        );
        // The clip ends: nothing more comes, and the producer says it finished.
        let started = std::time::Instant::now();
        while stream.queue().finished().is_none() {
            assert!(started.elapsed().as_secs() < 30);
            std::thread::yield_now();
        }
        assert_eq!(stream.queue().finished(), Some(Ok(())));
        assert!(stream.queue().pop().is_none());
    }

    /// The bound holds whatever the consumer does: a consumer that never takes a frame leaves
    /// the decoder waiting at the queue's capacity, and one that takes frames slowly never
    /// sees more than it either. A looping clip goes on past its end without a gap: frame 24 is
    /// picture 0 again.
    #[test]
    fn the_decoder_never_runs_more_than_its_bound_ahead() {
        let info = probe(Path::new(BFRAMES)).unwrap();
        assert_eq!(info.queue_frames(), 6, "a quarter of a second at 24 fps");
        let stream = stream(info, true);
        let started = std::time::Instant::now();
        while stream.queue().len() < stream.queue().capacity() {
            assert!(started.elapsed().as_secs() < 30, "the decoder stalled");
            std::thread::yield_now();
        }
        // The decoder is now blocked; give it every chance to overrun.
        std::thread::sleep(std::time::Duration::from_millis(50));
        assert_eq!(stream.queue().len(), 6);
        let frames = drain(&stream, 60);
        assert_eq!(stream.queue().high_water(), 6);
        assert_eq!(
            frames.iter().map(|f| f.index).collect::<Vec<_>>(),
            (0..60).collect::<Vec<_>>()
        );
        for (k, (first, again)) in frames.iter().zip(&frames[24..]).enumerate() {
            assert_eq!(first.rgba, again.rgba, "frame {k} and the next pass's");
        }
        assert!(stream.queue().high_water() <= stream.queue().capacity());
    }

    #[test]
    fn sequence_parameter_sets_are_read_for_format() {
        // x264's High profile SPS of the test clip (00 00 03 emulation bytes none here).
        let mut demuxer = Demuxer::open(Path::new(BFRAMES)).unwrap();
        assert!(demuxer.sample(1).unwrap().starts_with(&[0, 0, 0, 1, 0x67]));
        // High 4:4:4 Predictive (244), chroma_format_idc 3, 8-bit: refused with the fix.
        // Bits after the id: ue(3) = 00100, separate_colour_plane 0, ue(0), ue(0) = 1 1.
        let sps_444 = [0x67, 244, 0, 30, 0b1001_0001, 0b1000_0000];
        let error = sps_format(&sps_444).unwrap_err();
        assert!(
            error.contains("4:4:4") && error.contains("-pix_fmt yuv420p"),
            "{error}"
        );
        // High 10 (110), 4:2:0, bit depth 10: ue(1) = 010, ue(2) = 011.
        let sps_10 = [0x67, 110, 0, 30, 0b1010_0110, 0b1000_0000];
        let error = sps_format(&sps_10).unwrap_err();
        assert!(error.contains("10-bit"), "{error}");
        assert_eq!(
            sps_format(&[0x67, 66, 0, 30, 0b1000_0000]).unwrap(),
            "H.264 Baseline (66) 4:2:0 8-bit"
        );
        assert!(sps_format(&[0x67, 100]).is_err());
        // chroma_format_idc 4 and bit_depth_luma_minus8 7 are outside the standard's ranges.
        assert!(
            sps_format(&[0x67, 100, 0, 30, 0b1001_0100, 0])
                .unwrap_err()
                .contains("invalid")
        );
        assert!(
            sps_format(&[0x67, 100, 0, 30, 0b1010_0001, 0b0001_0000])
                .unwrap_err()
                .contains("invalid")
        );
    }

    /// Clips the app cannot show are refused by the probe, from their headers, with what they
    /// are and the command that fixes them (tests/data/make_refused_clips.sh).
    #[test]
    fn clips_too_wide_or_not_8_bit_4_2_0_are_refused_with_the_fix() {
        let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
        let wide = probe(&data.join("wide-4112x16.mp4")).unwrap_err();
        assert!(
            wide.contains("the clip is 4112 × 16 pixels")
                && wide.contains("at most 4096 pixels a side")
                && wide.contains("scale="),
            "{wide}"
        );
        let chroma = probe(&data.join("yuv444-32x32.mp4")).unwrap_err();
        assert!(
            chroma.contains("4:4:4") && chroma.contains("-pix_fmt yuv420p"),
            "{chroma}"
        );
        let deep = probe(&data.join("yuv420p10-32x32.mp4")).unwrap_err();
        assert!(
            deep.contains("High 10 (110) 4:2:0 10-bit") && deep.contains("-pix_fmt yuv420p"),
            "{deep}"
        );
    }

    #[test]
    fn malformed_files_are_explained() {
        let dir = std::env::temp_dir().join(format!("mien-clip-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let bad = dir.join("bad.mp4");
        std::fs::write(&bad, b"not an mp4").unwrap();
        assert!(probe(&bad).unwrap_err().contains("not a readable MP4"));
        std::fs::remove_dir_all(&dir).unwrap();
        let mut out = vec![];
        assert!(
            annex_b(&[0, 0, 0, 9, 1, 2], &mut out)
                .unwrap_err()
                .contains("claims 9 bytes")
        );
    }

    fn data(name: &str) -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/data")
            .join(name)
    }

    /// A QuickTime MOV of H.264 probes as an MP4 does.
    #[test]
    fn a_mov_clip_is_probed() {
        let info = probe(&data("clip-64x48.mov")).expect("probes");
        assert_eq!((info.width, info.height, info.frames), (64, 48, 12));
        assert!((info.fps - 24.0).abs() < 1e-9, "{info:?}");
        assert!(!info.has_audio);
        // QuickTime's own sound description (AAC in MOV, as cameras write it) is beyond the
        // mp4 crate: refused with the command that drops the audio, which the session would
        // not play anyway.
        let with_audio = probe(&data("clip-audio-64x48.mov")).expect_err("refused");
        assert!(
            with_audio.contains("ffmpeg -i in.mov -an -c:v copy out.mov"),
            "{with_audio}"
        );
        let mp4 = probe(&data("clip-audio-64x48.mp4")).expect("probes");
        assert!(mp4.has_audio && mp4.frames == 12, "{mp4:?}");
    }
}
