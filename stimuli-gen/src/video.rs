//! H.264 MP4 clips: openh264 (Cisco's encoder, built from source) and muxide (a pure-Rust MP4
//! muxer). One coded frame per rendered frame, constant frame rate, yuv420p; with a
//! performance's voice, an AAC-LC track (`audio`) starting with the first frame.

use muxide::api::{AacProfile, AudioCodec, MuxerBuilder, VideoCodec};
use openh264::OpenH264API;
use openh264::encoder::{
    BitRate, Encoder, EncoderConfig, FrameRate, FrameType, IntraFramePeriod, RateControlMode,
};
use openh264::formats::{RgbSliceU8, YUVBuffer};

#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    #[error("H.264 encoder: {0}")]
    Encode(String),
    #[error("MP4 muxer: {0}")]
    Mux(String),
    #[error("frame {index} has {got} bytes; a {size}x{size} RGB frame has {expected}")]
    FrameSize {
        index: usize,
        got: usize,
        size: u32,
        expected: usize,
    },
}

/// Encodes RGB8 frames (`size`², even) to an MP4 in memory, with `audio` as its sound track.
pub fn encode_mp4(
    frames: &[Vec<u8>],
    size: u32,
    fps: f64,
    audio: Option<&crate::audio::AacTrack>,
) -> Result<Vec<u8>, VideoError> {
    let config = EncoderConfig::new()
        .bitrate(BitRate::from_bps(2_000_000))
        .max_frame_rate(FrameRate::from_hz(fps as f32))
        .rate_control_mode(RateControlMode::Off)
        .skip_frames(false)
        .intra_frame_period(IntraFramePeriod::from_num_frames(fps.round() as u32));
    let mut encoder = Encoder::with_api_config(OpenH264API::from_source(), config)
        .map_err(|e| VideoError::Encode(e.to_string()))?;
    let mut builder = MuxerBuilder::new(Vec::<u8>::new()).video(VideoCodec::H264, size, size, fps);
    if let Some(track) = audio {
        builder = builder.audio(
            AudioCodec::Aac(AacProfile::Lc),
            track.sample_rate,
            track.channels,
        );
    }
    let mut muxer = builder
        .build()
        .map_err(|e| VideoError::Mux(e.to_string()))?;
    // Sound frames are written as the video reaches them, interleaved.
    let mut sound = audio
        .map(|t| {
            let frame_s = crate::audio::AAC_FRAME as f64 / t.sample_rate as f64;
            t.frames
                .iter()
                .enumerate()
                .map(move |(k, f)| (k as f64 * frame_s, f))
        })
        .into_iter()
        .flatten()
        .peekable();
    let side = size as usize;
    let mut yuv = YUVBuffer::new(side, side);
    for (index, rgb) in frames.iter().enumerate() {
        let expected = side * side * 3;
        if rgb.len() != expected {
            return Err(VideoError::FrameSize {
                index,
                got: rgb.len(),
                size,
                expected,
            });
        }
        yuv.read_rgb8(RgbSliceU8::new(rgb, (side, side)));
        let bitstream = encoder
            .encode(&yuv)
            .map_err(|e| VideoError::Encode(e.to_string()))?;
        let keyframe = matches!(bitstream.frame_type(), FrameType::IDR | FrameType::I);
        let access_unit = bitstream.to_vec();
        if access_unit.is_empty() {
            return Err(VideoError::Encode(format!(
                "frame {index} produced no data"
            )));
        }
        let pts = index as f64 / fps;
        muxer
            .write_video(pts, &access_unit, keyframe)
            .map_err(|e| VideoError::Mux(e.to_string()))?;
        while let Some((at, frame)) = sound.next_if(|(at, _)| *at < pts + 1.0 / fps) {
            muxer
                .write_audio(at, frame)
                .map_err(|e| VideoError::Mux(e.to_string()))?;
        }
    }
    for (at, frame) in sound {
        muxer
            .write_audio(at, frame)
            .map_err(|e| VideoError::Mux(e.to_string()))?;
    }
    muxer
        .finish_in_place()
        .map_err(|e| VideoError::Mux(e.to_string()))?;
    Ok(muxer.into_writer())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Demuxes with the `mp4` crate and decodes with openh264 (no flush after each packet, so
    /// streams with reordered frames decode too).
    fn decode(mp4_bytes: &[u8]) -> (u32, u32, f64, Vec<Vec<u8>>) {
        use openh264::decoder::{Decoder, DecoderConfig, Flush};
        use openh264::formats::YUVSource;
        let size = mp4_bytes.len() as u64;
        let mut reader =
            mp4::Mp4Reader::read_header(std::io::Cursor::new(mp4_bytes.to_vec()), size).unwrap();
        let (id, w, h, n, fps, head) = {
            let (id, track) = reader.tracks().iter().next().unwrap();
            let mut head = Vec::new();
            for ps in [
                track.sequence_parameter_set().unwrap(),
                track.picture_parameter_set().unwrap(),
            ] {
                head.extend([0, 0, 0, 1]);
                head.extend_from_slice(ps);
            }
            (
                *id,
                track.width() as u32,
                track.height() as u32,
                track.sample_count(),
                track.frame_rate(),
                head,
            )
        };
        let config = DecoderConfig::new().flush_after_decode(Flush::NoFlush);
        let mut decoder = Decoder::with_api_config(OpenH264API::from_source(), config).unwrap();
        let mut frames = vec![];
        for i in 1..=n {
            let sample = reader.read_sample(id, i).unwrap().unwrap();
            let mut au = if i == 1 { head.clone() } else { vec![] };
            let mut b: &[u8] = &sample.bytes;
            while b.len() >= 4 {
                let l = u32::from_be_bytes([b[0], b[1], b[2], b[3]]) as usize;
                b = &b[4..];
                if l == 0 || l > b.len() {
                    break;
                }
                au.extend([0, 0, 0, 1]);
                au.extend_from_slice(&b[..l]);
                b = &b[l..];
            }
            if let Some(yuv) = decoder.decode(&au).unwrap() {
                let (dw, dh) = yuv.dimensions();
                let mut rgb = vec![0; dw * dh * 3];
                yuv.write_rgb8(&mut rgb);
                frames.push(rgb);
            }
        }
        for yuv in decoder.flush_remaining().unwrap() {
            let mut rgb = vec![0; (w * h * 3) as usize];
            yuv.write_rgb8(&mut rgb);
            frames.push(rgb);
        }
        (w, h, fps, frames)
    }

    #[test]
    fn clips_decode_to_the_frames_that_were_encoded() {
        let size = 64u32;
        let frames: Vec<Vec<u8>> = (0..30)
            .map(|f| {
                (0..size * size)
                    .flat_map(|i| {
                        let (x, y) = (i % size, i / size);
                        [((x + f * 2) * 3 % 256) as u8, (y * 4 % 256) as u8, 128]
                    })
                    .collect()
            })
            .collect();
        let mp4_bytes = encode_mp4(&frames, size, 24.0, None).unwrap();
        assert_eq!(
            mp4_bytes,
            encode_mp4(&frames, size, 24.0, None).unwrap(),
            "deterministic"
        );
        let (w, h, fps, decoded) = decode(&mp4_bytes);
        assert_eq!((w, h, fps), (size, size, 24.0));
        assert_eq!(decoded.len(), frames.len());
        for (a, b) in frames.iter().zip(&decoded) {
            let mean: f64 = a
                .iter()
                .zip(b)
                .map(|(x, y)| (*x as f64 - *y as f64).abs())
                .sum::<f64>()
                / a.len() as f64;
            assert!(mean < 12.0, "mean abs difference {mean}");
        }
    }

    #[test]
    fn a_wrong_sized_frame_is_refused() {
        let err = encode_mp4(&[vec![0; 10]], 16, 24.0, None).unwrap_err();
        assert!(matches!(err, VideoError::FrameSize { index: 0, .. }));
    }
}
