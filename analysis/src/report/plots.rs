//! Figures: confusion-matrix heatmaps in the paper's panel layout (Human and each method ×
//! media) and bar charts of mean ± SD per method for each character. Drawn with plotters in
//! pixel coordinates, the same code for PNG and SVG, with an embedded font (egui's Ubuntu
//! Light) so the figures are identical on machines without system fonts. A label with
//! characters that font lacks (Chinese level labels, say) is drawn whole with the protocol
//! font (`[texts] fonts`) that lacks fewest of them: one font per label, as plotters draws, so
//! a protocol font for another script should carry ASCII too (the example's subset does).

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Once;

use ab_glyph::{Font, FontRef};

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use protocols::Protocol;

use super::confusion::ConfusionMatrix;
use super::{Measure, Report, ReportError};

const FONT: &str = "sans-serif";
static FONTS: Once = Once::new();

fn register_fonts() {
    FONTS.call_once(|| {
        for style in [FontStyle::Normal, FontStyle::Bold] {
            // The font is compiled in; registering it cannot fail unless the bytes are corrupt.
            let _ = plotters::style::register_font(FONT, style, epaint_default_fonts::UBUNTU_LIGHT);
        }
    });
}

/// Families registered for protocol fonts, by the font file's SHA-256 (plotters' registry
/// is process-wide and wants `'static` bytes, so each file is leaked once per process).
/// `None` records a file that could not be used, so it is tried (and leaked) at most once.
type Families = BTreeMap<String, Option<(&'static str, FontRef<'static>)>>;
static PROTOCOL_FAMILIES: std::sync::Mutex<Families> = std::sync::Mutex::new(BTreeMap::new());

thread_local! {
    /// The fallback fonts of the figures being drawn on this thread, in the protocol's order.
    static LABEL_FONTS: std::cell::RefCell<Vec<(&'static str, FontRef<'static>)>> =
        const { std::cell::RefCell::new(Vec::new()) };
}

/// Makes the protocol's fonts the fallbacks of the labels drawn next on this thread.
pub(crate) fn use_protocol_fonts(protocol: &Protocol) {
    register_fonts();
    let mut families = PROTOCOL_FAMILIES
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let fonts = protocol
        .texts
        .fonts
        .iter()
        .filter_map(|font| {
            let key = protocols::hex_sha256(&font.bytes);
            if let Some(known) = families.get(&key) {
                return known.clone();
            }
            // Parsed at load; one ab_glyph still cannot read is left out (and remembered), and
            // its labels fall back to the built-in font. Only a usable font is leaked.
            let usable = FontRef::try_from_slice(&font.bytes).is_ok().then(|| {
                let bytes: &'static [u8] = Box::leak(font.bytes.clone().into_boxed_slice());
                let family: &'static str =
                    Box::leak(format!("protocol-{}", &key[..16]).into_boxed_str());
                let parsed = FontRef::try_from_slice(bytes).ok()?;
                plotters::style::register_font(family, FontStyle::Normal, bytes).ok()?;
                Some((family, parsed))
            });
            let usable = usable.flatten();
            families.insert(key, usable.clone());
            usable
        })
        .collect();
    LABEL_FONTS.with(|l| *l.borrow_mut() = fonts);
}

/// The family that has a glyph for every character of `label`: the built-in font if it does,
/// else the protocol font that has the most of them (the first of equals).
fn family_for(label: &str) -> &'static str {
    static BUILT_IN: std::sync::OnceLock<Option<FontRef<'static>>> = std::sync::OnceLock::new();
    let missing = |font: &FontRef<'_>| {
        label
            .chars()
            .filter(|c| !c.is_whitespace() && font.glyph_id(*c).0 == 0)
            .count()
    };
    let built_in =
        BUILT_IN.get_or_init(|| FontRef::try_from_slice(epaint_default_fonts::UBUNTU_LIGHT).ok());
    let built_in_missing = built_in.as_ref().map_or(0, missing);
    if built_in_missing == 0 {
        return FONT;
    }
    LABEL_FONTS.with(|fonts| {
        fonts
            .borrow()
            .iter()
            .map(|(family, font)| (missing(font), *family))
            .filter(|(count, _)| *count < built_in_missing)
            .min_by_key(|(count, _)| *count)
            .map_or(FONT, |(_, family)| family)
    })
}

