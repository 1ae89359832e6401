//! Figures: confusion-matrix heatmaps in the plan's panel layout (panels down by stimulus set
//! or a factor's levels, across by the between levels) and bar charts of mean ± SD per level
//! of the plan's bar factor, grouped by another, on each measure's own range (a paired
//! protocol's preference figures are `preference_plots`'s, drawn with these helpers). Drawn with plotters in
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
use super::{ALL, Analysis, Report, ReportError, group_label, label_of};

pub(crate) const FONT: &str = "sans-serif";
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
pub(crate) fn draw_label<DB: DrawingBackend>(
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

pub(crate) fn text(size: f64) -> TextStyle<'static> {
    TextStyle::from((FONT, size).into_font()).color(&BLACK)
}

pub(crate) fn centered(size: f64) -> TextStyle<'static> {
    text(size).pos(Pos::new(HPos::Center, VPos::Center))
}

/// Sequential blue scale (ColorBrewer "Blues" end points) for 0..=100 %.
fn blue(percent: f64) -> RGBColor {
    let t = (percent / 100.0).clamp(0.0, 1.0);
    let mix = |a: u8, b: u8| (f64::from(a) + (f64::from(b) - f64::from(a)) * t).round() as u8;
    RGBColor(mix(247, 8), mix(251, 48), mix(255, 107))
}

/// Bar colours (colour-blind safe, Okabe-Ito), cycled if a factor has more levels.
const BAR_COLOURS: [RGBColor; 5] = [
    RGBColor(230, 159, 0),
    RGBColor(0, 114, 178),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(86, 180, 233),
];

fn response_label<'a>(protocol: &'a Protocol, question: &str, level: &'a str) -> &'a str {
    let options = match protocol.question(question).map(|q| &q.kind) {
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
            label_of(protocol, &m.target_factor, row),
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
            response_label(protocol, &m.question, column),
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
    caption: &str,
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
    draw_label(area, caption, &style, (x + 70, y + height / 2)).map_err(e)?;
    Ok(())
}

/// One panel of a confusion figure: its grid place, matrix and title.
struct Panel<'m> {
    row: usize,
    column: usize,
    matrix: &'m ConfusionMatrix,
    title: String,
}

/// The confusion figure: panels on a grid of `rows` × `columns`.
fn confusion_figure<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    protocol: &Protocol,
    panels: &[Panel<'_>],
    (rows, columns): (usize, usize),
    title: &str,
) -> DrawResult {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let Some(first) = panels.first().map(|p| p.matrix) else {
        return Ok(());
    };
    let (pw, ph) = panel_size(first);
    let top = 60;
    let centre = root.dim_in_pixel().0 as i32 / 2;
    draw_label(&root, title, &centered(22.0), (centre, 18)).map_err(e)?;
    let target = first.target_factor.as_str();
    let subtitle = format!(
        "rows: {target} · columns: the answer to {} · cells: % of the row's trials",
        first.question
    );
    draw_label(
        &root,
        &subtitle,
        &centered(14.0).color(&RGBColor(80, 80, 80)),
        (centre, 42),
    )
    .map_err(e)?;
    for panel in panels {
        let x0 = 20 + pw * panel.column as i32;
        let y0 = top + ph * panel.row as i32;
        let area = root.clone().shrink((x0, y0), (pw, ph));
        heatmap_panel(&area, protocol, panel.matrix, &panel.title)?;
    }
    colour_bar(
        &root,
        20 + pw * columns as i32 + 10,
        top + TITLE_H,
        ph * rows as i32 - TITLE_H - COLUMN_LABEL_H,
        &format!("% of trials per {target} level"),
    )?;
    root.present().map_err(e)
}

/// The grid of one figure's matrices: a row per panel name; across, the between groups, or
/// (with the plan's `columns`) that factor's levels — a panel without it in the first column.
fn layout<'m>(
    protocol: &Protocol,
    matrices: &[&'m ConfusionMatrix],
    groups: &[String],
    columns_factor: Option<&str>,
) -> (Vec<Panel<'m>>, (usize, usize)) {
    let names = unique(matrices.iter().map(|m| m.panel.clone()));
    let across: Vec<String> = match columns_factor {
        Some(f) => protocol
            .factor(f)
            .map(|f| f.levels.iter().map(|l| l.name.clone()).collect())
            .unwrap_or_default(),
        None => groups.to_vec(),
    };
    let mut panels = Vec::new();
    for (row, name) in names.iter().enumerate() {
        for m in matrices.iter().filter(|m| &m.panel == name) {
            let (column, suffix) = match (columns_factor, &m.column_level) {
                (Some(f), Some(level)) => (
                    across.iter().position(|c| c == level).unwrap_or(0),
                    Some(label_of(protocol, f, level).to_owned()),
                ),
                (Some(_), None) => (0, None),
                (None, _) => (
                    across.iter().position(|g| g == &m.group).unwrap_or(0),
                    (m.group != ALL).then(|| group_label(protocol, &m.group).to_owned()),
                ),
            };
            panels.push(Panel {
                row,
                column,
                matrix: m,
                title: match suffix {
                    Some(s) => format!("{} · {s}", m.title),
                    None => m.title.clone(),
                },
            });
        }
    }
    (panels, (names.len(), across.len().max(1)))
}

