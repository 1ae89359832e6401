//! Human performances: per frame, ARKit-52 blendshape weights and head pose (yaw, pitch, roll in
//! radians). Built in: seeded synthetic actors; imported: Mien performance CSVs and Epic Live
//! Link Face exports, resampled to the render frame rate.
//!
//! The synthetic actors follow shared/notes/face-domain.md: FACS prototypes translated to ARKit
//! (§2.4), an onset–apex–offset envelope (§6.1), blinks (§6.2) and the articulation of RAVDESS
//! statement 02, "Dogs are sitting by the door" (§6.3). Landmarks are not stored here: they come
//! from evaluating a performance on the performer head (see [`crate::landmarks`]).

use std::path::Path;

use protocols::diagnostic::Diagnostic;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha20Rng;
use sha2::{Digest, Sha256};

use crate::arkit::{self, Weights};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PerformanceFrame {
    pub weights: Weights,
    /// Yaw (toward the performer's left), pitch (up), roll, in radians.
    pub head: [f32; 3],
}

#[derive(Debug, Clone, PartialEq)]
pub struct Performance {
    pub fps: f64,
    pub frames: Vec<PerformanceFrame>,
    /// The frame an image stimulus shows: the expression's apex.
    pub apex_frame: usize,
    /// The performer's voice, from the first frame on (`audio::beside` the performance's
    /// file); `None` for a silent one, as every built-in is.
    pub voice: Option<std::sync::Arc<crate::audio::Recording>>,
}

/// The seven emotions of the reference study, in protocol order.
pub const EMOTIONS: [&str; 7] = [
    "neutral",
    "anger",
    "sadness",
    "fear",
    "disgust",
    "happiness",
    "surprise",
];

/// Apex ARKit weights of each emotion's prototype (face-domain note §2.4, derived from the FACS
/// prototypes of §1.2; symmetric pairs are written once with an `L` suffix meaning both sides).
pub fn prototype(emotion: &str) -> Option<Weights> {
    let pairs: &[(&str, f32)] = match emotion {
        "neutral" => &[],
        "happiness" => &[
            ("mouthSmileL", 0.85),
            ("cheekSquintL", 0.6),
            ("eyeSquintL", 0.3),
            ("jawOpen", 0.15),
            ("mouthUpperUpL", 0.1),
        ],
        "sadness" => &[
            ("browInnerUp", 0.85),
            ("browDownL", 0.35),
            ("mouthFrownL", 0.7),
            ("mouthShrugLower", 0.35),
            ("eyeSquintL", 0.15),
            ("mouthLowerDownL", 0.1),
        ],
        "surprise" => &[
            ("browInnerUp", 0.8),
            ("browOuterUpL", 0.85),
            ("eyeWideL", 0.7),
            ("jawOpen", 0.6),
        ],
        "fear" => &[
            ("browInnerUp", 0.8),
            ("browOuterUpL", 0.55),
            ("browDownL", 0.35),
            ("eyeWideL", 0.8),
            ("mouthStretchL", 0.65),
            ("jawOpen", 0.3),
        ],
        "anger" => &[
            ("browDownL", 0.9),
            ("eyeSquintL", 0.5),
            ("eyeWideL", 0.25),
            ("mouthPressL", 0.6),
            ("mouthRollLower", 0.2),
            ("mouthRollUpper", 0.2),
            ("noseSneerL", 0.15),
        ],
        "disgust" => &[
            ("noseSneerL", 0.8),
            ("mouthUpperUpL", 0.6),
            ("mouthShrugLower", 0.45),
            ("mouthFrownL", 0.35),
            ("browDownL", 0.35),
            ("cheekSquintL", 0.3),
        ],
        _ => return None,
    };
    let mut w = [0.0; arkit::COUNT];
    for (name, value) in pairs {
        if let Some(base) = name.strip_suffix('L') {
            for side in ["Left", "Right"] {
                if let Some(i) = arkit::index(&format!("{base}{side}")) {
                    w[i] = *value;
                }
            }
        } else if let Some(i) = arkit::index(name) {
            w[i] = *value;
        }
    }
    Some(w)
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Intensity {
    Normal,
    Strong,
}

impl Intensity {
    pub fn as_str(self) -> &'static str {
        match self {
            Intensity::Normal => "normal",
            Intensity::Strong => "strong",
        }
    }
    fn gain(self) -> f32 {
        match self {
            Intensity::Normal => 0.6,
            Intensity::Strong => 1.0,
        }
    }
}

