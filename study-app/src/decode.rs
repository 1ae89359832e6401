//! Stimulus images decoded for a session: PNG (8- and 16-bit), JPEG and WebP, each checked
//! from its header against [`MAX_IMAGE_SIDE`] before a pixel is decoded.

use std::path::Path;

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
}