/// Wide enough for the panels and the colour bar, and for the title over a single panel.
fn confusion_size(first: &ConfusionMatrix, groups: usize, panels: usize) -> (u32, u32) {
    let (pw, ph) = panel_size(first);
    (
        (20 + pw * groups as i32 + 130).max(720) as u32,
        (60 + ph * panels as i32 + 10) as u32,
    )
}

/// Ticks of a measure's axis: every point of an integer scale of up to 11 points, else six
/// evenly spaced values.
fn ticks(analysis: &Analysis) -> Vec<f64> {
    let (lo, hi) = analysis.measure.range;
    match analysis.measure.points {
        Some((a, b)) if b - a <= 10 => (a..=b).map(|x| x as f64).collect(),
        _ => (0..=5)
            .map(|i| lo + (hi - lo) * f64::from(i) / 5.0)
            .collect(),
    }
}

fn tick_label(value: f64) -> String {
    if value.fract() == 0.0 {
        format!("{value:.0}")
    } else if value.abs() < 10.0 {
        format!("{value:.1}")
    } else {
        format!("{value:.0}")
    }
}

/// A bar chart of mean ± SD per level of the plan's bar factor, grouped by another.
fn bar_chart<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    protocol: &Protocol,
    analysis: &Analysis,
    bars_factor: &str,
    groups_factor: Option<&str>,
) -> DrawResult {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (width, height) = root.dim_in_pixel();
    let (width, height) = (width as i32, height as i32);
    let Some(bar_factor) = protocol.factor(bars_factor) else {
        return Ok(());
    };
    let group_factor = groups_factor.and_then(|g| protocol.factor(g));
    let wanted: Vec<&str> = std::iter::once(bars_factor).chain(groups_factor).collect();
    let Some(table) = analysis.descriptives.iter().find(|t| {
        t.factors.len() == wanted.len() && wanted.iter().all(|w| t.factors.iter().any(|f| f == w))
    }) else {
        return Ok(());
    };
    let group_levels: Vec<Option<&protocols::model::Level>> = match group_factor {
        Some(f) => f.levels.iter().map(Some).collect(),
        None => vec![None],
    };
    let group_text = if analysis.group == ALL {
        String::new()
    } else {
        format!(" · {}", group_label(protocol, &analysis.group))
    };
    draw_label(
        &root,
        &format!(
            "{}{group_text} (mean ± SD, n = {})",
            analysis.measure.title, analysis.n
        ),
        &centered(20.0),
        (width / 2, 22),
    )
    .map_err(e)?;
    let (left, right, top, bottom) = (80, width - 20, 60, height - 90);
    let (lo, hi) = analysis.measure.range;
    // Bars start at zero where the range holds it, else at the range's low end.
    let baseline = 0.0_f64.clamp(lo, hi);
    let y_of = |v: f64| {
        bottom - ((v.clamp(lo, hi) - lo) / (hi - lo) * f64::from(bottom - top)).round() as i32
    };
    for t in ticks(analysis) {
        let y = y_of(t);
        root.draw(&PathElement::new(
            vec![(left, y), (right, y)],
            RGBColor(225, 225, 225),
        ))
        .map_err(e)?;
        draw_label(
            &root,
            &tick_label(t),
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
    draw_label(
        &root,
        &analysis.measure.title,
        &text(15.0)
            .transform(FontTransform::Rotate270)
            .pos(Pos::new(HPos::Center, VPos::Center)),
        (22, (top + bottom) / 2),
    )
    .map_err(e)?;
    let group_w = (right - left) / group_levels.len().max(1) as i32;
    let bar_w = (group_w - 30) / bar_factor.levels.len().max(1) as i32;
    for (g, group) in group_levels.iter().enumerate() {
        let gx = left + group_w * g as i32 + 15;
        if let (Some(level), Some(factor)) = (group, group_factor) {
            draw_label(
                &root,
                &level.label,
                &centered(15.0),
                (gx + (group_w - 30) / 2, bottom + 18),
            )
            .map_err(e)?;
            if let Some(role) = factor.role_of(&level.name) {
                draw_label(
                    &root,
                    &format!("({})", role.as_str()),
                    &centered(12.0).color(&RGBColor(90, 90, 90)),
                    (gx + (group_w - 30) / 2, bottom + 36),
                )
                .map_err(e)?;
            }
        }
        for (b, bar) in bar_factor.levels.iter().enumerate() {
            let Some(d) = table.rows.iter().find(|d| {
                d.levels.get(bars_factor) == Some(&bar.name)
                    && match (group, groups_factor) {
                        (Some(level), Some(f)) => d.levels.get(f) == Some(&level.name),
                        _ => true,
                    }
            }) else {
                continue;
            };
            let x0 = gx + bar_w * b as i32;
            let colour = BAR_COLOURS[b % BAR_COLOURS.len()];
            let (y_mean, y_base) = (y_of(d.mean), y_of(baseline));
            root.draw(&Rectangle::new(
                [
                    (x0 + 2, y_mean.min(y_base)),
                    (x0 + bar_w - 2, y_mean.max(y_base)),
                ],
                colour.filled(),
            ))
            .map_err(e)?;
            let cx = x0 + bar_w / 2;
            let (y_hi, y_lo) = (y_of(d.mean + d.sd), y_of(d.mean - d.sd));
            for path in [
                vec![(cx, y_hi), (cx, y_lo)],
                vec![(cx - 6, y_hi), (cx + 6, y_hi)],
                vec![(cx - 6, y_lo), (cx + 6, y_lo)],
            ] {
                root.draw(&PathElement::new(path, BLACK.stroke_width(2)))
                    .map_err(e)?;
            }
        }
    }
    // Legend, below the axis.
    let mut lx = left;
    for (b, bar) in bar_factor.levels.iter().enumerate() {
        let colour = BAR_COLOURS[b % BAR_COLOURS.len()];
        root.draw(&Rectangle::new(
            [(lx, height - 34), (lx + 18, height - 16)],
            colour.filled(),
        ))
        .map_err(e)?;
        draw_label(
            &root,
            &bar.label,
            &text(14.0).pos(Pos::new(HPos::Left, VPos::Center)),
            (lx + 24, height - 25),
        )
        .map_err(e)?;
        lx += 40 + 8 * bar.label.chars().count() as i32;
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
pub(crate) use figure;

/// Writes every figure into `dir`; returns the PNG file names in report order.
pub fn write_figures(
    protocol: &Protocol,
    report: &Report,
    dir: &Path,
) -> Result<Vec<String>, ReportError> {
    use_protocol_fonts(protocol);
    let mut files = Vec::new();
    let groups: Vec<String> = match &protocol.between {
        Some(b) => b
            .levels
            .iter()
            .map(|l| l.name.clone())
            .filter(|l| report.participants_by_group.get(l).is_some_and(|n| *n > 0))
            .collect(),
        None => vec![ALL.to_owned()],
    };
    let several = report.plan.confusions.len() > 1;
    for spec in &report.plan.confusions {
        let prefix = if several {
            format!("_{}", spec.question)
        } else {
            String::new()
        };
        let title = |q: &str| {
            protocol
                .question(q)
                .and_then(|q| q.correct_factor())
                .map_or_else(
                    || format!("Answers to {q}"),
                    |f| format!("Answers to {q} (% of trials per {f} level)"),
                )
        };
        let mine: Vec<&ConfusionMatrix> = report
            .confusion
            .iter()
            .filter(|m| m.question == spec.question)
            .collect();
        // With `columns`, one figure per between group; otherwise the groups are the columns.
        let figure_groups: Vec<Option<&String>> = if spec.columns.is_some() {
            groups.iter().map(Some).collect()
        } else {
            vec![None]
        };
        let splits: Vec<Option<(String, String)>> = std::iter::once(None)
            .chain(
                unique(mine.iter().filter_map(|m| m.split.clone()))
                    .into_iter()
                    .map(Some),
            )
            .collect();
        for group in &figure_groups {
            for split in &splits {
                let matrices: Vec<&ConfusionMatrix> = mine
                    .iter()
                    .copied()
                    .filter(|m| &m.split == split)
                    .filter(|m| group.is_none_or(|g| &m.group == g))
                    .collect();
                if matrices.is_empty() {
                    continue;
                }
                let (panels, grid) = layout(protocol, &matrices, &groups, spec.columns.as_deref());
                let Some(first) = panels.first() else {
                    continue;
                };
                let size = confusion_size(first.matrix, grid.1, grid.0);
                let mut stem = format!("confusion{prefix}");
                let mut title = title(&spec.question);
                if let Some(g) = group.filter(|g| g.as_str() != ALL) {
                    stem = format!("{stem}_{g}");
                    title = format!("{title} · {}", group_label(protocol, g));
                }
                if let Some((factor, level)) = split {
                    stem = format!("{stem}_{level}");
                    title = format!("{title} · {}", label_of(protocol, factor, level));
                }
                files.push(figure!(dir, stem, size, |root| confusion_figure(
                    root, protocol, &panels, grid, &title
                )));
            }
        }
    }
    for analysis in report.analyses.iter().filter(|a| !a.mixed) {
        let Some(spec) = report
            .plan
            .analyses
            .iter()
            .find(|s| s.id == analysis.analysis)
        else {
            continue;
        };
        if spec.bars.bars.is_empty() {
            continue;
        }
        files.push(figure!(
            dir,
            format!("bars_{}", analysis.stem),
            (900, 520),
            |root| bar_chart(
                root,
                protocol,
                analysis,
                &spec.bars.bars,
                spec.bars.groups.as_deref()
            )
        ));
    }
    Ok(files)
}

/// The distinct items, in order of first appearance.
fn unique<T: PartialEq>(items: impl Iterator<Item = T>) -> Vec<T> {
    let mut out = Vec::new();
    for item in items {
        if !out.contains(&item) {
            out.push(item);
        }
    }
    out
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
