//! The preference figures of a paired protocol, per paired set: each pair's share preferring
//! its first level with the exact 95 % CI against the 50 % line, and each level's
//! Bradley–Terry scale value with its bootstrap interval against the reference's 0. Drawn as
//! [`super::plots`] draws, in pixel coordinates, the same code for PNG and SVG.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use protocols::Protocol;

use super::ReportError;
use super::plots::{centered, draw_label, figure, text};
use super::preferences::{Preferences, SetPreferences};

type DrawResult = Result<(), String>;

/// One row of a figure: its label, the point and its interval, on the figure's axis.
struct Row {
    label: String,
    point: f64,
    low: f64,
    high: f64,
}

/// A dot-and-whisker chart of `rows` on the axis `[lo, hi]` (tick labels by `tick`), with a
/// reference line at `at`.
fn dot_whisker<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    rows: &[Row],
    (lo, hi): (f64, f64),
    ticks: &[f64],
    tick: &dyn Fn(f64) -> String,
    at: f64,
) -> DrawResult {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (width, height) = root.dim_in_pixel();
    let (width, height) = (width as i32, height as i32);
    draw_label(&root, title, &centered(18.0), (width / 2, 20)).map_err(e)?;
    let (left, right, top, bottom) = (230, width - 30, 50, height - 50);
    let x_of = |v: f64| {
        left + ((v.clamp(lo, hi) - lo) / (hi - lo) * f64::from(right - left)).round() as i32
    };
    for &t in ticks {
        let x = x_of(t);
        root.draw(&PathElement::new(
            vec![(x, top), (x, bottom)],
            RGBColor(230, 230, 230),
        ))
        .map_err(e)?;
        draw_label(&root, &tick(t), &centered(13.0), (x, bottom + 16)).map_err(e)?;
    }
    let reference = x_of(at);
    root.draw(&PathElement::new(
        vec![(reference, top - 6), (reference, bottom)],
        RGBColor(120, 120, 120).stroke_width(2),
    ))
    .map_err(e)?;
    root.draw(&PathElement::new(
        vec![(left, bottom), (right, bottom)],
        BLACK,
    ))
    .map_err(e)?;
    let step = f64::from(bottom - top) / rows.len().max(1) as f64;
    let colour = RGBColor(33, 102, 172);
    for (i, row) in rows.iter().enumerate() {
        let y = top + (step * (i as f64 + 0.5)).round() as i32;
        draw_label(
            &root,
            &row.label,
            &text(14.0).pos(Pos::new(HPos::Right, VPos::Center)),
            (left - 12, y),
        )
        .map_err(e)?;
        if !(row.low.is_finite() && row.high.is_finite() && row.point.is_finite()) {
            continue;
        }
        root.draw(&PathElement::new(
            vec![(x_of(row.low), y), (x_of(row.high), y)],
            colour.stroke_width(3),
        ))
        .map_err(e)?;
        for end in [row.low, row.high] {
            let x = x_of(end);
            root.draw(&PathElement::new(
                vec![(x, y - 6), (x, y + 6)],
                colour.stroke_width(2),
            ))
            .map_err(e)?;
        }
        root.draw(&Circle::new((x_of(row.point), y), 6, colour.filled()))
            .map_err(e)?;
    }
    Ok(())
}

/// Writes each paired set's two figures into `dir`; returns the PNG file names.
pub fn write(
    protocol: &Protocol,
    preferences: &Preferences,
    dir: &Path,
) -> Result<Vec<String>, ReportError> {
    let label = |level: &str| {
        protocol
            .factors
            .iter()
            .flat_map(|f| &f.levels)
            .find(|l| l.name == level)
            .map_or_else(|| level.to_owned(), |l| l.label.clone())
    };
    let mut files = Vec::new();
    for SetPreferences {
        set,
        pairs,
        bradley_terry,
        intervals,
        ..
    } in &preferences.sets
    {
        let rows: Vec<Row> = pairs
            .iter()
            .map(|p| Row {
                label: format!("{} vs {}", label(&p.count.first), label(&p.count.second)),
                point: p.share_first,
                low: p.ci_low,
                high: p.ci_high,
            })
            .collect();
        let size = (900, 110 + 44 * rows.len().max(1) as u32);
        let title = format!("Share preferring the first level (95 % CI) · {set}");
        let percent = |v: f64| format!("{:.0} %", 100.0 * v);
        let ticks = [0.0, 0.25, 0.5, 0.75, 1.0];
        files.push(figure!(dir, format!("preference_{set}"), size, |root| {
            dot_whisker(root, &title, &rows, (0.0, 1.0), &ticks, &percent, 0.5)
        }));
        let (Ok(values), Some((bootstrap, _))) = (bradley_terry, intervals) else {
            continue;
        };
        let rows: Vec<Row> = values
            .iter()
            .zip(&bootstrap.intervals)
            .map(|(v, (_, low, high))| Row {
                label: label(&v.level),
                point: v.estimate,
                low: *low,
                high: *high,
            })
            .collect();
        let finite = rows
            .iter()
            .flat_map(|r| [r.low, r.high, r.point])
            .filter(|v| v.is_finite());
        let (lo, hi) = finite.fold((0.0f64, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
        let pad = ((hi - lo) * 0.08).max(0.1);
        let (lo, hi) = (lo - pad, hi + pad);
        // Round ticks: the smallest of 0.1, 0.2, 0.25, 0.5, 1, 2, 5 giving at most 6.
        let step = [0.1, 0.2, 0.25, 0.5, 1.0, 2.0, 5.0]
            .into_iter()
            .find(|s| (hi - lo) / s <= 6.0)
            .unwrap_or(10.0);
        let ticks: Vec<f64> = ((lo / step).ceil() as i64..=(hi / step).floor() as i64)
            .map(|k| k as f64 * step)
            .collect();
        let size = (900, 110 + 44 * rows.len().max(1) as u32);
        let title = format!("Bradley–Terry scale values (95 % bootstrap interval) · {set}");
        let number = |v: f64| format!("{v:.2}");
        files.push(figure!(dir, format!("scale_{set}"), size, |root| {
            dot_whisker(root, &title, &rows, (lo, hi), &ticks, &number, 0.0)
        }));
    }
    Ok(files)
}