/// A synthetic actor: individual gains, asymmetry and tempo drawn from a seed.
#[derive(Debug, Clone, PartialEq)]
pub struct Actor {
    /// RAVDESS-style number: odd male, even female.
    pub number: u32,
    pub upper_gain: f32,
    pub lower_gain: f32,
    /// Added to the left side, taken from the right (−0.1..0.1).
    pub asymmetry: f32,
    pub speech_rate: f32,
    pub onset_s: f32,
}

impl Actor {
    /// Actor `number` (1-based) of the built-in cast for `seed`.
    pub fn built_in(number: u32, seed: u64) -> Self {
        let mut rng = stream(seed, &format!("actor/{number}"));
        Self {
            number,
            upper_gain: rng.random_range(0.85..1.15),
            lower_gain: rng.random_range(0.85..1.15),
            asymmetry: rng.random_range(-0.08..0.08),
            speech_rate: rng.random_range(0.9..1.1),
            onset_s: rng.random_range(0.35..0.6),
        }
    }

    pub fn sex(&self) -> &'static str {
        if self.number % 2 == 1 {
            "male"
        } else {
            "female"
        }
    }
}

fn stream(seed: u64, what: &str) -> ChaCha20Rng {
    let digest = Sha256::new()
        .chain_update(b"mien/stimuli-gen/")
        .chain_update(seed.to_le_bytes())
        .chain_update(what.as_bytes())
        .finalize();
    let mut key = [0u8; 32];
    key.copy_from_slice(&digest);
    ChaCha20Rng::from_seed(key)
}

/// A standard normal draw (Box–Muller; written out so values do not depend on a distribution
/// crate's algorithm choice between versions).
pub(crate) fn normal(rng: &mut ChaCha20Rng) -> f32 {
    let u1: f64 = rng.random::<f64>().max(1e-12);
    let u2: f64 = rng.random();
    ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
}

/// One phone of the utterance: its mouth shape (ARKit weights) and duration.
struct Phone {
    duration_ms: f32,
    shape: &'static [(&'static str, f32)],
}

/// "Dogs are sitting by the door": ARPAbet phones with typical durations and the visible mouth
/// shape of each (face-domain note §6.3).
const UTTERANCE: [Phone; 18] = [
    Phone {
        duration_ms: 60.0,
        shape: &[("jawOpen", 0.15)],
    },
    Phone {
        duration_ms: 150.0,
        shape: &[("jawOpen", 0.35), ("mouthFunnel", 0.4)],
    },
    Phone {
        duration_ms: 60.0,
        shape: &[("jawOpen", 0.2)],
    },
    Phone {
        duration_ms: 90.0,
        shape: &[
            ("jawOpen", 0.08),
            ("mouthStretchLeft", 0.2),
            ("mouthStretchRight", 0.2),
        ],
    },
    Phone {
        duration_ms: 110.0,
        shape: &[("jawOpen", 0.5)],
    },
    Phone {
        duration_ms: 70.0,
        shape: &[("jawOpen", 0.15), ("mouthPucker", 0.3)],
    },
    Phone {
        duration_ms: 100.0,
        shape: &[
            ("jawOpen", 0.08),
            ("mouthStretchLeft", 0.2),
            ("mouthStretchRight", 0.2),
        ],
    },
    Phone {
        duration_ms: 80.0,
        shape: &[
            ("jawOpen", 0.2),
            ("mouthStretchLeft", 0.2),
            ("mouthStretchRight", 0.2),
        ],
    },
    Phone {
        duration_ms: 50.0,
        shape: &[("jawOpen", 0.12)],
    },
    Phone {
        duration_ms: 60.0,
        shape: &[
            ("jawOpen", 0.2),
            ("mouthStretchLeft", 0.15),
            ("mouthStretchRight", 0.15),
        ],
    },
    Phone {
        duration_ms: 80.0,
        shape: &[("jawOpen", 0.15)],
    },
    // B: the bilabial closure.
    Phone {
        duration_ms: 70.0,
        shape: &[
            ("jawOpen", 0.08),
            ("mouthClose", 0.08),
            ("mouthPressLeft", 0.6),
            ("mouthPressRight", 0.6),
        ],
    },
    Phone {
        duration_ms: 180.0,
        shape: &[("jawOpen", 0.45)],
    },
    Phone {
        duration_ms: 50.0,
        shape: &[("jawOpen", 0.2), ("tongueOut", 0.12)],
    },
    Phone {
        duration_ms: 60.0,
        shape: &[("jawOpen", 0.3)],
    },
    Phone {
        duration_ms: 60.0,
        shape: &[("jawOpen", 0.15)],
    },
    Phone {
        duration_ms: 170.0,
        shape: &[("jawOpen", 0.4), ("mouthFunnel", 0.5), ("mouthPucker", 0.3)],
    },
    Phone {
        duration_ms: 150.0,
        shape: &[("jawOpen", 0.15), ("mouthPucker", 0.3)],
    },
];

