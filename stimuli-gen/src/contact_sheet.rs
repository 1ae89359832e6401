//! `contact-sheet.png`: every rendered apex frame at a glance, one row per character × method
//! (and one for the human stimuli), one column per emotion, labelled.

use ab_glyph::{Font, FontRef, PxScale, ScaleFont, point};

/// One apex frame and where it goes.
#[derive(Debug, Clone)]
pub struct Tile {
    pub row: String,
    pub column: String,
    pub rgb: Vec<u8>,
}

const THUMB: u32 = 168;
const LABEL_W: u32 = 190;
const HEADER_H: u32 = 34;

/// Lays the tiles out (rows in first-seen order, columns in `columns` order) and encodes a PNG.
pub fn compose(tiles: &[Tile], columns: &[String], size: u32) -> anyhow::Result<Vec<u8>> {
    let mut rows: Vec<&str> = vec![];
    for t in tiles {
        if !rows.contains(&t.row.as_str()) {
            rows.push(&t.row);
        }
    }
    let mut columns: Vec<String> = columns.to_vec();
    for t in tiles {
        if !columns.contains(&t.column) {
            columns.push(t.column.clone());
        }
    }
    let width = LABEL_W + THUMB * columns.len() as u32;
    let height = HEADER_H + THUMB * rows.len() as u32;
    let mut sheet = image::RgbImage::from_pixel(width, height, image::Rgb([24, 24, 28]));
    let font = FontRef::try_from_slice(epaint_default_fonts::UBUNTU_LIGHT)?;
    for (c, name) in columns.iter().enumerate() {
        text(
            &mut sheet,
            &font,
            name,
            LABEL_W + c as u32 * THUMB + 8,
            8,
            20.0,
        );
    }
    for (r, name) in rows.iter().enumerate() {
        text(
            &mut sheet,
            &font,
            name,
            8,
            HEADER_H + r as u32 * THUMB + THUMB / 2 - 10,
            19.0,
        );
    }
    for t in tiles {
        let Some(r) = rows.iter().position(|n| *n == t.row) else {
            continue;
        };
        let Some(c) = columns.iter().position(|n| *n == t.column) else {
            continue;
        };
        let Some(full) = image::RgbImage::from_raw(size, size, t.rgb.clone()) else {
            continue;
        };
        // The face fills the middle of the frame: crop a little before shrinking.
        let crop = size * 7 / 8;
        let offset = (size - crop) / 2;
        let cropped = image::imageops::crop_imm(&full, offset, offset / 2, crop, crop).to_image();
        let thumb = image::imageops::resize(
            &cropped,
            THUMB - 4,
            THUMB - 4,
            image::imageops::FilterType::Triangle,
        );
        image::imageops::overlay(
            &mut sheet,
            &thumb,
            (LABEL_W + c as u32 * THUMB + 2) as i64,
            (HEADER_H + r as u32 * THUMB + 2) as i64,
        );
    }
    let mut bytes = Vec::new();
    sheet.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )?;
    Ok(bytes)
}

/// The 68 landmarks drawn on a render as yellow dots, each numbered (the review image of
/// `stimuli-gen landmarks`).
pub fn numbered_landmarks(
    image: &mut image::RgbImage,
    points: &[[f32; 2]; 68],
) -> anyhow::Result<()> {
    let font = FontRef::try_from_slice(epaint_default_fonts::UBUNTU_LIGHT)?;
    let px = (image.width() as f32 / 64.0).max(9.0);
    let side = image.width().max(image.height()) as f32;
    for (k, p) in points.iter().enumerate() {
        // A point far off the picture (or not finite) is not drawn.
        if !p.iter().all(|c| c.is_finite() && c.abs() < 4.0 * side) {
            continue;
        }
        let (x, y) = (p[0].round() as i64, p[1].round() as i64);
        for dy in -2i64..=2 {
            for dx in -2i64..=2 {
                let (u, v) = (x + dx, y + dy);
                if dx * dx + dy * dy <= 5
                    && u >= 0
                    && v >= 0
                    && (u as u32) < image.width()
                    && (v as u32) < image.height()
                {
                    image.put_pixel(u as u32, v as u32, image::Rgb([255, 220, 0]));
                }
            }
        }
        draw_text(
            image,
            &font,
            &k.to_string(),
            (x + 3).max(0) as u32,
            (y - px as i64).max(0) as u32,
            px,
            [255, 220, 0],
        );
    }
    Ok(())
}

/// Draws `s` with its top-left at (x, y), light grey on the dark background.
fn text(img: &mut image::RgbImage, font: &FontRef, s: &str, x: u32, y: u32, px: f32) {
    draw_text(img, font, s, x, y, px, [225, 225, 225]);
}

/// Draws `s` with its top-left at (x, y) in `colour`.
fn draw_text(
    img: &mut image::RgbImage,
    font: &FontRef,
    s: &str,
    x: u32,
    y: u32,
    px: f32,
    colour: [u8; 3],
) {
    let scaled = font.as_scaled(PxScale::from(px));
    let mut caret = x as f32;
    let baseline = y as f32 + scaled.ascent();
    for ch in s.chars() {
        let id = scaled.glyph_id(ch);
        let glyph = id.with_scale_and_position(px, point(caret, baseline));
        caret += scaled.h_advance(id);
        if let Some(outline) = font.outline_glyph(glyph) {
            let bounds = outline.px_bounds();
            outline.draw(|gx, gy, coverage| {
                let (px_x, px_y) = (
                    bounds.min.x as i64 + gx as i64,
                    bounds.min.y as i64 + gy as i64,
                );
                if px_x >= 0
                    && px_y >= 0
                    && (px_x as u32) < img.width()
                    && (px_y as u32) < img.height()
                {
                    let p = img.get_pixel_mut(px_x as u32, px_y as u32);
                    for (channel, target) in p.0.iter_mut().zip(colour) {
                        let v = *channel as f32 + (target as f32 - *channel as f32) * coverage;
                        *channel = v as u8;
                    }
                }
            });
        }
    }
}
