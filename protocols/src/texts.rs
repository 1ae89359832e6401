//! What participants read and when they see it: every participant-facing text (`[texts]`, any
//! UTF-8, with the font files that draw it) and the trial timeline (`[timeline]`).
//!
//! Defaults are plain English texts and today's timeline (no fixation, the stimulus until
//! answered, a clip played once, no timeout, no inter-trial interval). A format 2 protocol must
//! write its own consent text: an information sheet is the lab's, and the study's description
//! (its hypothesis) must not be shown to participants by default.

use std::path::{Component, Path, PathBuf};

use serde::Serialize;
use toml::Spanned;

use crate::format::{RawTexts, RawTimeline, Str};
use crate::load::Validator;

/// Every participant-facing text of a session.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Texts {
    pub consent_title: String,
    /// The information sheet shown before consent.
    pub consent: String,
    /// The consent button: what the participant agrees to.
    pub agree: String,
    pub instructions_title: String,
    /// One or more pages.
    pub instructions: Vec<String>,
    /// The button to the next instruction page.
    pub next: String,
    /// The button on the last instruction page.
    pub begin: String,
    /// Shown once after the practice trials, before the main ones; `None`: no such screen.
    pub after_practice: Option<String>,
    /// The button that stores a trial's answers.
    pub continue_label: String,
    pub practice_label: String,
    /// Added to the prompt of a question with `required = false`.
    pub optional_label: String,
    /// Break heading; `{done}` and `{total}` are the main trials done and in all.
    pub break_title: String,
    pub pause_title: String,
    pub pause: String,
    pub resume: String,
    /// The last screen (thanks, debriefing).
    pub end: String,
    /// Beside a button that Enter also presses.
    pub enter_hint: String,
    /// The progress text; `{k}` and `{n}` are the trial number and count of the phase.
    pub progress: String,
    /// Shown on a trial whose answer could not be saved; `{error}` is the reason, `{continue}`
    /// the Continue button's label.
    pub write_error: String,
    /// Questionnaire messages under a field: not answered though required.
    pub answer_required: String,
    /// `{value}` is not a number.
    pub not_a_number: String,
    /// A fraction where a whole number is asked for.
    pub whole_number: String,
    /// Outside `{min}`–`{max}`.
    pub number_range: String,
    /// Longer than `{max}` characters (it has `{length}`).
    pub too_long: String,
    /// Font files (absolute paths, resolved next to the protocol) drawing these texts, in
    /// fallback order after the built-in fonts.
    pub fonts: Vec<FontFile>,
}

/// A font file a protocol names, read and checked at load.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FontFile {
    /// As written in the protocol.
    pub name: String,
    pub path: PathBuf,
    #[serde(skip)]
    pub bytes: Vec<u8>,
}

impl Texts {
    /// The texts of a format 1 protocol: as that format showed them (the study description
    /// on the consent screen).
    pub fn format_1(description: &str) -> Self {
        let description: Vec<&str> = description.split_whitespace().collect();
        Self {
            consent: format!(
                "{}\n\nYour answers are stored under a code, never your name. You may stop at any time.",
                description.join(" ")
            ),
            ..Self::default()
        }
    }
}

impl Default for Texts {
    fn default() -> Self {
        Self {
            consent_title: "Consent".into(),
            consent: String::new(),
            agree: "I agree to take part".into(),
            instructions_title: "Instructions".into(),
            instructions: vec![
                "You will see faces. Answer the questions below each one. Use the mouse, or the keys shown beside the answers; Enter continues.".into(),
            ],
            next: "Next".into(),
            begin: "Begin".into(),
            after_practice: None,
            continue_label: "Continue".into(),
            practice_label: "Practice trial".into(),
            optional_label: "(optional)".into(),
            break_title: "Break — {done} of {total} trials done".into(),
            pause_title: "Paused".into(),
            pause: "Everything answered so far is saved.".into(),
            resume: "Resume".into(),
            end: "Thank you — the session is complete.".into(),
            enter_hint: "or press Enter".into(),
            progress: "{k} / {n}".into(),
            write_error: "Could not save this answer: {error}. Nothing is lost; fix the problem and press {continue} again.".into(),
            answer_required: "Please answer this question.".into(),
            not_a_number: "“{value}” is not a number.".into(),
            whole_number: "Please enter a whole number.".into(),
            number_range: "Please enter a number from {min} to {max}.".into(),
            too_long: "Please shorten this to {max} characters (it has {length}).".into(),
            fonts: Vec::new(),
        }
    }
}

/// How a clip plays.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ClipPlayback {
    /// Once from the onset, then the last frame held.
    Once,
    /// From the start again at the end, until the trial ends.
    Loop,
}

/// How progress is shown on trial screens.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Progress {
    None,
    /// `texts.progress`, e.g. "12 / 91".
    Text,
    /// A thin bar.
    Bar,
}

/// The time course of every trial. Response times are measured from the stimulus onset.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Timeline {
    /// Blank screen before each trial but the session's first, in seconds.
    pub iti_s: f64,
    /// A fixation cross before each stimulus, in seconds (0: none).
    pub fixation_s: f64,
    /// An image shows this long, then a blank until the trial ends; `None`: until answered.
    pub stimulus_s: Option<f64>,
    pub clip: ClipPlayback,
    /// The trial ends this long after the onset, with status `timed_out` and whatever was
    /// answered; `None`: it waits for the answers.
    pub timeout_s: Option<f64>,
    pub progress: Progress,
    /// How large the (square) stimulus area is on screen.
    pub stimulus_size: StimulusSize,
}

/// The side of the square area a stimulus is fitted into (letterboxed, never stretched).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StimulusSize {
    /// 45 % of the screen height, leaving room for the questions.
    Screen,
    /// This many screen pixels.
    Pixels(u32),
    /// This many degrees of visual angle, through the lab machine's display profile
    /// ([`crate::display`]).
    Degrees(f64),
}

impl Default for Timeline {
    fn default() -> Self {
        Self {
            iti_s: 0.0,
            fixation_s: 0.0,
            stimulus_s: None,
            clip: ClipPlayback::Once,
            timeout_s: None,
            progress: Progress::None,
            stimulus_size: StimulusSize::Screen,
        }
    }
}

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
        for (value, allowed) in [
            (&t.break_title, &["done", "total"][..]),
            (&t.progress, &["k", "n"][..]),
            (&t.write_error, &["error", "continue"][..]),
            (&t.not_a_number, &["value"][..]),
            (&t.number_range, &["min", "max"][..]),
            (&t.too_long, &["max", "length"][..]),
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
        for button in [&t.agree, &t.next, &t.begin, &t.continue_label, &t.resume] {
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
    fn placeholders(&mut self, value: &Str, allowed: &[&str]) {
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

    fn font(&mut self, name: &Str, base: &Path) -> Option<FontFile> {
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