/// Speech mouth weights at time `t` seconds after speech onset (zero outside the utterance):
/// piecewise-linear between phone centres, which is the coarticulation a camera at 24 fps sees.
fn speech_at(t: f32, rate: f32) -> Weights {
    let mut w = [0.0; arkit::COUNT];
    let mut centres = Vec::with_capacity(UTTERANCE.len() + 2);
    let mut clock = 0.0;
    centres.push((0.0f32, None));
    for phone in &UTTERANCE {
        let d = phone.duration_ms / 1000.0 / rate;
        centres.push((clock + d / 2.0, Some(phone)));
        clock += d;
    }
    centres.push((clock, None));
    if t <= 0.0 || t >= clock {
        return w;
    }
    let k = centres.iter().rposition(|(c, _)| *c <= t).unwrap_or(0);
    let (c0, p0) = centres[k];
    let (c1, p1) = centres[(k + 1).min(centres.len() - 1)];
    let f = if c1 > c0 { (t - c0) / (c1 - c0) } else { 0.0 };
    for (phone, weight) in [(p0, 1.0 - f), (p1, f)] {
        if let Some(phone) = phone {
            for (name, value) in phone.shape {
                if let Some(i) = arkit::index(name) {
                    w[i] += value * weight;
                }
            }
        }
    }
    w
}

fn utterance_seconds(rate: f32) -> f32 {
    UTTERANCE
        .iter()
        .map(|p| p.duration_ms / 1000.0 / rate)
        .sum()
}

