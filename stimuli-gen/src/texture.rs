//! Base-colour textures. An imported one stays as the file stores it (PNG, JPEG or WebP
//! bytes) and is decoded when the renderer uploads it: a rig holds kilobytes per texture, not
//! the 16 MB of each decoded 2048² one (a VRoid avatar has nine). An import decodes them once
//! too ([`check_all`], in parallel), so a texture that cannot be used stops the import, not a
//! render.

use std::borrow::Cow;

/// The largest texture side an import decodes, and the most bytes a decoded texture may take.
pub const MAX_TEXTURE_SIDE: u32 = 16_384;
const MAX_TEXTURE_BYTES: u64 = 1 << 30;

/// A base-colour texture: sRGB RGBA8 pixels, or the encoded image they come from.
#[derive(Debug, Clone, PartialEq)]
pub enum Texture {
    Pixels(image::RgbaImage),
    Encoded {
        bytes: Vec<u8>,
        width: u32,
        height: u32,
        /// Where it came from, for messages (`image 3 `face``).
        place: String,
    },
}

impl From<image::RgbaImage> for Texture {
    fn from(pixels: image::RgbaImage) -> Self {
        Texture::Pixels(pixels)
    }
}

impl Texture {
    /// An encoded image (PNG, JPEG or WebP, told by its bytes), its size read from its header
    /// and checked against the limits; [`check_all`] decodes it.
    pub fn encoded(bytes: Vec<u8>, place: String) -> Result<Self, String> {
        let (width, height) = reader(&bytes, &place)?
            .into_dimensions()
            .map_err(|e| format!("{place} cannot be decoded: {e}"))?;
        if width > MAX_TEXTURE_SIDE || height > MAX_TEXTURE_SIDE {
            return Err(format!(
                "{place} is {width} × {height}, larger than a texture may be ({MAX_TEXTURE_SIDE} pixels a side); scale it down in an image editor and export again"
            ));
        }
        Ok(Texture::Encoded {
            bytes,
            width,
            height,
            place,
        })
    }

    pub fn dimensions(&self) -> (u32, u32) {
        match self {
            Texture::Pixels(p) => p.dimensions(),
            Texture::Encoded { width, height, .. } => (*width, *height),
        }
    }

    /// The pixels, decoded where the texture is encoded.
    pub fn pixels(&self) -> Result<Cow<'_, image::RgbaImage>, String> {
        match self {
            Texture::Pixels(p) => Ok(Cow::Borrowed(p)),
            Texture::Encoded { bytes, place, .. } => decode(bytes, place).map(Cow::Owned),
        }
    }
}

/// Decodes every texture once, on all cores, keeping none of the pixels: the first that
/// cannot be decoded is the error.
pub fn check_all(textures: &[std::sync::Arc<Texture>]) -> Result<(), String> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let chunk = textures.len().div_ceil(threads).max(1);
    std::thread::scope(|scope| {
        let checks: Vec<_> = textures
            .chunks(chunk)
            .map(|part| scope.spawn(move || part.iter().try_for_each(|t| t.pixels().map(drop))))
            .collect();
        checks.into_iter().try_for_each(|check| {
            check
                .join()
                .unwrap_or_else(|_| Err("a texture's decoder failed".into()))
        })
    })
}

/// A reader of an image's bytes within [`MAX_TEXTURE_SIDE`] pixels a side and a gigabyte, so
/// a header claiming 50,000² is refused before any pixel is decoded.
fn reader<'a>(
    bytes: &'a [u8],
    place: &str,
) -> Result<image::ImageReader<std::io::Cursor<&'a [u8]>>, String> {
    let mut reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| format!("{place}: {e}"))?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_TEXTURE_SIDE);
    limits.max_image_height = Some(MAX_TEXTURE_SIDE);
    limits.max_alloc = Some(MAX_TEXTURE_BYTES);
    reader.limits(limits);
    Ok(reader)
}

/// An image's bytes as sRGB RGBA8, within [`reader`]'s limits.
fn decode(bytes: &[u8], place: &str) -> Result<image::RgbaImage, String> {
    let decoded = reader(bytes, place)?.decode().map_err(|e| match e {
        image::ImageError::Limits(_) => format!(
            "{place} is larger than a texture may be ({MAX_TEXTURE_SIDE} pixels a side, 1 GiB decoded): {e}; scale it down in an image editor and export again"
        ),
        e => format!("{place} cannot be decoded: {e}"),
    })?;
    Ok(decoded.to_rgba8())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_encoded_texture_decodes_to_its_pixels_and_a_broken_one_is_refused() {
        let pixels = image::RgbaImage::from_fn(3, 2, |x, y| {
            image::Rgba([x as u8 * 80, y as u8 * 90, 7, 255])
        });
        let mut png = vec![];
        pixels
            .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .unwrap();
        let texture = Texture::encoded(png.clone(), "image 0".into()).unwrap();
        assert_eq!(texture.dimensions(), (3, 2));
        assert_eq!(*texture.pixels().unwrap(), pixels);
        // A whole header and half the pixels: read, and refused by the check.
        png.truncate(png.len() / 2);
        let broken = std::sync::Arc::new(Texture::encoded(png, "image 1 `face`".into()).unwrap());
        let whole = std::sync::Arc::new(texture);
        assert_eq!(check_all(std::slice::from_ref(&whole)), Ok(()));
        let why = check_all(&[whole, broken]).unwrap_err();
        assert!(why.starts_with("image 1 `face` cannot be decoded"), "{why}");
    }
}
