//! Which files the session presents, by extension: images (PNG — 8 or 16 bits —, JPEG, WebP,
//! decoded by the image crate) and clips (H.264 in MP4 or QuickTime MOV, read by the mp4
//! crate: the two share the ISO base media file format). One table for the session's start and
//! for `study-app stimuli`, so the two cannot disagree.

/// What kind of stimulus a file is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MediaKind {
    Image,
    Clip,
}

/// Image extensions, as written in lower case.
pub const IMAGE_EXTENSIONS: &[&str] = &["png", "jpg", "jpeg", "webp"];
/// Clip extensions, as written in lower case.
pub const CLIP_EXTENSIONS: &[&str] = &["mp4", "mov"];

/// The file's extension as written.
pub fn extension(file: &str) -> &str {
    std::path::Path::new(file)
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
}

/// The kind of `file` by its extension, matched exactly (lower case, as templates write it);
/// an image sequence (`f_####.png`, see [`crate::sequence`]) is a clip.
pub fn kind_of(file: &str) -> Option<MediaKind> {
    let ext = extension(file);
    if IMAGE_EXTENSIONS.contains(&ext) && protocols::model::is_image_sequence(file) {
        Some(MediaKind::Clip)
    } else if IMAGE_EXTENSIONS.contains(&ext) {
        Some(MediaKind::Image)
    } else if CLIP_EXTENSIONS.contains(&ext) {
        Some(MediaKind::Clip)
    } else {
        None
    }
}

/// Why a file is not presented, and the fix.
pub fn refusal(file: &str) -> String {
    let ext = extension(file);
    if IMAGE_EXTENSIONS
        .iter()
        .chain(CLIP_EXTENSIONS)
        .any(|known| known.eq_ignore_ascii_case(ext))
    {
        format!(
            "the session reads `.{}` in lower case: rename the file and write its template so",
            ext.to_ascii_lowercase()
        )
    } else {
        format!(
            "the study app shows {} images and {} clips (H.264); convert it (e.g. `ffmpeg -i {file} out.png`, or `-c:v libx264 -pix_fmt yuv420p out.mp4` for a clip) and name the new file in the protocol",
            IMAGE_EXTENSIONS.join("/").to_uppercase(),
            CLIP_EXTENSIONS.join("/").to_uppercase()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_by_extension() {
        assert_eq!(kind_of("a/face.jpg"), Some(MediaKind::Image));
        assert_eq!(kind_of("face.webp"), Some(MediaKind::Image));
        assert_eq!(kind_of("clip.mov"), Some(MediaKind::Clip));
        assert_eq!(kind_of("frames/smile/f_####.png"), Some(MediaKind::Clip));
        assert_eq!(kind_of("frames/#1/f.png"), Some(MediaKind::Image));
        assert_eq!(kind_of("FACE.PNG"), None);
        assert!(refusal("FACE.PNG").contains("`.png` in lower case"));
        assert!(refusal("face.tiff").contains("convert it"));
    }
}
