//! Starting (or resuming) a session, without any window: the schedule (the participant
//! number's, an overriding condition's, or the existing session's own), the stimulus check
//! against the manifest, storage, and every stimulus read and checked: images decoded, clips
//! probed (they stream from their files during their trials; see [`crate::clip`]). The GUI
//! only uploads and plays what this returns.

use std::path::Path;

use protocols::Protocol;

use crate::session::{Session, SessionInfo};
use crate::storage::{self, SessionFile, Store};

/// What the experimenter asked for on the setup screen.
#[derive(Debug, Clone)]
pub struct LaunchRequest {
    pub participant_id: String,
    pub session_id: String,
    /// 1-based position in the balanced assignment sequence.
    pub participant_number: u32,
    /// `Some((level, reason))` overrides the assigned condition; the reason is logged.
    pub condition_override: Option<(String, String)>,
    pub pilot: bool,
    /// RFC 3339 UTC time, recorded in a new session's file.
    pub now_utc: String,
    /// Take over the session's lock if a dead process of this computer left it (the
    /// experimenter confirmed it on the setup screen).
    pub take_over_stale_lock: bool,
}

/// A stimulus as the session will show it.
#[derive(Debug)]
pub enum Stimulus {
    /// Decoded RGBA pixels.
    Image(image::RgbaImage),
    /// A clip, probed (container, format, size, first picture) but not decoded: its trial
    /// streams it from the file ([`crate::clip::ClipStream`]), so memory does not grow with
    /// its length.
    Clip {
        path: std::path::PathBuf,
        info: crate::clip::ClipInfo,
    },
}

/// A started session: the state machine, its storage and one stimulus per trial.
#[derive(Debug)]
pub struct Launched {
    pub session: Session,
    pub store: Store,
    pub stimuli: Vec<Stimulus>,
}

/// The lab machine's display profile (`<results>/display.toml`), required when the protocol
/// sizes its stimuli in degrees of visual angle.
pub fn display_for(
    protocol: &Protocol,
    results: &Path,
) -> Result<Option<protocols::display::DisplayProfile>, String> {
    let profile = protocols::display::read(results)?;
    if let protocols::texts::StimulusSize::Degrees(degrees) = protocol.timeline.stimulus_size
        && profile.is_none()
    {
        return Err(format!(
            "the protocol shows stimuli {degrees}° wide, so this computer needs its display profile: write {} with width_cm, height_cm (the visible picture), distance_cm (eyes to screen) and refresh_hz",
            results.join(protocols::display::DISPLAY_PROFILE).display()
        ));
    }
    Ok(profile)
}

/// The schedule of a new session: the participant number's order and assigned condition, or
/// the overriding condition's stimulus files.
pub fn new_schedule(
    protocol: &Protocol,
    seed: u64,
    request: &LaunchRequest,
) -> Result<protocols::Schedule, String> {
    let index = request.participant_number.saturating_sub(1);
    let mut schedule = protocols::schedule(protocol, seed, index).map_err(|e| e.to_string())?;
    if let Some((condition, _)) = &request.condition_override {
        schedule.reassign_condition(protocol, condition)?;
    }
    Ok(schedule)
}