/// `area.draw_text`, in the family that draws `label` (see [`family_for`]).
fn draw_label<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    label: &str,
    style: &TextStyle<'_>,
    pos: (i32, i32),
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let family = family_for(label);
    if family == FONT {
        return area.draw_text(label, style, pos);
    }
    let font = FontDesc::new(
        FontFamily::Name(family),
        style.font.get_size(),
        FontStyle::Normal,
    )
    .transform(style.font.get_transform());
    let style = TextStyle {
        font,
        color: style.color,
        pos: style.pos,
    };
    area.draw_text(label, &style, pos)
}

type DrawResult = Result<(), String>;

fn text(size: f64) -> TextStyle<'static> {
    TextStyle::from((FONT, size).into_font()).color(&BLACK)
}

fn centered(size: f64) -> TextStyle<'static> {
    text(size).pos(Pos::new(HPos::Center, VPos::Center))
}

/// Sequential blue scale (ColorBrewer "Blues" end points) for 0..=100 %.
fn blue(percent: f64) -> RGBColor {
    let t = (percent / 100.0).clamp(0.0, 1.0);
    let mix = |a: u8, b: u8| (f64::from(a) + (f64::from(b) - f64::from(a)) * t).round() as u8;
    RGBColor(mix(247, 8), mix(251, 48), mix(255, 107))
}

/// Method colours (colour-blind safe, Okabe-Ito), cycled if a protocol has more methods.
const METHOD_COLOURS: [RGBColor; 5] = [
    RGBColor(230, 159, 0),
    RGBColor(0, 114, 178),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(86, 180, 233),
];

fn label_of<'a>(protocol: &'a Protocol, factor: &str, level: &'a str) -> &'a str {
    protocol
        .factor(factor)
        .and_then(|f| f.levels.iter().find(|l| l.name == level))
        .map_or(level, |l| l.label.as_str())
}

fn response_label<'a>(protocol: &'a Protocol, level: &'a str) -> &'a str {
    let options = match super::scored_choice(protocol).map(|q| &q.kind) {
        Some(protocols::model::QuestionKind::Choice { options, .. }) => options.as_slice(),
        _ => &[],
    };
    options
        .iter()
        .find(|o| o.name == level)
        .map_or(level, |o| o.label.as_str())
}

const CELL_W: i32 = 62;
const CELL_H: i32 = 40;
const ROW_LABEL_W: i32 = 96;
const TITLE_H: i32 = 34;
const COLUMN_LABEL_H: i32 = 78;

fn panel_size(m: &ConfusionMatrix) -> (i32, i32) {
    (
        ROW_LABEL_W + CELL_W * m.columns.len() as i32 + 16,
        TITLE_H + CELL_H * m.rows.len() as i32 + COLUMN_LABEL_H,
    )
}

fn heatmap_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    protocol: &Protocol,
    m: &ConfusionMatrix,
    title: &str,
) -> DrawResult {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    let (width, _) = panel_size(m);
    draw_label(
        area,
        title,
        &centered(18.0).pos(Pos::new(HPos::Center, VPos::Center)),
        (width / 2, TITLE_H / 2),
    )
    .map_err(e)?;
    for (r, row) in m.rows.iter().enumerate() {
        let y0 = TITLE_H + CELL_H * r as i32;
        draw_label(
            area,
            label_of(protocol, "emotion", row),
            &text(14.0).pos(Pos::new(HPos::Right, VPos::Center)),
            (ROW_LABEL_W - 8, y0 + CELL_H / 2),
        )
        .map_err(e)?;
        for (c, value) in m.percent[r].iter().enumerate() {
            let x0 = ROW_LABEL_W + CELL_W * c as i32;
            area.draw(&Rectangle::new(
                [(x0, y0), (x0 + CELL_W, y0 + CELL_H)],
                blue(*value).filled(),
            ))
            .map_err(e)?;
            area.draw(&Rectangle::new(
                [(x0, y0), (x0 + CELL_W, y0 + CELL_H)],
                RGBColor(255, 255, 255).stroke_width(1),
            ))
            .map_err(e)?;
            let colour = if *value > 55.0 { WHITE } else { BLACK };
            let n: u64 = m.counts[r].iter().sum();
            let shown = if n == 0 {
                "–".to_owned()
            } else {
                format!("{value:.0}")
            };
            draw_label(
                area,
                &shown,
                &centered(14.0).color(&colour),
                (x0 + CELL_W / 2, y0 + CELL_H / 2),
            )
            .map_err(e)?;
        }
    }
    let bottom = TITLE_H + CELL_H * m.rows.len() as i32;
    for (c, column) in m.columns.iter().enumerate() {
        let x = ROW_LABEL_W + CELL_W * c as i32 + CELL_W / 2;
        // Vertical labels: eight full emotion names do not fit side by side.
        let style = text(13.0)
            .transform(FontTransform::Rotate270)
            .pos(Pos::new(HPos::Right, VPos::Center));
        draw_label(
            area,
            response_label(protocol, column),
            &style,
            (x, bottom + 6),
        )
        .map_err(e)?;
    }
    Ok(())
}

fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    x: i32,
    y: i32,
    height: i32,
) -> DrawResult {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    let steps = 100;
    for i in 0..steps {
        let y0 = y + height - (height * (i + 1)) / steps;
        let y1 = y + height - (height * i) / steps;
        area.draw(&Rectangle::new(
            [(x, y0), (x + 22, y1)],
            blue(f64::from(i) + 0.5).filled(),
        ))
        .map_err(e)?;
    }
    area.draw(&Rectangle::new(
        [(x, y), (x + 22, y + height)],
        BLACK.stroke_width(1),
    ))
    .map_err(e)?;
    for tick in [0, 25, 50, 75, 100] {
        let ty = y + height - height * tick / 100;
        area.draw(&PathElement::new(vec![(x + 22, ty), (x + 28, ty)], BLACK))
            .map_err(e)?;
        draw_label(
            area,
            &format!("{tick}"),
            &text(13.0).pos(Pos::new(HPos::Left, VPos::Center)),
            (x + 31, ty),
        )
        .map_err(e)?;
    }
    let style = text(14.0)
        .transform(FontTransform::Rotate270)
        .pos(Pos::new(HPos::Center, VPos::Center));
    draw_label(
        area,
        "% of trials per intended emotion",
        &style,
        (x + 70, y + height / 2),
    )
    .map_err(e)?;
    Ok(())
}

/// The confusion figure: a row per source (Human, then each method), a column per media.
fn confusion_figure<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    protocol: &Protocol,
    matrices: &[&ConfusionMatrix],
    media: &[String],
    sources: &[String],
    title: &str,
) -> DrawResult {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let Some(first) = matrices.first() else {
        return Ok(());
    };
    let (pw, ph) = panel_size(first);
    let top = 60;
    draw_label(
        &root,
        title,
        &centered(22.0),
        (pw * media.len() as i32 / 2 + 20, 18),
    )
    .map_err(e)?;
    let subtitle =
        "rows: intended emotion · columns: chosen expression · cells: % of the row's trials";
    draw_label(
        &root,
        subtitle,
        &centered(14.0).color(&RGBColor(80, 80, 80)),
        (pw * media.len() as i32 / 2 + 20, 42),
    )
    .map_err(e)?;
    for (r, source) in sources.iter().enumerate() {
        for (c, m) in media.iter().enumerate() {
            let Some(matrix) = matrices
                .iter()
                .find(|x| &x.media == m && &x.source == source)
            else {
                continue;
            };
            let x0 = 20 + pw * c as i32;
            let y0 = top + ph * r as i32;
            let panel = root.clone().shrink((x0, y0), (pw, ph));
            let media_label = protocol
                .between
                .as_ref()
                .and_then(|b| b.levels.iter().find(|l| &l.name == m))
                .map_or(m.as_str(), |l| l.label.as_str());
            heatmap_panel(
                &panel,
                protocol,
                matrix,
                &format!("{} · {media_label}", matrix.title),
            )?;
        }
    }
    colour_bar(
        &root,
        20 + pw * media.len() as i32 + 10,
        top + TITLE_H,
        ph * sources.len() as i32 - TITLE_H - COLUMN_LABEL_H,
    )?;
    root.present().map_err(e)
}

fn confusion_size(first: &ConfusionMatrix, media: usize, sources: usize) -> (u32, u32) {
    let (pw, ph) = panel_size(first);
    (
        (20 + pw * media as i32 + 130) as u32,
        (60 + ph * sources as i32 + 10) as u32,
    )
}

