//! The display profile of a lab machine (`<results>/display.toml`): the screen's physical size,
//! the viewing distance and the refresh rate the lab expects. A property of the computer, not
//! of the study, so it lives beside the results rather than in the protocol: a protocol that
//! sizes its stimuli in degrees of visual angle (`[timeline] stimulus_degrees`) gets the same
//! angle on every lab's screen.
//!
//! ```toml
//! width_cm = 53.1      # the visible picture, measured
//! height_cm = 29.9
//! distance_cm = 60     # eyes to screen (a chin rest keeps it)
//! refresh_hz = 60      # optional: the app warns when the measured rate differs
//! ```

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::diagnostic::{Diagnostic, SourceMap};

/// The profile's file name inside a results folder.
pub const DISPLAY_PROFILE: &str = "display.toml";

/// A lab machine's display, as measured by the lab.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisplayProfile {
    pub width_cm: f64,
    pub height_cm: f64,
    pub distance_cm: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refresh_hz: Option<f64>,
}

impl DisplayProfile {
    /// Parses and checks a profile; errors carry the file, line and column.
    pub fn parse(path: &Path, text: &str) -> Result<Self, Diagnostic> {
        let map = SourceMap::new(path, text);
        let profile: Self = toml::from_str(text).map_err(|e| {
            let span = e.span().unwrap_or(0..0);
            map.diagnostic(
                span,
                e.message().to_owned(),
                Some("a display profile holds width_cm, height_cm, distance_cm and optionally refresh_hz".into()),
            )
        })?;
        let checks = [
            ("width_cm", profile.width_cm, 1.0, 1000.0),
            ("height_cm", profile.height_cm, 1.0, 1000.0),
            ("distance_cm", profile.distance_cm, 5.0, 1000.0),
            (
                "refresh_hz",
                profile.refresh_hz.unwrap_or(60.0),
                10.0,
                1000.0,
            ),
        ];
        for (key, value, low, high) in checks {
            if !(low..=high).contains(&value) {
                // The key where it starts a line (not in a comment).
                let offset = text
                    .match_indices(key)
                    .find(|(i, _)| {
                        text[..*i].trim_end_matches([' ', '\t']).ends_with('\n') || *i == 0
                    })
                    .map_or(0, |(i, _)| i);
                return Err(map.diagnostic(
                    offset..offset + key.len(),
                    format!("{key} = {value} is outside {low}–{high}"),
                    Some("measure the screen's visible picture and the eyes' distance in centimetres".into()),
                ));
            }
        }
        Ok(profile)
    }

    /// The size in centimetres on the screen of a stimulus `degrees` wide, centred on the line
    /// of sight: 2·d·tan(θ/2) (the exact form; PsychoPy's `deg2cm` uses θ·d·π/180 unless
    /// `correctFlat`, within 1 % of this up to 10°).
    pub fn centimetres(&self, degrees: f64) -> f64 {
        2.0 * self.distance_cm * (degrees.to_radians() / 2.0).tan()
    }

    /// The same size in pixels of a screen `screen_width_px` pixels wide (square pixels).
    pub fn pixels(&self, degrees: f64, screen_width_px: f64) -> f64 {
        self.centimetres(degrees) * screen_width_px / self.width_cm
    }
}

/// The profile in `results`, if there is one: `Ok(None)` when the file does not exist.
pub fn read(results: &Path) -> Result<Option<DisplayProfile>, String> {
    let path = results.join(DISPLAY_PROFILE);
    match std::fs::read_to_string(&path) {
        Ok(text) => DisplayProfile::parse(&path, &text)
            .map(Some)
            .map_err(|d| d.to_string()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(format!("{}: cannot read: {e}", path.display())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn degrees_become_centimetres_and_pixels() {
        let profile = DisplayProfile {
            width_cm: 53.0,
            height_cm: 30.0,
            distance_cm: 57.0,
            refresh_hz: None,
        };
        // At 57 cm, 1 cm subtends about 1° (the rule of thumb behind the 57 cm chin rest).
        assert!((profile.centimetres(1.0) - 0.9948).abs() < 1e-4);
        // 10°: 2 · 57 · tan(5°) = 9.9738 cm; on a 1920 px wide, 53 cm screen 361.3 px.
        assert!((profile.centimetres(10.0) - 9.97376).abs() < 1e-4);
        assert!((profile.pixels(10.0, 1920.0) - 361.31).abs() < 0.01);
    }

    #[test]
    fn a_bad_profile_is_located() {
        let path = Path::new("results/display.toml");
        let typo = DisplayProfile::parse(path, "width_cm = 53\nheight_cm = 30\ndistanse_cm = 60\n")
            .unwrap_err();
        assert_eq!((typo.line, typo.column), (3, 1), "{typo}");
        assert!(
            typo.message.contains("unknown field `distanse_cm`"),
            "{typo}"
        );
        let small =
            DisplayProfile::parse(path, "width_cm = 53\nheight_cm = 30\ndistance_cm = 0.6\n")
                .unwrap_err();
        assert!(
            small
                .to_string()
                .contains("results/display.toml:3:1: distance_cm = 0.6 is outside 5–1000"),
            "{small}"
        );
        let good = DisplayProfile::parse(
            path,
            "width_cm = 53\nheight_cm = 30\ndistance_cm = 60\nrefresh_hz = 120\n",
        )
        .unwrap();
        assert_eq!(good.refresh_hz, Some(120.0));
    }
}
