//! A performance's voice: the recording beside a performance file (`take.wav`, or the audio
//! track of the take's video, `take.mov`/`take.mp4`), decoded with Symphonia (WAV, AAC in
//! MP4/MOV), and the span a clip shows encoded as AAC-LC with the Fraunhofer FDK AAC
//! encoder (the `fdk-aac` crate, built from its bundled source), as ADTS frames for the MP4
//! muxer. No ffmpeg at run time.
//!
//! Sync: the recording is taken to start with the performance's first frame (as Live Link
//! Face writes a take's CSV, video and audio). The encoder's delay (its `nDelay`: lookahead
//! and filter bank) is undone by feeding it that many samples of silence rounded up to a whole
//! AAC frame and dropping the frames they fill, so the decoded clip's sample `s` is the
//! recording's sample `start + s`, and the track covers the video to within one AAC frame
//! (1024 samples, 21 ms at 48 kHz).

use std::path::{Path, PathBuf};

use protocols::Diagnostic;

/// The extensions a performance's recording may have, in the order they are looked for.
pub const RECORDING_EXTENSIONS: [&str; 3] = ["wav", "mov", "mp4"];

/// Samples of a decoded recording: 16-bit, interleaved.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    pub path: PathBuf,
    pub sample_rate: u32,
    pub channels: u16,
    pub samples: Vec<i16>,
}

impl Recording {
    /// The sound of a clip of the performance's first `duration_s` seconds.
    pub fn clip_track(&self, duration_s: f64) -> anyhow::Result<AacTrack> {
        encode_span(self, 0.0, duration_s)
            .map_err(|e| anyhow::anyhow!("{}: {e}", self.path.display()))
    }

    /// What the manifest says of that clip's sound.
    pub fn clip_audio(&self, duration_s: f64) -> protocols::manifest::ClipAudio {
        protocols::manifest::ClipAudio {
            source: self.path.display().to_string(),
            codec: "aac-lc".into(),
            sample_rate: self.sample_rate,
            channels: self.channels,
            start_s: 0.0,
            duration_s,
        }
    }
}

/// The voice recorded with a performance file (`beside` it), as much as `span_s` seconds of
/// clip show; `None` where there is no recording.
pub fn voice_of(
    performance: &Path,
    span_s: f64,
) -> Result<Option<std::sync::Arc<Recording>>, Diagnostic> {
    match beside(performance) {
        Some(recording) => Ok(Some(std::sync::Arc::new(read(&recording, span_s)?))),
        None => Ok(None),
    }
}

/// A clip's sound as AAC-LC: one ADTS frame per 1024 samples per channel.
#[derive(Debug, Clone, PartialEq)]
pub struct AacTrack {
    pub sample_rate: u32,
    pub channels: u16,
    pub frames: Vec<Vec<u8>>,
}

/// Samples per channel in one AAC-LC frame.
pub const AAC_FRAME: usize = 1024;

/// The recording beside a performance file (same stem), if there is one.
pub fn beside(performance: &Path) -> Option<PathBuf> {
    RECORDING_EXTENSIONS
        .iter()
        .map(|ext| performance.with_extension(ext))
        .find(|p| p.is_file())
}

