//! What the participant page is told, as JSON: the study once (the protocol's texts,
//! questions, questionnaires and timeline, as the protocol file gave them) and, after every
//! event, the session's screen — for a trial its stimuli's addresses and this participant's
//! option orders — with how many trials the server holds. Pure.

use std::collections::BTreeMap;

use protocols::Protocol;
use serde::Serialize;

use crate::session::{Screen, Session};

/// The study as the page runs it.
#[derive(Debug, Serialize)]
pub struct StudyView<'p> {
    pub study_id: &'p str,
    pub title: &'p str,
    pub texts: &'p protocols::texts::Texts,
    pub questions: &'p [protocols::model::Question],
    pub questionnaires: &'p [protocols::questionnaire::Questionnaire],
    pub timeline: &'p protocols::texts::Timeline,
    pub break_message: Option<&'p str>,
    /// How many font files the protocol names (served as `/fonts/0`, `/fonts/1`, …).
    pub fonts: usize,
}

impl<'p> StudyView<'p> {
    pub fn of(protocol: &'p Protocol) -> Self {
        Self {
            study_id: &protocol.study.id,
            title: &protocol.study.title,
            texts: &protocol.texts,
            questions: &protocol.questions,
            questionnaires: &protocol.questionnaires,
            timeline: &protocol.timeline,
            break_message: protocol.breaks.as_ref().map(|b| b.message.as_str()),
            fonts: protocol.texts.fonts.len(),
        }
    }
}

/// One stimulus of a trial: its address on the server, whether it is a clip, and a clip's
/// frames and frame rate as its manifest lists them (for the page's frame log).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StimulusView {
    pub url: String,
    pub clip: bool,
    pub frames: u32,
    pub fps: Option<f64>,
}

/// A stimulus file's frames and frame rate, as its manifest lists them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClipTiming {
    pub frames: u32,
    pub fps: Option<f64>,
}

/// How a paired trial shows its two members (`stimuli` holds them in place order, `a` first).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairView {
    /// The preference question's labels of the places (`A`, `B` where it has none).
    pub labels: [String; 2],
    /// Seconds of blank between `a` and `b` shown one after the other; `None`: side by side.
    pub sequential_gap_s: Option<f64>,
}

/// The session's screen.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "screen", rename_all = "snake_case")]
pub enum ScreenView {
    Consent,
    Instructions {
        page: usize,
        last: bool,
    },
    Questionnaire {
        index: usize,
    },
    Trial {
        index: usize,
        /// Its number within its phase, and the phase's length.
        number: usize,
        of: usize,
        practice: bool,
        stimuli: Vec<StimulusView>,
        /// Question id → this participant's on-screen option order.
        option_orders: BTreeMap<String, Vec<String>>,
        /// A paired trial's layout: its members' place labels and, shown one after the
        /// other, the gap between them.
        pair: Option<PairView>,
    },
    AfterPractice,
    Break {
        done: usize,
        total: usize,
    },
    End,
    /// The participant declined, or the session was ended.
    Closed,
}

/// The state the page draws.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SessionView {
    #[serde(flatten)]
    pub screen: ScreenView,
    /// Trials the server holds, and the session's total.
    pub stored: usize,
    pub trials: usize,
    /// Where the page sends the participant once the session is over: only when every row
    /// is stored (the study link's completion address, its codes filled in).
    pub redirect: Option<String>,
    /// A questionnaire page's problems by field, in the participant's words.
    pub problems: Vec<(usize, String)>,
}

/// The address of a stimulus file (relative to the stimulus folder): each path segment
/// percent-encoded under `/media/`.
pub fn media_url(file: &str) -> String {
    file.split('/')
        .map(|segment| format!("/{}", percent_encoded(segment)))
        .fold(String::from("/media"), |url, part| url + &part)
}

/// `text` with every byte but RFC 3986's unreserved characters percent-encoded (a URL path
/// segment or query value).
pub fn percent_encoded(text: &str) -> String {
    text.bytes()
        .map(|b| {
            if b.is_ascii_alphanumeric() || b"-._~".contains(&b) {
                (b as char).to_string()
            } else {
                format!("%{b:02X}")
            }
        })
        .collect()
}

/// The screen of `session` (closed once `withdrawn`); `frames_of` gives a stimulus file's
/// frames and frame rate.
pub fn screen_view(
    session: &Session,
    withdrawn: bool,
    frames_of: &dyn Fn(&str) -> Option<ClipTiming>,
) -> ScreenView {
    if withdrawn {
        return ScreenView::Closed;
    }
    let schedule = session.schedule();
    match session.screen() {
        Screen::Consent => ScreenView::Consent,
        Screen::Instructions => {
            let page = session.instruction_page();
            ScreenView::Instructions {
                page,
                last: page + 1 >= session.protocol().texts.instructions.len(),
            }
        }
        Screen::Questionnaire { index } => ScreenView::Questionnaire { index: *index },
        Screen::Trial { index } => {
            let trial = &schedule.trials[*index];
            let of = schedule
                .trials
                .iter()
                .filter(|t| t.is_practice == trial.is_practice)
                .count();
            ScreenView::Trial {
                index: *index,
                number: trial.trial_number,
                of,
                practice: trial.is_practice,
                stimuli: trial
                    .files()
                    .into_iter()
                    .map(|file| {
                        let ClipTiming { frames, fps } = frames_of(file).unwrap_or(ClipTiming {
                            frames: 1,
                            fps: None,
                        });
                        StimulusView {
                            url: media_url(file),
                            clip: crate::media::kind_of(file)
                                == Some(crate::media::MediaKind::Clip),
                            frames,
                            fps,
                        }
                    })
                    .collect(),
                option_orders: schedule.option_orders.clone(),
                pair: trial
                    .pair
                    .as_ref()
                    .map(|_| pair_view(session.protocol(), &trial.stimulus_set)),
            }
        }
        Screen::AfterPractice { .. } => ScreenView::AfterPractice,
        Screen::Break { after_main, .. } => ScreenView::Break {
            done: *after_main,
            total: schedule.trials.iter().filter(|t| !t.is_practice).count(),
        },
        Screen::End => ScreenView::End,
    }
}

/// A paired set's layout and place labels (the preference question's option labels, as the
/// lab window draws them).
fn pair_view(protocol: &Protocol, set: &str) -> PairView {
    let labels = protocol
        .questions
        .iter()
        .find(|q| q.preference.is_some())
        .and_then(|q| match &q.kind {
            protocols::model::QuestionKind::Choice { options, .. } => Some([
                options.first()?.label.clone(),
                options.get(1)?.label.clone(),
            ]),
            _ => None,
        })
        .unwrap_or_else(|| ["A".to_owned(), "B".to_owned()]);
    PairView {
        labels,
        sequential_gap_s: protocol
            .stimulus_set(set)
            .and_then(|s| s.sequential_gap_s()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stimulus_address_encodes_each_segment() {
        assert_eq!(
            media_url("clips/mira anger.mp4"),
            "/media/clips/mira%20anger.mp4"
        );
        assert_eq!(
            media_url("images/表情.png"),
            "/media/images/%E8%A1%A8%E6%83%85.png"
        );
    }
}