/// Opens (or resumes) the session and reads every stimulus it will show.
pub fn launch(
    protocol: &Protocol,
    seed: u64,
    results: &Path,
    stimuli: &Path,
    request: &LaunchRequest,
) -> Result<Launched, String> {
    // An existing session resumes with its own schedule, whatever the number field says.
    let existing = storage::existing_session(
        results,
        &protocol.study.id,
        &request.participant_id,
        &request.session_id,
    );
    let mut schedule = match &existing {
        Some(file) => file.schedule.clone(),
        None => new_schedule(protocol, seed, request)?,
    };
    let display = display_for(protocol, results)?;
    // A new schedule's selected files are bound to the folder's; a resumed session keeps the
    // files it began with (verify checks they are still listed as the same stimuli).
    if existing.is_none() {
        let manifest = crate::stimuli::read_manifest(stimuli)?;
        crate::stimuli::bind(protocol, &manifest, &mut schedule)?;
    }
    let hashes = crate::stimuli::verify(protocol, stimuli, &schedule)?;
    if let Some(other) = schedule
        .trials
        .iter()
        .find(|t| crate::media::kind_of(&t.stim_file).is_none())
    {
        // Never record ratings of a stimulus the participant could not see.
        return Err(format!(
            "{}: {}",
            other.stim_file,
            crate::media::refusal(&other.stim_file)
        ));
    }
    let file = SessionFile {
        study_id: protocol.study.id.clone(),
        protocol_sha256: protocol.sha256.clone(),
        app_version: crate::APP_VERSION.into(),
        participant_id: request.participant_id.clone(),
        session_id: request.session_id.clone(),
        created_utc: request.now_utc.clone(),
        condition_override: request
            .condition_override
            .as_ref()
            .map(|(level, reason)| format!("{level}: {}", reason.trim())),
        pilot: request.pilot,
        schedule,
        consent: None,
        display,
    };
    let store = storage::open_with(results, protocol, file, request.take_over_stale_lock)
        .map_err(|e| e.to_string())?;
    let info = SessionInfo {
        app_version: crate::APP_VERSION.into(),
        participant_id: request.participant_id.clone(),
        session_id: request.session_id.clone(),
    };
    let answered = store.answered_questionnaires().map_err(|e| e.to_string())?;
    let session = Session::new(
        protocol,
        store.session.schedule.clone(),
        info,
        store.next_trial(),
    )
    .with_stimulus_hashes(hashes)
    .with_answered_questionnaires(answered);
    let mut loaded = Vec::new();
    for trial in &store.session.schedule.trials {
        let path = stimuli.join(&trial.stim_file);
        let located = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
        if crate::media::kind_of(&trial.stim_file) == Some(crate::media::MediaKind::Clip) {
            let frame_rate = protocol
                .stimulus_set(&trial.stimulus_set)
                .and_then(|s| s.frame_rate);
            let info = crate::clip::probe_stimulus(&path, frame_rate).map_err(|e| located(&e))?;
            loaded.push(Stimulus::Clip { path, info });
        } else {
            loaded.push(Stimulus::Image(decode_image(&path)?));
        }
    }
    Ok(Launched {
        session,
        store,
        stimuli: loaded,
    })
}

/// The largest stimulus image side: beyond any screen (8K is 7680), and a decoded
/// 8192 × 8192 RGBA image is already 256 MiB.
pub const MAX_IMAGE_SIDE: u32 = 8192;

/// A stimulus image's size from its header, refused past [`MAX_IMAGE_SIDE`] — nothing is
/// decoded.
pub fn decode_image_header(path: &Path) -> Result<(u32, u32), String> {
    let located = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let file = std::fs::File::open(path).map_err(|e| located(&e))?;
    let (width, height) = image::ImageReader::new(std::io::BufReader::new(file))
        .with_guessed_format()
        .map_err(|e| located(&e))?
        .into_dimensions()
        .map_err(|e| located(&e))?;
    if width > MAX_IMAGE_SIDE || height > MAX_IMAGE_SIDE {
        return Err(format!(
            "{}: the image is {width} × {height} pixels; a stimulus image has at most {MAX_IMAGE_SIDE} pixels a side\n  help: scale it down, e.g. `ffmpeg -i in.png -vf \"scale='min(2048,iw)':-2\" out.png` (it is shown letterboxed at screen size anyway)",
            path.display()
        ));
    }
    Ok((width, height))
}