fn smooth(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// Index sets for the regions an actor's gains scale.
pub(crate) fn is_upper_face(name: &str) -> bool {
    name.starts_with("brow")
        || name.starts_with("eye")
        || name.starts_with("cheek")
        || name.starts_with("nose")
}

/// Synthesizes `actor` performing `emotion` at `intensity` while saying the statement:
/// `frames` frames at `fps`, deterministic in (`seed`, actor, emotion, intensity).
pub fn synthesize(
    actor: &Actor,
    emotion: &str,
    intensity: Intensity,
    seed: u64,
    fps: f64,
    frames: usize,
) -> Option<Performance> {
    let apex = prototype(emotion)?;
    let mut rng = stream(
        seed,
        &format!(
            "performance/{}/{emotion}/{}",
            actor.number,
            intensity.as_str()
        ),
    );
    // The performance is laid out on a 3.5 s timeline (RAVDESS-length); a shorter or longer
    // clip plays the same performance faster or slower.
    let clip_seconds = frames as f32 / fps as f32;
    let timeline = 3.5 / clip_seconds;
    let duration = 3.5f32;
    let articulation = match emotion {
        "anger" | "fear" | "happiness" => 1.15,
        "sadness" => 0.8,
        _ => 1.0,
    };
    let rate = actor.speech_rate * if emotion == "sadness" { 0.87 } else { 1.0 };
    let speech_start = 0.85;
    let speech_end = speech_start + utterance_seconds(rate);
    // The image shows the apex after the utterance, when the mouth carries only the emotion.
    let apex_time = (speech_end + 0.25).min(duration - 0.5);
    let apex_frame =
        ((apex_time / timeline * fps as f32).round() as usize).min(frames.saturating_sub(1));
    let onset = actor.onset_s;
    let rise = if emotion == "sadness" { 0.7 } else { 0.45 };
    let offset_start = duration - 0.5;
    let posture: [f32; 3] = match emotion {
        "sadness" => [0.0, -0.1, 0.02],
        "surprise" => [0.0, 0.05, 0.0],
        "anger" => [0.0, -0.05, 0.0],
        "disgust" => [0.07, 0.02, -0.04],
        "fear" => [-0.03, -0.03, 0.0],
        "happiness" => [0.0, 0.03, 0.03],
        _ => [0.0; 3],
    };
    // Blinks: Poisson with mean 1.5 per 3.5 s, never within 3 frames of the apex.
    let mut blinks = vec![];
    let mut t = 0.0f32;
    loop {
        let u: f32 = rng.random::<f32>().max(1e-6);
        t += -u.ln() * 3.5 / 1.5;
        if t >= duration - 0.2 {
            break;
        }
        if (t - apex_time).abs() > 3.5 * timeline / fps as f32 {
            blinks.push(t);
        }
    }
    let mut jitter = [0.0f32; arkit::COUNT];
    let mut head_noise = [0.0f32; 3];
    let mut out = Vec::with_capacity(frames);
    for f in 0..frames {
        let t = f as f32 / fps as f32 * timeline;
        let mut w = [0.0f32; arkit::COUNT];
        for (i, name) in arkit::NAMES.iter().enumerate() {
            // Upper face leads in surprise and fear, the mouth in happiness.
            let lag = match (emotion, is_upper_face(name)) {
                ("surprise" | "fear", false) | ("happiness", true) => 0.1,
                _ => 0.0,
            };
            let mut envelope = smooth((t - onset - lag) / rise);
            if t > offset_start {
                envelope *= 1.0 - 0.25 * smooth((t - offset_start) / 0.5);
            }
            let drift = 1.0 + 0.05 * (t * 1.7 + i as f32).sin();
            let gain = if is_upper_face(name) {
                actor.upper_gain
            } else {
                actor.lower_gain
            };
            let side = if name.ends_with("Left") {
                1.0 + actor.asymmetry
            } else if name.ends_with("Right") {
                1.0 - actor.asymmetry
            } else {
                1.0
            };
            w[i] = apex[i] * intensity.gain() * envelope * drift * gain * side;
        }
        if t > speech_start && t < speech_end {
            let speech = speech_at(t - speech_start, rate);
            let jaw = arkit::index("jawOpen").unwrap_or(17);
            w[jaw] *= 0.5;
            for i in 0..arkit::COUNT {
                w[i] += speech[i] * articulation * actor.lower_gain;
            }
        }
        for &b in &blinks {
            let dt = t - b;
            let closed = if (-0.05..0.0).contains(&dt) {
                1.0 + dt / 0.05
            } else if (0.0..0.1).contains(&dt) {
                1.0 - dt / 0.1
            } else {
                0.0
            };
            for name in ["eyeBlinkLeft", "eyeBlinkRight"] {
                if let Some(i) = arkit::index(name) {
                    w[i] = w[i].max(closed);
                }
            }
        }
        // Tracker-like noise: AR(1), σ ≈ 0.015, only where the face is moving.
        for i in 0..arkit::COUNT {
            jitter[i] = 0.8 * jitter[i] + 0.6 * 0.015 * normal(&mut rng);
            if w[i] > 0.02 {
                w[i] += jitter[i];
            }
            w[i] = w[i].clamp(0.0, 1.0);
        }
        let mut head = [0.0f32; 3];
        for k in 0..3 {
            head_noise[k] = 0.92 * head_noise[k] + 0.39 * 0.01 * normal(&mut rng);
            head[k] = posture[k] * smooth((t - onset) / rise) + head_noise[k];
        }
        out.push(PerformanceFrame { weights: w, head });
    }
    Some(Performance {
        fps,
        frames: out,
        apex_frame,
        voice: None,
    })
}

/// The Live Link Face CSV header (Epic's iOS app), exactly as it writes it.
pub const LIVE_LINK_HEADER: &str = "Timecode,BlendShapeCount,EyeBlinkLeft,EyeLookDownLeft,EyeLookInLeft,EyeLookOutLeft,EyeLookUpLeft,EyeSquintLeft,EyeWideLeft,EyeBlinkRight,EyeLookDownRight,EyeLookInRight,EyeLookOutRight,EyeLookUpRight,EyeSquintRight,EyeWideRight,JawForward,JawRight,JawLeft,JawOpen,MouthClose,MouthFunnel,MouthPucker,MouthRight,MouthLeft,MouthSmileLeft,MouthSmileRight,MouthFrownLeft,MouthFrownRight,MouthDimpleLeft,MouthDimpleRight,MouthStretchLeft,MouthStretchRight,MouthRollLower,MouthRollUpper,MouthShrugLower,MouthShrugUpper,MouthPressLeft,MouthPressRight,MouthLowerDownLeft,MouthLowerDownRight,MouthUpperUpLeft,MouthUpperUpRight,BrowDownLeft,BrowDownRight,BrowInnerUp,BrowOuterUpLeft,BrowOuterUpRight,CheekPuff,CheekSquintLeft,CheekSquintRight,NoseSneerLeft,NoseSneerRight,TongueOut,HeadYaw,HeadPitch,HeadRoll,LeftEyeYaw,LeftEyePitch,LeftEyeRoll,RightEyeYaw,RightEyePitch,RightEyeRoll";

/// Writes the Mien performance CSV: `frame,time_s,<52 ARKit names>,head_yaw,head_pitch,head_roll`.
pub fn to_csv(performance: &Performance) -> String {
    let mut out = String::from("frame,time_s");
    for name in arkit::NAMES {
        out.push(',');
        out.push_str(name);
    }
    out.push_str(",head_yaw,head_pitch,head_roll\n");
    for (f, frame) in performance.frames.iter().enumerate() {
        out.push_str(&format!("{f},{:.6}", f as f64 / performance.fps));
        for w in frame.weights {
            out.push_str(&format!(",{w:.6}"));
        }
        for h in frame.head {
            out.push_str(&format!(",{h:.6}"));
        }
        out.push('\n');
    }
    out
}

/// Writes a Live Link Face CSV (60 fps timecode base, starting at 00:00:00:00).
pub fn to_live_link_csv(performance: &Performance) -> String {
    let mut out = String::from(LIVE_LINK_HEADER);
    out.push('\n');
    let columns: Vec<&str> = LIVE_LINK_HEADER.split(',').collect();
    for (f, frame) in performance.frames.iter().enumerate() {
        let t = f as f64 / performance.fps;
        let total_frames = t * 60.0;
        let whole = total_frames.floor();
        let (h, m, s) = (
            (t / 3600.0) as u32,
            ((t / 60.0) as u32) % 60,
            (t as u32) % 60,
        );
        let ff = (whole as u64 % 60) as u32;
        let sub = ((total_frames - whole) * 1000.0).round().min(999.0) as u32;
        out.push_str(&format!("{h:02}:{m:02}:{s:02}:{ff:02}.{sub:03},61"));
        for column in &columns[2..] {
            let value = match *column {
                "HeadYaw" => frame.head[0],
                "HeadPitch" => frame.head[1],
                "HeadRoll" => frame.head[2],
                c => arkit::index_ignore_case(c).map_or(0.0, |i| frame.weights[i]),
            };
            out.push_str(&format!(",{value:.10}"));
        }
        out.push('\n');
    }
    out
}

/// Reads a performance CSV — Mien's own or a Live Link Face export, told apart by the header —
/// and resamples it to `fps` by linear interpolation. Errors name the file, line and column.
pub fn from_csv(path: &Path, text: &str, fps: f64) -> Result<Performance, Diagnostic> {
    let fail = |line: usize, column: usize, message: String, help: Option<String>| Diagnostic {
        path: path.to_path_buf(),
        line,
        column,
        message,
        help,
    };
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else {
        return Err(fail(1, 1, "the performance file is empty".into(), None));
    };
    let header: Vec<&str> = header
        .trim_start_matches('\u{feff}')
        .split(',')
        .map(str::trim)
        .collect();
    let live_link = header.first() == Some(&"Timecode");
    // Column of each ARKit shape and of the head angles.
    let mut shape_columns = vec![None; arkit::COUNT];
    let mut head_columns = [None; 3];
    let mut time_column = None;
    let column_at = |c: usize| header[..c].iter().map(|h| h.len() + 1).sum::<usize>() + 1;
    for (c, name) in header.iter().enumerate() {
        if let Some(first) = header[..c]
            .iter()
            .position(|h| h.eq_ignore_ascii_case(name))
        {
            return Err(fail(
                1,
                column_at(c),
                format!(
                    "column `{name}` appears twice (columns {} and {})",
                    first + 1,
                    c + 1
                ),
                Some("each blendshape has one column; remove or rename the copy".into()),
            ));
        }
        match name.to_ascii_lowercase().as_str() {
            "time_s" | "timecode" => time_column = Some(c),
            "frame" | "blendshapecount" => {}
            "head_yaw" | "headyaw" => head_columns[0] = Some(c),
            "head_pitch" | "headpitch" => head_columns[1] = Some(c),
            "head_roll" | "headroll" => head_columns[2] = Some(c),
            n if n.starts_with("lefteye") || n.starts_with("righteye") => {}
            _ => match arkit::index_ignore_case(name) {
                Some(i) => shape_columns[i] = Some(c),
                None => {
                    return Err(fail(
                        1,
                        column_at(c),
                        format!("unknown column `{name}`"),
                        Some(arkit::closest(name).map_or_else(
                            || "columns are frame, time_s, the 52 ARKit blendshape names and head_yaw/pitch/roll (or a Live Link Face export)".into(),
                            |n| format!("did you mean `{n}`?"),
                        )),
                    ));
                }
            },
        }
    }
    let Some(time_column) = time_column else {
        return Err(fail(1, 1, "no time_s (or Timecode) column".into(), None));
    };
    if let Some(missing) = shape_columns.iter().position(Option::is_none) {
        return Err(fail(
            1,
            1,
            format!("the header has no column for `{}`", arkit::NAMES[missing]),
            Some("a performance carries all 52 ARKit blendshapes".into()),
        ));
    }
    let mut samples: Vec<(f64, PerformanceFrame)> = vec![];
    for (index, line) in lines {
        let line_number = index + 1;
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if cells.len() != header.len() {
            return Err(fail(
                line_number,
                1,
                format!(
                    "{} fields where the header has {}",
                    cells.len(),
                    header.len()
                ),
                None,
            ));
        }
        let column_of = |c: usize| cells[..c].iter().map(|s| s.len() + 1).sum::<usize>() + 1;
        let number = |c: usize| -> Result<f32, Diagnostic> {
            cells[c]
                .parse::<f32>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    fail(
                        line_number,
                        column_of(c),
                        format!("`{}` is not a number", cells[c]),
                        None,
                    )
                })
        };
        let time = if live_link {
            parse_timecode(cells[time_column]).ok_or_else(|| {
                fail(
                    line_number,
                    column_of(time_column),
                    format!(
                        "`{}` is not a Live Link timecode (HH:MM:SS:FF.fff)",
                        cells[time_column]
                    ),
                    None,
                )
            })?
        } else {
            number(time_column)? as f64
        };
        let mut frame = PerformanceFrame {
            weights: [0.0; arkit::COUNT],
            head: [0.0; 3],
        };
        for (i, c) in shape_columns.iter().enumerate() {
            let c = c.unwrap_or(0);
            let v = number(c)?;
            if !(-0.001..=1.001).contains(&v) {
                return Err(fail(
                    line_number,
                    column_of(c),
                    format!("{} = {v} is outside 0..1", arkit::NAMES[i]),
                    None,
                ));
            }
            frame.weights[i] = v.clamp(0.0, 1.0);
        }
        for (k, c) in head_columns.iter().enumerate() {
            if let Some(c) = c {
                frame.head[k] = number(*c)?;
            }
        }
        if let Some((previous, _)) = samples.last()
            && time <= *previous
        {
            return Err(fail(
                line_number,
                column_of(time_column),
                format!("time {time} does not increase (previous row {previous})"),
                None,
            ));
        }
        samples.push((time, frame));
    }
    if samples.len() < 2 {
        return Err(fail(
            1,
            1,
            "a performance needs at least two rows".into(),
            None,
        ));
    }
    let start = samples[0].0;
    let duration = samples[samples.len() - 1].0 - start;
    // Tolerate the rounding of written times (a frame is never lost to 1e-6 s).
    let count = (duration * fps + 1e-3).floor() as usize + 1;
    let mut frames = Vec::with_capacity(count);
    let mut k = 0;
    for f in 0..count {
        let t = start + f as f64 / fps;
        while k + 2 < samples.len() && samples[k + 1].0 < t {
            k += 1;
        }
        let (t0, a) = &samples[k];
        let (t1, b) = &samples[k + 1];
        let x = (((t - t0) / (t1 - t0)) as f32).clamp(0.0, 1.0);
        let mut frame = *a;
        for i in 0..arkit::COUNT {
            frame.weights[i] = a.weights[i] + (b.weights[i] - a.weights[i]) * x;
        }
        for i in 0..3 {
            frame.head[i] = a.head[i] + (b.head[i] - a.head[i]) * x;
        }
        frames.push(frame);
    }
    let apex_frame = apex_of(&frames);
    Ok(Performance {
        fps,
        frames,
        apex_frame,
        voice: None,
    })
}