/// Decodes the first audio track of a recording, at most `max_s` seconds of it.
pub fn read(path: &Path, max_s: f64) -> Result<Recording, Diagnostic> {
    use symphonia::core::audio::SampleBuffer;
    use symphonia::core::codecs::DecoderOptions;
    use symphonia::core::errors::Error;
    let fail = |message: String| {
        Diagnostic {
        path: path.to_path_buf(),
        line: 1,
        column: 1,
        message,
        help: Some(
            "give the performance's sound as a WAV (PCM) or an MP4/MOV with an AAC track, with the performance's name".into(),
        ),
    }
    };
    let file = std::fs::File::open(path)
        .map_err(|e| fail(format!("cannot open the performance's recording: {e}")))?;
    let stream = symphonia::core::io::MediaSourceStream::new(Box::new(file), Default::default());
    let mut hint = symphonia::core::probe::Hint::new();
    if let Some(ext) = path.extension().and_then(|e| e.to_str()) {
        hint.with_extension(ext);
    }
    let probed = symphonia::default::get_probe()
        .format(&hint, stream, &Default::default(), &Default::default())
        .map_err(|e| fail(format!("the recording cannot be read: {e}")))?;
    let mut format = probed.format;
    // The first track with a sample rate and a codec Symphonia decodes (a take's video track
    // has neither); its channels, where the container does not give them, come with the
    // first decoded packet.
    let track = format
        .tracks()
        .iter()
        .find(|t| {
            t.codec_params.sample_rate.is_some()
                && t.codec_params.codec != symphonia::core::codecs::CODEC_TYPE_NULL
        })
        .ok_or_else(|| fail("the recording has no audio track".into()))?;
    let (track_id, sample_rate) = (track.id, track.codec_params.sample_rate.unwrap_or(0));
    let mut channels = track.codec_params.channels.map_or(0, |c| c.count() as u16);
    let mut decoder = symphonia::default::get_codecs()
        .make(&track.codec_params, &DecoderOptions::default())
        .map_err(|e| fail(format!("the recording's codec is not read: {e}")))?;
    let mut samples: Vec<i16> = Vec::new();
    let seconds_read = |samples: &Vec<i16>, channels: u16| {
        samples.len() as f64 / (channels.max(1) as f64 * sample_rate.max(1) as f64)
    };
    while channels == 0 || seconds_read(&samples, channels) < max_s {
        let packet = match format.next_packet() {
            Ok(p) => p,
            Err(Error::IoError(e)) if e.kind() == std::io::ErrorKind::UnexpectedEof => break,
            Err(e) => return Err(fail(format!("the recording cannot be read: {e}"))),
        };
        if packet.track_id() != track_id {
            continue;
        }
        let decoded = match decoder.decode(&packet) {
            Ok(d) => d,
            // A damaged packet is skipped, as players do.
            Err(Error::DecodeError(_)) => continue,
            Err(e) => return Err(fail(format!("the recording cannot be decoded: {e}"))),
        };
        channels = decoded.spec().channels.count() as u16;
        let mut buffer = SampleBuffer::<i16>::new(decoded.capacity() as u64, *decoded.spec());
        buffer.copy_interleaved_ref(decoded);
        samples.extend_from_slice(buffer.samples());
    }
    if !(1..=2).contains(&channels) || sample_rate == 0 {
        return Err(fail(format!(
            "the recording has {channels} channels at {sample_rate} Hz; a clip's sound is mono or stereo"
        )));
    }
    let wanted = (max_s.max(0.0) * sample_rate as f64).ceil() as usize * channels as usize;
    samples.truncate(wanted);
    Ok(Recording {
        path: path.to_path_buf(),
        sample_rate,
        channels,
        samples,
    })
}

