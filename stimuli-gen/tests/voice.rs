//! A performance with its voice: a take's CSV with the committed `take.wav` beside it
//! (`tests/data/voice/make_take_wav.py`) renders clips that carry the voice — an AAC track
//! (read with the mp4 crate) as long as the video to within one frame, whose decoded sound
//! lines up with the WAV's span; the manifest says so. Images and silent takes stay as they
//! were.
#![allow(clippy::unwrap_used)] // Test code: a failed unwrap is a failed test.

use std::path::Path;
use std::process::Command;

use protocols::manifest::Manifest;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_stimuli-gen"))
}

/// Renders milo's blendshape stimuli of `emotion` (an image and a clip) from the takes in
/// `takes`, 1 s at 64 px.
fn render(out: &Path, takes: &Path, emotion: &str) -> Manifest {
    let output = bin()
        .args(["render", "--size", "64", "--duration", "1.0", "--out"])
        .arg(out)
        .args(["--only", &format!("emotion={emotion}")])
        .args(["--only", "character=milo", "--only", "method=blendshape"])
        .arg("--performances")
        .arg(takes)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let path = out.join("manifest.json");
    Manifest::parse(&path, &std::fs::read_to_string(&path).unwrap()).unwrap()
}

/// Pearson's r of two equally long signals.
fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut ab, mut aa, mut bb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        ab += (x - ma) * (y - mb);
        aa += (x - ma).powi(2);
        bb += (y - mb).powi(2);
    }
    ab / (aa * bb).sqrt()
}

#[test]
fn a_clip_carries_the_voice_recorded_with_its_take() {
    let dir = std::env::temp_dir().join(format!("mien-voice-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let takes = dir.join("takes");
    std::fs::create_dir_all(&takes).unwrap();
    let status = bin()
        .args([
            "performance",
            "--emotion",
            "happiness",
            "--live-link",
            "--out",
        ])
        .arg(takes.join("happiness.csv"))
        .status()
        .unwrap();
    assert!(status.success());
    let wav = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/voice/take.wav");
    std::fs::copy(&wav, takes.join("happiness.wav")).unwrap();
    let out = dir.join("out");
    let manifest = render(&out, &takes, "happiness");
    let clip = manifest
        .stimuli
        .iter()
        .find(|s| s.file.ends_with(".mp4"))
        .expect("a clip");
    let image = manifest
        .stimuli
        .iter()
        .find(|s| s.file.ends_with(".png"))
        .expect("an image");
    assert_eq!(image.audio, None, "an image has no sound");
    let audio = clip.audio.as_ref().expect("the manifest records the voice");
    assert_eq!(
        (audio.codec.as_str(), audio.sample_rate, audio.channels),
        ("aac-lc", 24_000, 1)
    );
    assert!(audio.source.ends_with("happiness.wav"), "{}", audio.source);

    // The MP4, read with the mp4 crate: a video and an AAC track, equally long within a frame.
    let bytes = std::fs::read(out.join(&clip.file)).unwrap();
    let size = bytes.len() as u64;
    let reader = mp4::Mp4Reader::read_header(std::io::Cursor::new(bytes), size).unwrap();
    let fps = clip.fps.unwrap();
    let (mut video_s, mut audio_s) = (None, None);
    for track in reader.tracks().values() {
        let seconds = track.duration().as_secs_f64();
        match track.track_type().unwrap() {
            mp4::TrackType::Video => video_s = Some(seconds),
            mp4::TrackType::Audio => {
                assert_eq!(track.media_type().unwrap(), mp4::MediaType::AAC);
                audio_s = Some(seconds);
            }
            other => panic!("an unexpected {other:?} track"),
        }
    }
    let (video_s, audio_s) = (
        video_s.expect("a video track"),
        audio_s.expect("a sound track"),
    );
    assert!(
        (video_s - clip.duration_s.unwrap()).abs() < 1e-3,
        "{video_s}"
    );
    assert!(
        (audio_s - video_s).abs() <= 1.0 / fps,
        "sound {audio_s} s, video {video_s} s"
    );

    // Decoded (Symphonia's AAC decoder), the sound is the WAV's first second, in sync: the
    // best lag within ±2 frames is under a millisecond, and the waveforms correlate there.
    let decoded = stimuli_gen::audio::read(&out.join(&clip.file), 10.0).unwrap();
    let original = stimuli_gen::audio::read(&wav, 10.0).unwrap();
    let span = (clip.duration_s.unwrap() * 24_000.0) as usize;
    assert!(decoded.samples.len() >= span, "{}", decoded.samples.len());
    let signal = |s: &[i16], from: usize, n: usize| -> Vec<f64> {
        s[from..from + n].iter().map(|x| *x as f64).collect()
    };
    let window = (2.0 / fps * 24_000.0) as i64;
    let compared = span - 2 * window as usize;
    let reference = signal(&original.samples, window as usize, compared);
    let (lag, r) = (-window..=window)
        .map(|lag| {
            let from = (window + lag) as usize;
            (
                lag,
                correlation(&signal(&decoded.samples, from, compared), &reference),
            )
        })
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    eprintln!("the clip's sound against the WAV: best lag {lag} samples, r = {r:.4}");
    assert!(
        lag.abs() <= 24,
        "the sound lags by {lag} samples (r = {r:.3})"
    );
    assert!(r > 0.9, "r = {r:.3} at lag {lag}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_take_without_a_recording_renders_silent_clips() {
    let dir = std::env::temp_dir().join(format!("mien-silent-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let takes = dir.join("takes");
    std::fs::create_dir_all(&takes).unwrap();
    let status = bin()
        .args(["performance", "--emotion", "anger", "--out"])
        .arg(takes.join("anger.csv"))
        .status()
        .unwrap();
    assert!(status.success());
    let out = dir.join("out");
    let manifest = render(&out, &takes, "anger");
    let clip = manifest
        .stimuli
        .iter()
        .find(|s| s.file.ends_with(".mp4"))
        .unwrap();
    assert_eq!(clip.audio, None);
    let text = std::fs::read_to_string(out.join("manifest.json")).unwrap();
    assert!(
        !text.contains("\"audio\""),
        "a silent render's manifest is as before"
    );
    let bytes = std::fs::read(out.join(&clip.file)).unwrap();
    let size = bytes.len() as u64;
    let reader = mp4::Mp4Reader::read_header(std::io::Cursor::new(bytes), size).unwrap();
    assert_eq!(reader.tracks().len(), 1, "video only");
    let _ = std::fs::remove_dir_all(&dir);
}