/// For imported performances: the frame where the face is furthest from the first frame's
/// (taken as neutral), ignoring blinks and the jaw (speech).
pub fn apex_of(frames: &[PerformanceFrame]) -> usize {
    let ignore = ["eyeBlinkLeft", "eyeBlinkRight", "jawOpen", "mouthClose"].map(arkit::index);
    let Some(first) = frames.first() else {
        return 0;
    };
    let distance = |f: &PerformanceFrame| -> f32 {
        (0..arkit::COUNT)
            .filter(|i| !ignore.contains(&Some(*i)))
            .map(|i| (f.weights[i] - first.weights[i]).abs())
            .sum()
    };
    let mut best = (0.0f32, 0usize);
    for (i, f) in frames.iter().enumerate() {
        let d = distance(f);
        if d > best.0 {
            best = (d, i);
        }
    }
    best.1
}

/// `HH:MM:SS:FF.fff` on a 60 fps base, in seconds.
fn parse_timecode(s: &str) -> Option<f64> {
    let mut parts = s.split(':');
    let h: f64 = parts.next()?.parse().ok()?;
    let m: f64 = parts.next()?.parse().ok()?;
    let sec: f64 = parts.next()?.parse().ok()?;
    let frames: f64 = parts.next()?.parse().ok()?;
    if parts.next().is_some() || frames >= 60.0 {
        return None;
    }
    Some(h * 3600.0 + m * 60.0 + sec + frames / 60.0)
}

/// Reads a performance file.
pub fn load(path: &Path, fps: f64) -> Result<Performance, Diagnostic> {
    let text = protocols::diagnostic::read_text(path, "performance")?;
    from_csv(path, &text, fps)
}

#[cfg(test)]
mod tests;
