//! `[texts]` (every string checked for its placeholders; the fonts read and checked to be
//! TrueType/OpenType) and `[timeline]`.

use std::path::{Component, Path};

use toml::Spanned;

use crate::format::{RawTexts, RawTimeline, Str};
use crate::texts::{ClipPlayback, FontFile, Progress, SlowPreload, StimulusSize, Texts, Timeline};

use super::Validator;

/// The most a timeline duration may be (an hour): a longer one is a typo.
const MAX_MS: i64 = 3_600_000;

impl Validator<'_> {
    /// `[texts]` (`None` in the file: the format's defaults). `protocol_path` locates fonts.
    pub(crate) fn texts(
        &mut self,
        raw: Option<&Spanned<RawTexts>>,
        protocol_path: &Path,
        description: &str,
        has_practice: bool,
    ) -> Texts {
        if self.format_version < 2 {
            self.needs_format_2_at(raw.map(Spanned::span), "[texts]");
            return Texts::format_1(description);
        }
        let Some(raw) = raw else {
            self.error(
                0..0,
                "the protocol has no consent text",
                Some("add [texts] with consent = \"…\" (the information sheet) and agree = \"…\"; participants must not be shown the study's description, which states its hypothesis".to_owned()),
            );
            return Texts::default();
        };
        let t = raw.get_ref();
        let mut texts = Texts::default();
        match &t.consent {
            Some(consent) if !consent.get_ref().trim().is_empty() => {
                texts.consent = consent.get_ref().clone();
            }
            Some(consent) => {
                self.error(consent.span(), "the consent text is empty", None);
            }
            None => self.error(
                raw.span(),
                "[texts] has no `consent`",
                Some("add consent = \"…\": the information sheet participants agree to".to_owned()),
            ),
        }
        let set = |target: &mut String, value: &Option<Str>| {
            if let Some(v) = value {
                *target = v.get_ref().clone();
            }
        };
        set(&mut texts.consent_title, &t.consent_title);
        set(&mut texts.agree, &t.agree);
        set(&mut texts.instructions_title, &t.instructions_title);
        set(&mut texts.next, &t.next);
        set(&mut texts.begin, &t.begin);
        set(&mut texts.continue_label, &t.continue_label);
        set(&mut texts.practice_label, &t.practice);
        set(&mut texts.optional_label, &t.optional);
        set(&mut texts.break_title, &t.break_title);
        set(&mut texts.pause_title, &t.pause_title);
        set(&mut texts.pause, &t.pause);
        set(&mut texts.resume, &t.resume);
        set(&mut texts.end, &t.end);
        set(&mut texts.enter_hint, &t.enter_hint);
        set(&mut texts.progress, &t.progress);
        set(&mut texts.write_error, &t.write_error);
        set(&mut texts.answer_required, &t.answer_required);
        set(&mut texts.not_a_number, &t.not_a_number);
        set(&mut texts.whole_number, &t.whole_number);
        set(&mut texts.number_range, &t.number_range);
        set(&mut texts.too_long, &t.too_long);
        set(&mut texts.preloading, &t.preloading);
        set(&mut texts.slow_preload, &t.slow_preload);
        for (value, allowed) in [
            (&t.break_title, &["done", "total"][..]),
            (&t.progress, &["k", "n"][..]),
            (&t.write_error, &["error", "continue"][..]),
            (&t.not_a_number, &["value"][..]),
            (&t.number_range, &["min", "max"][..]),
            (&t.too_long, &["max", "length"][..]),
            (&t.preloading, &["percent"][..]),
        ] {
            if let Some(value) = value {
                self.placeholders(value, allowed);
            }
        }
        if let Some(pages) = &t.instructions {
            if pages.get_ref().is_empty() {
                self.error(
                    pages.span(),
                    "instructions has no pages",
                    Some("give one or more pages, e.g. instructions = [\"…\"]".to_owned()),
                );
            }
            texts.instructions = pages
                .get_ref()
                .iter()
                .map(|p| p.get_ref().clone())
                .collect();
        }
        if let Some(after) = &t.after_practice {
            if !has_practice {
                self.error(
                    after.span(),
                    "after_practice is shown after the practice trials, but the protocol has none",
                    Some("remove after_practice, or add a [practice] phase".to_owned()),
                );
            }
            texts.after_practice = Some(after.get_ref().clone());
        }
        if let Some(decline) = &t.decline {
            texts.decline = Some(decline.get_ref().clone());
        }
        for button in [
            &t.agree,
            &t.decline,
            &t.next,
            &t.begin,
            &t.continue_label,
            &t.resume,
        ] {
            if let Some(b) = button.as_ref().filter(|b| b.get_ref().trim().is_empty()) {
                self.error(
                    b.span(),
                    "a button label is empty",
                    Some("give the button a text".to_owned()),
                );
            }
        }
        let base = protocol_path.parent().unwrap_or(Path::new(""));
        for font in t.fonts.iter().flat_map(|f| f.get_ref()) {
            if let Some(file) = self.font(font, base) {
                texts.fonts.push(file);
            }
        }
        texts
    }

    /// A text's `{…}` placeholders are among `allowed` (otherwise they would show literally).
    pub(crate) fn placeholders(&mut self, value: &Str, allowed: &[&str]) {
        let template = crate::model::Template(value.get_ref().clone());
        let names = match template.placeholders() {
            Ok(names) => names,
            Err(_) => {
                self.error(
                    value.span(),
                    "unclosed `{` in a text",
                    Some("close it, or write the brace out of the text".to_owned()),
                );
                return;
            }
        };
        for name in names {
            if !allowed.contains(&name) {
                let list: Vec<String> = allowed.iter().map(|a| format!("{{{a}}}")).collect();
                self.error(
                    value.span(),
                    format!("`{{{name}}}` is not a placeholder of this text"),
                    Some(format!("this text may use {}", list.join(" and "))),
                );
            }
        }
    }

    pub(crate) fn font(&mut self, name: &Str, base: &Path) -> Option<FontFile> {
        let relative = Path::new(name.get_ref());
        if relative.is_absolute()
            || relative
                .components()
                .any(|c| !matches!(c, Component::Normal(_) | Component::CurDir))
        {
            self.error(
                name.span(),
                format!("font path `{}` is not inside the protocol's folder", name.get_ref()),
                Some("name the font relative to the protocol file, e.g. \"fonts/NotoSansSC-subset.otf\"".to_owned()),
            );
            return None;
        }
        let path = base.join(relative);
        let bytes = match std::fs::read(&path) {
            Ok(bytes) => bytes,
            Err(e) => {
                self.error(
                    name.span(),
                    format!("cannot read font file {}: {e}", path.display()),
                    Some("fonts are relative to the protocol file".to_owned()),
                );
                return None;
            }
        };
        // TrueType or OpenType (CFF), parsed whole: what egui and the report's plots draw.
        if ttf_parser::Face::parse(&bytes, 0).is_err() {
            self.error(
                name.span(),
                format!("{} is not a TrueType or OpenType font", path.display()),
                Some(
                    "use a complete .ttf or .otf file (WOFF must be decompressed first)".to_owned(),
                ),
            );
            return None;
        }
        Some(FontFile {
            name: name.get_ref().clone(),
            path,
            bytes,
        })
    }

    /// `[timeline]` (`None`: today's behaviour).
    pub(crate) fn timeline(&mut self, raw: Option<&Spanned<RawTimeline>>) -> Timeline {
        let mut timeline = Timeline::default();
        let Some(raw) = raw else { return timeline };
        if self.format_version < 2 {
            self.needs_format_2_at(Some(raw.span()), "[timeline]");
            return timeline;
        }
        let t = raw.get_ref();
        let mut ms = |value: &Option<Spanned<i64>>, what: &str, zero_ok: bool| -> Option<f64> {
            let value = value.as_ref()?;
            let v = *value.get_ref();
            if v < 0 || (!zero_ok && v == 0) || v > MAX_MS {
                self.error(
                    value.span(),
                    format!(
                        "{what} must be {} milliseconds up to an hour, found {v}",
                        if zero_ok { "0 or more" } else { "1 or more" }
                    ),
                    None,
                );
                return None;
            }
            Some(v as f64 / 1000.0)
        };
        timeline.iti_s = ms(&t.iti_ms, "iti_ms", true).unwrap_or(0.0);
        timeline.fixation_s = ms(&t.fixation_ms, "fixation_ms", true).unwrap_or(0.0);
        timeline.stimulus_s = ms(&t.stimulus_ms, "stimulus_ms", false);
        timeline.timeout_s = ms(&t.timeout_ms, "timeout_ms", false);
        if let Some(budget) = ms(&t.preload_budget_ms, "preload_budget_ms", false) {
            timeline.preload_budget_s = budget;
        }
        if let Some(slow) = &t.slow_preload {
            timeline.slow_preload = match slow.get_ref().as_str() {
                "wait" => SlowPreload::Wait,
                "end" => SlowPreload::End,
                other => {
                    self.error(
                        slow.span(),
                        format!("unknown slow_preload `{other}`"),
                        Some(crate::diagnostic::suggestion_help(other, &["wait", "end"])),
                    );
                    SlowPreload::Wait
                }
            };
        }
        if let Some(clip) = &t.clip {
            timeline.clip = match clip.get_ref().as_str() {
                "once" => ClipPlayback::Once,
                "loop" => ClipPlayback::Loop,
                other => {
                    self.error(
                        clip.span(),
                        format!("unknown clip playback `{other}`"),
                        Some(crate::diagnostic::suggestion_help(other, &["once", "loop"])),
                    );
                    ClipPlayback::Once
                }
            };
        }
        timeline.stimulus_size = match (&t.stimulus_px, &t.stimulus_degrees) {
            (Some(_), Some(degrees)) => {
                self.error(
                    degrees.span(),
                    "the stimulus size is given twice, in pixels and in degrees",
                    Some("keep stimulus_px (the same pixels on every screen) or stimulus_degrees (the same visual angle)".to_owned()),
                );
                StimulusSize::Screen
            }
            (Some(px), None) => match u32::try_from(*px.get_ref()) {
                Ok(n) if (16..=8192).contains(&n) => StimulusSize::Pixels(n),
                _ => {
                    self.error(
                        px.span(),
                        format!("stimulus_px = {} must be 16 to 8192 pixels", px.get_ref()),
                        None,
                    );
                    StimulusSize::Screen
                }
            },
            (None, Some(degrees)) => {
                let d = *degrees.get_ref();
                if d > 0.0 && d <= 90.0 {
                    StimulusSize::Degrees(d)
                } else {
                    self.error(
                        degrees.span(),
                        format!("stimulus_degrees = {d} must be above 0 and at most 90 degrees of visual angle"),
                        None,
                    );
                    StimulusSize::Screen
                }
            }
            (None, None) => StimulusSize::Screen,
        };
        if let Some(progress) = &t.progress {
            timeline.progress = match progress.get_ref().as_str() {
                "none" => Progress::None,
                "text" => Progress::Text,
                "bar" => Progress::Bar,
                other => {
                    self.error(
                        progress.span(),
                        format!("unknown progress display `{other}`"),
                        Some(crate::diagnostic::suggestion_help(
                            other,
                            &["none", "text", "bar"],
                        )),
                    );
                    Progress::None
                }
            };
        }
        timeline
    }
}