/// A stimulus image decoded to RGBA, its size checked from the header before anything is
/// decoded (the image crate's limits guard the decoder too).
pub fn decode_image(path: &Path) -> Result<image::RgbaImage, String> {
    let located = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    decode_image_header(path)?;
    let file = std::fs::File::open(path).map_err(|e| located(&e))?;
    let mut reader = image::ImageReader::new(std::io::BufReader::new(file))
        .with_guessed_format()
        .map_err(|e| located(&e))?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_IMAGE_SIDE);
    limits.max_image_height = Some(MAX_IMAGE_SIDE);
    limits.max_alloc = Some(u64::from(MAX_IMAGE_SIDE) * u64::from(MAX_IMAGE_SIDE) * 4);
    reader.limits(limits);
    Ok(reader.decode().map_err(|e| located(&e))?.to_rgba8())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stimulus wider than any screen is refused from its header, with its size and a fix;
    /// one of a sensible size decodes.
    #[test]
    fn an_oversized_stimulus_image_is_refused_before_decoding() {
        let dir = std::env::temp_dir().join(format!("mien-big-image-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let wide = dir.join("wide.png");
        image::RgbaImage::new(MAX_IMAGE_SIDE + 1, 2)
            .save(&wide)
            .expect("write the test image");
        let error = decode_image(&wide).expect_err("too wide");
        assert!(
            error.contains("is 8193 × 2 pixels") && error.contains("at most 8192"),
            "{error}"
        );
        let small = dir.join("small.png");
        image::RgbaImage::new(64, 32).save(&small).expect("write");
        assert_eq!(
            decode_image(&small).expect("decodes").dimensions(),
            (64, 32)
        );
        std::fs::remove_dir_all(&dir).expect("clean up");
    }

    /// 66 bytes whose header claims 50,000 × 50,000 (10 GB of RGBA; made by
    /// tests/data/make_huge_header_png.py) are refused from the header, before decoding.
    #[test]
    fn a_png_claiming_fifty_thousand_pixels_a_side_is_refused_from_its_header() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/huge-header.png");
        assert!(std::fs::metadata(&path).expect("the test file").len() < 100);
        let error = decode_image(&path).expect_err("refused");
        assert!(
            error.contains("huge-header.png: the image is 50000 × 50000 pixels")
                && error.contains("at most 8192")
                && error.contains("help: scale it down"),
            "{error}"
        );
    }
    fn data(name: &str) -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/data")
            .join(name)
    }

    /// Stimuli from other tools (tests/data/make_outside_stimuli.sh): JPEG, WebP and a 16-bit
    /// PNG decode at their size; the 16-bit ramp x·257 shows as 8-bit x, not clipped or
    /// truncated to its high byte wrongly.
    #[test]
    fn jpeg_webp_and_sixteen_bit_png_stimuli_decode() {
        for name in ["face-64x48.jpg", "face-64x48.webp"] {
            let image = decode_image(&data(name)).expect("decodes");
            assert_eq!(image.dimensions(), (64, 48), "{name}");
        }
        let ramp = decode_image(&data("gray16-256x4.png")).expect("decodes");
        assert_eq!(ramp.dimensions(), (256, 4));
        for x in 0..256u32 {
            let p = ramp.get_pixel(x, 2);
            assert_eq!(u32::from(p[0]), x, "column {x}: {p:?}");
            assert_eq!(p[3], 255);
        }
    }

    /// A QuickTime MOV of H.264 probes as an MP4 does.
    #[test]
    fn a_mov_clip_is_probed() {
        let info = crate::clip::probe(&data("clip-64x48.mov")).expect("probes");
        assert_eq!((info.width, info.height, info.frames), (64, 48, 12));
        assert!((info.fps - 24.0).abs() < 1e-9, "{info:?}");
        assert!(!info.has_audio);
        // QuickTime's own sound description (AAC in MOV, as cameras write it) is beyond the
        // mp4 crate: refused with the command that drops the audio, which the session would
        // not play anyway.
        let with_audio = crate::clip::probe(&data("clip-audio-64x48.mov")).expect_err("refused");
        assert!(
            with_audio.contains("ffmpeg -i in.mov -an -c:v copy out.mov"),
            "{with_audio}"
        );
        let mp4 = crate::clip::probe(&data("clip-audio-64x48.mp4")).expect("probes");
        assert!(mp4.has_audio && mp4.frames == 12, "{mp4:?}");
    }
}
