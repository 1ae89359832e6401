//! A sequential pair's first member: shown from its own onset (a clip for its length, an image
//! for the timeline's `stimulus_ms`, nothing for a stimulus the runner has no media of — the
//! simulator's), then the gap's blank, then the second member's first frame readied — after
//! which the trial's onset is the second member's and the runner goes on as for one stimulus.

use super::{Picture, Runner, StimulusArea, clock::Clock, store::SessionStore};

/// The first member of the current trial's sequential pair: when it appeared, and when it
/// ended (its last frame's due end, or its image's duration).
#[derive(Debug, Clone, Copy)]
pub(super) struct FirstMember {
    pub(super) trial: usize,
    pub(super) onset_s: f64,
    pub(super) ended_s: Option<f64>,
}

impl<S: SessionStore, C: Clock> Runner<S, C> {
    /// Shows the first member, then the gap; `true` once the second member is due and ready
    /// (its first frame handed over), when the trial's onset may be set.
    pub(super) fn first_member(
        &mut self,
        now: f64,
        index: usize,
        ids: &[&str],
        gap_s: f64,
    ) -> bool {
        if self.first.is_some_and(|f| f.trial != index) {
            self.first = None;
        }
        // The first clip's frame 0 goes to the front end before it shows.
        if let Some(a) = self.playing.first_mut().filter(|a| !a.ready()) {
            match a.first_frame(now) {
                Ok(Some(frame)) => self.fresh_frames.push((0, frame)),
                Ok(None) => {}
                Err(e) => self.media_error = Some(format!("{}: {e}", ids.first().unwrap_or(&""))),
            }
            self.time_driven = true;
            return false;
        }
        let first = *self.first.get_or_insert(FirstMember {
            trial: index,
            onset_s: now,
            ended_s: None,
        });
        let ended = match first.ended_s {
            Some(ended) => ended,
            None => {
                let shown_for = self.session.protocol().timeline.stimulus_s.unwrap_or(0.0);
                let ended = match self.playing.first_mut() {
                    Some(a) => {
                        let (fresh, changing) = a.advance(
                            ids.first().unwrap_or(&""),
                            first.onset_s,
                            now,
                            self.frame_log.as_deref(),
                            &mut self.notes,
                        );
                        if let Some(frame) = fresh {
                            self.fresh_frames.retain(|(m, _)| *m != 0);
                            self.fresh_frames.push((0, frame));
                        }
                        self.area = StimulusArea::Stimuli(vec![Picture::ClipFrame {
                            trial: index,
                            member: 0,
                            frame: a.on_screen(),
                        }]);
                        // Its last frame shows for its frame period before the gap.
                        (!changing).then(|| (first.onset_s + a.duration_s()).max(now))
                    }
                    None if now < first.onset_s + shown_for => {
                        self.area = StimulusArea::Stimuli(vec![Picture::Image {
                            trial: index,
                            member: 0,
                        }]);
                        None
                    }
                    None => Some(first.onset_s + shown_for),
                };
                let Some(ended) = ended else {
                    self.time_driven = true;
                    return false;
                };
                self.first = Some(FirstMember {
                    ended_s: Some(ended),
                    ..first
                });
                ended
            }
        };
        if now < ended {
            self.time_driven = true;
            return false; // the last frame is still up
        }
        self.area = StimulusArea::Empty;
        if now < ended + gap_s {
            self.time_driven = true;
            return false;
        }
        if let Some(b) = self.playing.get_mut(1).filter(|b| !b.ready()) {
            match b.first_frame(now) {
                Ok(Some(frame)) => self.fresh_frames.push((1, frame)),
                Ok(None) => {}
                Err(e) => self.media_error = Some(format!("{}: {e}", ids.get(1).unwrap_or(&""))),
            }
            self.time_driven = true;
            return false;
        }
        self.session
            .pair_onset_difference(1000.0 * (now - first.onset_s));
        true
    }

    /// When a sequential pair's presentation next changes without a frame to show — its
    /// image's end, the gap's end — for a front end on a manual clock (the simulator); `None`
    /// on other trials and once the second member has shown.
    pub fn sequential_due_s(&self) -> Option<f64> {
        if self.session.onset_s().is_some() {
            return None;
        }
        let trial = self.session.current_trial()?;
        let gap_s = self
            .session
            .protocol()
            .stimulus_set(&trial.stimulus_set)?
            .sequential_gap_s()?;
        let first = self.first?;
        match first.ended_s {
            Some(ended) => Some(ended + gap_s),
            None => {
                Some(first.onset_s + self.session.protocol().timeline.stimulus_s.unwrap_or(0.0))
            }
        }
    }
}