/// A bar chart of mean ± SD per method (bars) for each character (groups).
fn bar_chart<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    protocol: &Protocol,
    report: &Report,
    measure: Measure,
    media: &str,
) -> DrawResult {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (width, height) = root.dim_in_pixel();
    let (width, height) = (width as i32, height as i32);
    let Some(analysis) = report
        .analyses
        .iter()
        .find(|a| a.measure == measure && a.media == media)
    else {
        return Ok(());
    };
    let characters: Vec<&protocols::model::Level> = protocol
        .factor("character")
        .map(|f| f.levels.iter().collect())
        .unwrap_or_default();
    let methods: Vec<&protocols::model::Level> = protocol
        .factor("method")
        .map(|f| f.levels.iter().collect())
        .unwrap_or_default();
    let media_label = protocol
        .between
        .as_ref()
        .and_then(|b| b.levels.iter().find(|l| l.name == media))
        .map_or(media, |l| l.label.as_str());
    draw_label(
        &root,
        &format!(
            "{} · {media_label} (mean ± SD, n = {})",
            measure.title(),
            analysis.n
        ),
        &centered(20.0),
        (width / 2, 22),
    )
    .map_err(e)?;
    let (left, right, top, bottom) = (80, width - 20, 60, height - 90);
    let (_, hi) = measure.range();
    // Bars start at zero on both scales, so their lengths compare.
    let scale_lo = 0.0;
    let y_of = |v: f64| {
        bottom - ((v - scale_lo) / (hi - scale_lo) * f64::from(bottom - top)).round() as i32
    };
    // Axes and grid.
    let ticks: Vec<f64> = if measure == Measure::Recognition {
        (0..=5).map(|i| f64::from(i) * 0.2).collect()
    } else {
        (0..=7).map(f64::from).collect()
    };
    for t in &ticks {
        let y = y_of(*t);
        root.draw(&PathElement::new(
            vec![(left, y), (right, y)],
            RGBColor(225, 225, 225),
        ))
        .map_err(e)?;
        let label = if measure == Measure::Recognition {
            format!("{t:.1}")
        } else {
            format!("{t:.0}")
        };
        draw_label(
            &root,
            &label,
            &text(14.0).pos(Pos::new(HPos::Right, VPos::Center)),
            (left - 8, y),
        )
        .map_err(e)?;
    }
    root.draw(&PathElement::new(
        vec![(left, top), (left, bottom), (right, bottom)],
        BLACK,
    ))
    .map_err(e)?;
    let axis_label = match measure {
        Measure::Recognition => "Proportion recognised",
        Measure::Intensity => "Intensity (1–7)",
        Measure::Appeal => "Appeal (1–7)",
    };
    draw_label(
        &root,
        axis_label,
        &text(15.0)
            .transform(FontTransform::Rotate270)
            .pos(Pos::new(HPos::Center, VPos::Center)),
        (22, (top + bottom) / 2),
    )
    .map_err(e)?;
    let group_w = (right - left) / characters.len().max(1) as i32;
    let bar_w = (group_w - 30) / methods.len().max(1) as i32;
    for (g, character) in characters.iter().enumerate() {
        let gx = left + group_w * g as i32 + 15;
        let role = protocol
            .factor("character")
            .and_then(|f| f.role_of(&character.name))
            .map_or("", |r| r.as_str());
        draw_label(
            &root,
            &character.label,
            &centered(15.0),
            (gx + (group_w - 30) / 2, bottom + 18),
        )
        .map_err(e)?;
        draw_label(
            &root,
            &format!("({role})"),
            &centered(12.0).color(&RGBColor(90, 90, 90)),
            (gx + (group_w - 30) / 2, bottom + 36),
        )
        .map_err(e)?;
        for (b, method) in methods.iter().enumerate() {
            let Some(d) = analysis.by_method_character.iter().find(|d| {
                d.levels.get("method") == Some(&method.name)
                    && d.levels.get("character") == Some(&character.name)
            }) else {
                continue;
            };
            let x0 = gx + bar_w * b as i32;
            let colour = METHOD_COLOURS[b % METHOD_COLOURS.len()];
            root.draw(&Rectangle::new(
                [(x0 + 2, y_of(d.mean)), (x0 + bar_w - 2, bottom)],
                colour.filled(),
            ))
            .map_err(e)?;
            let cx = x0 + bar_w / 2;
            let (y_hi, y_lo) = (
                y_of((d.mean + d.sd).min(hi)),
                y_of((d.mean - d.sd).max(scale_lo)),
            );
            root.draw(&PathElement::new(
                vec![(cx, y_hi), (cx, y_lo)],
                BLACK.stroke_width(2),
            ))
            .map_err(e)?;
            root.draw(&PathElement::new(
                vec![(cx - 6, y_hi), (cx + 6, y_hi)],
                BLACK.stroke_width(2),
            ))
            .map_err(e)?;
            root.draw(&PathElement::new(
                vec![(cx - 6, y_lo), (cx + 6, y_lo)],
                BLACK.stroke_width(2),
            ))
            .map_err(e)?;
        }
    }
    // Legend, below the axis.
    let mut lx = left;
    for (b, method) in methods.iter().enumerate() {
        let colour = METHOD_COLOURS[b % METHOD_COLOURS.len()];
        root.draw(&Rectangle::new(
            [(lx, height - 34), (lx + 18, height - 16)],
            colour.filled(),
        ))
        .map_err(e)?;
        draw_label(
            &root,
            &method.label,
            &text(14.0).pos(Pos::new(HPos::Left, VPos::Center)),
            (lx + 24, height - 25),
        )
        .map_err(e)?;
        lx += 40 + 8 * method.label.chars().count() as i32;
    }
    root.present().map_err(e)
}

