//! Image sequences as clips: numbered frames (`frames/smile/f_####.png` is `f_0001.png`,
//! `f_0002.png`, …, as Blender, Maya and Nuke render them) played at the set's `frame_rate`.
//!
//! [`frames`] lists a sequence's files in frame order, refusing gaps; [`probe`] reads every
//! frame's header (never its pixels) and checks they share one size; [`decode_into`] is the
//! player's worker, filling the same bounded [`FrameQueue`] an H.264 clip fills. The
//! manifest's hash of a sequence is [`crate::hash::sha256_sequence`].

use std::path::{Path, PathBuf};

use crate::frames::{ClipInfo, Frame, FrameQueue, MAX_CLIP_SIDE};

/// A sequence's frames in order: the files in the template's folder whose names are its
/// prefix, a frame number of at least as many digits as the `#` run (zero-padded), and its
/// suffix. The numbers must run on without a gap from the first.
pub fn frames(path: &Path) -> Result<Vec<PathBuf>, String> {
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .ok_or_else(|| format!("{}: not a file name", path.display()))?;
    let start = name
        .find('#')
        .ok_or_else(|| format!("{name}: no `#` run"))?;
    let digits = name[start..].chars().take_while(|c| *c == '#').count();
    let (prefix, suffix) = (&name[..start], &name[start + digits..]);
    let folder = path.parent().unwrap_or(Path::new("."));
    let entries = std::fs::read_dir(folder).map_err(|e| format!("{}: {e}", folder.display()))?;
    let mut numbered: Vec<(u64, PathBuf)> = Vec::new();
    for entry in entries.flatten() {
        let file = entry.file_name();
        let Some(file) = file.to_str() else { continue };
        let Some(number) = file
            .strip_prefix(prefix)
            .and_then(|rest| rest.strip_suffix(suffix))
        else {
            continue;
        };
        if number.len() >= digits
            && number.chars().all(|c| c.is_ascii_digit())
            && let Ok(n) = number.parse::<u64>()
        {
            numbered.push((n, entry.path()));
        }
    }
    numbered.sort();
    if let Some(pair) = numbered.windows(2).find(|w| w[0].0 == w[1].0) {
        return Err(format!(
            "{} and {} are both frame {}; keep one",
            pair[0].1.display(),
            pair[1].1.display(),
            pair[0].0
        ));
    }
    let Some(&(first, _)) = numbered.first() else {
        return Err(format!(
            "{}: no frames ({prefix}{}{suffix})",
            path.display(),
            "0".repeat(digits.saturating_sub(1)) + "1"
        ));
    };
    for (k, (n, _)) in numbered.iter().enumerate() {
        let expected = first + k as u64;
        if *n != expected {
            return Err(format!(
                "{}: frame {expected} is missing (the frames run from {first} to {})",
                path.display(),
                numbered.last().map_or(first, |(n, _)| *n)
            ));
        }
    }
    Ok(numbered.into_iter().map(|(_, p)| p).collect())
}

/// The sequence as a clip: every frame's header read (the same size for all, within
/// [`MAX_CLIP_SIDE`]), and the first frame decoded.
pub fn probe(path: &Path, fps: f64) -> Result<ClipInfo, String> {
    let files = frames(path)?;
    let mut size = None;
    for file in &files {
        let (width, height) = crate::decode::decode_image_header(file)?;
        if width > MAX_CLIP_SIDE || height > MAX_CLIP_SIDE {
            return Err(format!(
                "{}: {width} × {height} frames; clips are at most {MAX_CLIP_SIDE} px a side",
                file.display()
            ));
        }
        match size {
            None => size = Some((width, height)),
            Some(first) if first != (width, height) => {
                return Err(format!(
                    "{}: {width} × {height}, but the sequence's first frame is {} × {}; every frame needs the same size",
                    file.display(),
                    first.0,
                    first.1
                ));
            }
            Some(_) => {}
        }
    }
    let (width, height) = size.unwrap_or_default();
    crate::decode::decode_image(&files[0])?;
    let kind = crate::media::extension(&files[0].to_string_lossy()).to_ascii_uppercase();
    Ok(ClipInfo {
        codec: format!("{kind} image sequence"),
        width,
        height,
        fps,
        frames: files.len() as u32,
        duration_s: files.len() as f64 / fps,
        has_audio: false,
    })
}

/// The player's worker: each frame decoded in order into `queue` (waiting while it is full),
/// once or, `looping`, again and again with the index counting on.
pub fn decode_into(path: &Path, looping: bool, queue: &FrameQueue) -> Result<(), String> {
    let files = frames(path)?;
    let mut index = 0u64;
    loop {
        for file in &files {
            let image = crate::decode::decode_image(file)?;
            let frame = Frame {
                index,
                width: image.width(),
                height: image.height(),
                rgba: image.into_raw(),
            };
            index += 1;
            if !queue.push(frame) {
                return Ok(());
            }
        }
        if !looping {
            return Ok(());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_frames(dir: &Path, numbers: &[u32], size: (u32, u32)) {
        std::fs::create_dir_all(dir).unwrap();
        for n in numbers {
            image::RgbaImage::from_pixel(size.0, size.1, image::Rgba([*n as u8 * 40, 0, 0, 255]))
                .save(dir.join(format!("f_{n:04}.png")))
                .unwrap();
        }
    }

    #[test]
    fn frames_run_in_order_and_gaps_are_refused() {
        let dir = std::env::temp_dir().join(format!("mien-sequence-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        write_frames(&dir, &[3, 1, 2], (8, 6));
        std::fs::write(dir.join("notes.txt"), "x").unwrap();
        let pattern = dir.join("f_####.png");
        let files = frames(&pattern).unwrap();
        let names: Vec<String> = files
            .iter()
            .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["f_0001.png", "f_0002.png", "f_0003.png"]);
        let info = probe(&pattern, 12.0).unwrap();
        assert_eq!((info.width, info.height, info.frames), (8, 6, 3));
        assert!((info.duration_s - 0.25).abs() < 1e-12);
        let queue = FrameQueue::new(8);
        decode_into(&pattern, false, &queue).unwrap();
        let reds: Vec<u8> = std::iter::from_fn(|| queue.pop())
            .map(|f| f.rgba[0])
            .collect();
        assert_eq!(reds, [40, 80, 120], "frames in number order");

        std::fs::copy(dir.join("f_0002.png"), dir.join("f_00002.png")).unwrap();
        let twice = frames(&pattern).unwrap_err();
        assert!(twice.contains("are both frame 2; keep one"), "{twice}");
        std::fs::remove_file(dir.join("f_00002.png")).unwrap();
        write_frames(&dir, &[5], (8, 6));
        let gap = frames(&pattern).unwrap_err();
        assert!(
            gap.contains("frame 4 is missing (the frames run from 1 to 5)"),
            "{gap}"
        );
        std::fs::remove_file(dir.join("f_0005.png")).unwrap();
        write_frames(&dir, &[4], (9, 6));
        let sized = probe(&pattern, 12.0).unwrap_err();
        assert!(sized.contains("every frame needs the same size"), "{sized}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