/// The span `[start_s, start_s + duration_s)` of a recording as AAC-LC, silence where the
/// recording is shorter; `frames` covers the span to within one AAC frame.
pub fn encode_span(
    recording: &Recording,
    start_s: f64,
    duration_s: f64,
) -> Result<AacTrack, String> {
    use fdk_aac::enc::{AudioObjectType, BitRate, ChannelMode, Encoder, EncoderParams, Transport};
    let channels = recording.channels as usize;
    let encoder = Encoder::new(EncoderParams {
        bit_rate: BitRate::Cbr(96_000 * channels as u32),
        sample_rate: recording.sample_rate,
        transport: Transport::Adts,
        channels: if channels == 1 {
            ChannelMode::Mono
        } else {
            ChannelMode::Stereo
        },
        audio_object_type: AudioObjectType::Mpeg4LowComplexity,
    })
    .map_err(|e| format!("the AAC encoder refused the recording's format: {e}"))?;
    let info = encoder
        .info()
        .map_err(|e| format!("the AAC encoder: {e}"))?;
    let delay = info.nDelay as usize;
    // Silence before the span, so the encoder's delay ends on a frame boundary.
    let lead = (AAC_FRAME - delay % AAC_FRAME) % AAC_FRAME;
    let dropped = (delay + lead) / AAC_FRAME;
    let rate = recording.sample_rate as f64;
    let wanted_frames = (duration_s * rate / AAC_FRAME as f64).ceil() as usize;
    let first = (start_s.max(0.0) * rate).round() as usize;
    // Per channel: the lead, the span, and silence to flush the encoder's delay.
    let length = (dropped + wanted_frames + 1) * AAC_FRAME;
    let mut input = vec![0i16; length * channels];
    for i in 0..(wanted_frames * AAC_FRAME) {
        for c in 0..channels {
            if let Some(s) = recording.samples.get((first + i) * channels + c) {
                input[(lead + i) * channels + c] = *s;
            }
        }
    }
    let mut frames = Vec::new();
    let mut output = vec![0u8; (info.maxOutBufBytes as usize).max(8192)];
    for chunk in input.chunks(AAC_FRAME * channels) {
        let mut rest = chunk;
        while !rest.is_empty() {
            let done = encoder
                .encode(rest, &mut output)
                .map_err(|e| format!("the AAC encoder: {e}"))?;
            if done.output_size > 0 {
                frames.push(output[..done.output_size].to_vec());
            }
            if done.input_consumed == 0 {
                break;
            }
            rest = &rest[done.input_consumed.min(rest.len())..];
        }
    }
    if frames.len() < dropped + wanted_frames {
        return Err(format!(
            "the AAC encoder gave {} frames for {} (its delay {delay} samples)",
            frames.len(),
            dropped + wanted_frames
        ));
    }
    frames.drain(..dropped);
    frames.truncate(wanted_frames);
    Ok(AacTrack {
        sample_rate: recording.sample_rate,
        channels: recording.channels,
        frames,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 440 Hz tone whose amplitude steps every 0.1 s (so a lag shows in the envelope).
    fn stepped_tone(rate: u32, seconds: f64) -> Recording {
        let n = (seconds * rate as f64) as usize;
        let samples = (0..n)
            .map(|i| {
                let t = i as f64 / rate as f64;
                let step = [0.2, 0.9, 0.5, 0.0, 0.7][(t / 0.1) as usize % 5];
                (step * 12_000.0 * (2.0 * std::f64::consts::PI * 440.0 * t).sin()) as i16
            })
            .collect();
        Recording {
            path: "tone.wav".into(),
            sample_rate: rate,
            channels: 1,
            samples,
        }
    }

    #[test]
    fn a_span_is_encoded_whole_and_its_frames_cover_it() {
        let tone = stepped_tone(48_000, 2.0);
        let track = encode_span(&tone, 0.5, 1.0).unwrap();
        assert_eq!(track.frames.len(), (48_000.0f64 / 1024.0).ceil() as usize);
        // ADTS: a sync word, and the frame length the header gives.
        for frame in &track.frames {
            assert_eq!((frame[0], frame[1] & 0xF0), (0xFF, 0xF0));
            let length = ((frame[3] as usize & 3) << 11)
                | ((frame[4] as usize) << 3)
                | (frame[5] as usize >> 5);
            assert_eq!(length, frame.len());
        }
        // Past the recording's end is silence, not an error.
        let late = encode_span(&tone, 1.5, 1.0).unwrap();
        assert_eq!(late.frames.len(), track.frames.len());
    }

    #[test]
    fn no_recording_beside_a_performance_is_none() {
        let dir = std::env::temp_dir().join(format!("mien-audio-beside-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let csv = dir.join("take.csv");
        assert_eq!(beside(&csv), None);
        std::fs::write(dir.join("take.mov"), b"").unwrap();
        std::fs::write(dir.join("take.wav"), b"").unwrap();
        assert_eq!(beside(&csv), Some(dir.join("take.wav")), "a WAV first");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