/// Draws a figure to `<stem>.png` and `<stem>.svg`; returns the PNG's file name.
macro_rules! figure {
    ($dir:expr, $stem:expr, $size:expr, |$root:ident| $body:expr) => {{
        let png = $dir.join(format!("{}.png", $stem));
        let svg = $dir.join(format!("{}.svg", $stem));
        let fail = |path: &Path, message: String| ReportError::Write {
            path: path.to_path_buf(),
            message,
        };
        {
            let $root = BitMapBackend::new(&png, $size).into_drawing_area();
            $body.map_err(|m| fail(&png, m))?;
        }
        {
            let $root = SVGBackend::new(&svg, $size).into_drawing_area();
            $body.map_err(|m| fail(&svg, m))?;
        }
        format!("{}.png", $stem)
    }};
}

/// Writes every figure into `dir`; returns the PNG file names in report order.
pub fn write_figures(
    protocol: &Protocol,
    report: &Report,
    dir: &Path,
) -> Result<Vec<String>, ReportError> {
    use_protocol_fonts(protocol);
    let mut files = Vec::new();
    let media: Vec<String> = report.participants_by_media.keys().cloned().collect();
    let declared: Vec<String> = protocol
        .between
        .as_ref()
        .map(|b| {
            b.levels
                .iter()
                .map(|l| l.name.clone())
                .filter(|l| media.contains(l))
                .collect()
        })
        .unwrap_or_default();
    let media = if declared.is_empty() { media } else { declared };
    let mut sources = vec!["human".to_owned()];
    sources.extend(
        protocol
            .factor("method")
            .map(|f| f.levels.iter().map(|l| l.name.clone()).collect::<Vec<_>>())
            .unwrap_or_default(),
    );
    let overall: Vec<&ConfusionMatrix> = report
        .confusion
        .iter()
        .filter(|m| m.character.is_none())
        .collect();
    if let Some(first) = overall.first() {
        let size = confusion_size(first, media.len(), sources.len());
        files.push(figure!(dir, "confusion", size, |root| confusion_figure(
            root,
            protocol,
            &overall,
            &media,
            &sources,
            "Perceived expression (% of trials per intended emotion)"
        )));
    }
    let characters: Vec<String> = report
        .confusion
        .iter()
        .filter_map(|m| m.character.clone())
        .fold(Vec::new(), |mut acc, c| {
            if !acc.contains(&c) {
                acc.push(c);
            }
            acc
        });
    for character in &characters {
        let matrices: Vec<&ConfusionMatrix> = report
            .confusion
            .iter()
            .filter(|m| m.character.as_ref() == Some(character))
            .collect();
        let Some(first) = matrices.first() else {
            continue;
        };
        let size = confusion_size(first, media.len(), sources.len() - 1);
        let title = format!(
            "Perceived expression · {}",
            label_of(protocol, "character", character)
        );
        files.push(figure!(
            dir,
            format!("confusion_{character}"),
            size,
            |root| confusion_figure(root, protocol, &matrices, &media, &sources[1..], &title)
        ));
    }
    for measure in Measure::ALL {
        for m in &media {
            files.push(figure!(
                dir,
                format!("bars_{}_{m}", measure.name()),
                (900, 520),
                |root| bar_chart(root, protocol, report, measure, m)
            ));
        }
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Labels the built-in font cannot draw go to the protocol's font; others stay put.
    #[test]
    fn labels_fall_back_to_the_protocols_fonts_per_label() {
        let zh = protocols::load(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("../protocols/examples/zh-expression.toml"),
        )
        .expect("the Chinese example loads");
        use_protocol_fonts(&zh);
        assert!(family_for("高兴").starts_with("protocol-"));
        assert!(family_for("第 1 题").starts_with("protocol-"));
        assert_eq!(family_for("Anger · Ärger · Гнев · Θυμός"), FONT);
        // Without the protocol's font there is nothing better than the built-in one.
        use_protocol_fonts(&protocols::miencap().expect("the reference loads"));
        assert_eq!(family_for("高兴"), FONT);
    }
}
