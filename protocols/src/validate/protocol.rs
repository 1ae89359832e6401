//! The whole protocol, section by section: the study, then names, levels and questions; the
//! results columns; the stimulus sets; the phases; trial counts and breaks; `[simulation]`
//! and the report plan. A later stage runs only when the earlier ones are clean, so one
//! mistake gives one message.

use std::collections::BTreeMap;

use toml::Spanned;

use crate::design::phase_trials;
use crate::diagnostic::suggestion_help;
use crate::format::{RawPhase, RawProtocol};
use crate::model::{Breaks, Phase, Protocol, StimulusSet, Study};

use super::{CEILING_TRIALS_PER_SESSION, FORMAT_VERSION, READABLE_FORMAT_VERSIONS, Validator};

impl Validator<'_> {
    pub(crate) fn protocol(&mut self, raw: RawProtocol, sha256: String) -> Option<Protocol> {
        if !READABLE_FORMAT_VERSIONS.contains(raw.format_version.get_ref()) {
            self.error(
                raw.format_version.span(),
                format!(
                    "unsupported format_version {}; this version of Mien reads format_version 1 and 2",
                    raw.format_version.get_ref()
                ),
                Some(format!("write format_version = {FORMAT_VERSION}")),
            );
        }
        self.identifier(&raw.study.id, "study id");
        if raw.study.version.get_ref().trim().is_empty() {
            self.error(
                raw.study.version.span(),
                "study version is empty",
                Some("e.g. version = \"1.0.0\"".to_owned()),
            );
        }
        let study = Study {
            id: raw.study.id.get_ref().clone(),
            version: raw.study.version.get_ref().clone(),
            title: raw.study.title.clone(),
            description: raw.study.description.clone(),
        };

        self.limits(raw.limits.as_ref());
        // Stages: each later stage refers to what the earlier ones declare, so it runs only
        // when those are clean; one mistake gives one message, not a cascade.
        let factors = self.factors(&raw.factors);
        let between = raw.between.as_ref().and_then(|b| self.between(b, &factors));
        let questions = self.questions(&raw.questions, &factors);
        let mut factors = factors;
        if self.format_version < 2 {
            // Format 1's record wrote the scored factor as `target_<factor>`.
            for factor in &mut factors {
                if questions
                    .iter()
                    .any(|q| q.correct_factor() == Some(&factor.name))
                {
                    factor.column = format!("target_{}", factor.name);
                }
            }
        }
        let randomization = self.randomization(raw.randomization.as_ref(), &factors);
        let roles = self.roles_table(
            raw.roles.as_ref(),
            raw.factors.get_ref(),
            &factors,
            between.as_ref(),
        );
        if !self.diagnostics.is_empty() {
            return None;
        }
        self.results_columns(&raw, &factors, between.as_ref(), &questions);
        self.needs_format_2(&raw.simulation, "[simulation]");
        let has_practice = raw
            .practice
            .as_ref()
            .is_some_and(|p| !p.sets.get_ref().is_empty());
        let texts = self.texts(
            raw.texts.as_ref(),
            self.map.path(),
            &raw.study.description,
            has_practice,
        );
        let timeline = self.timeline(raw.timeline.as_ref());
        let questionnaires = self.questionnaires(raw.questionnaires.as_ref());
        if !self.diagnostics.is_empty() {
            return None;
        }
        let stimulus_sets = self.stimulus_sets(&raw.stimulus_sets, &factors, between.as_ref());
        if !self.diagnostics.is_empty() {
            return None;
        }
        let mut questions = questions;
        self.pairs_and_preferences(&raw, &stimulus_sets, &mut questions, &timeline);
        if !self.diagnostics.is_empty() {
            return None;
        }
        let practice = match &raw.practice {
            Some(p) => self.phase("practice", p, &stimulus_sets),
            None => Some(Phase {
                sets: Vec::new(),
                repeat: 1,
            }),
        };
        let main = self.phase("main", &raw.main, &stimulus_sets);
        if !self.diagnostics.is_empty() {
            return None;
        }
        self.timeline_fits_stimuli(raw.timeline.as_ref(), &timeline, &stimulus_sets);

        let (practice, main, randomization) = (practice?, main?, randomization?);
        let mut protocol = Protocol {
            study,
            factors,
            between,
            stimulus_sets,
            practice,
            main,
            questions,
            questionnaires,
            breaks: None,
            randomization,
            texts,
            timeline,
            simulation: crate::simulation::spec::SimulationSpec::default(),
            report: crate::analyses::ReportPlan::default(),
            roles,
            format_version: *raw.format_version.get_ref(),
            sha256,
        };
        // Sizes are counted before any trial list is built, so an absurd design is a message,
        // not an allocation failure.
        if !self.design_sizes(&raw, &protocol) {
            return None;
        }
        self.trial_counts(&raw, &protocol);
        if self.diagnostics.is_empty()
            && let Some(simulation) = &raw.simulation
            && let Some(spec) = self.simulation(simulation, &protocol)
        {
            protocol.simulation = spec;
        }
        if self.diagnostics.is_empty()
            && let Some(plan) = self.report_plan(
                raw.analyses.as_ref(),
                raw.confusions.as_ref(),
                raw.exclusions.as_ref(),
                &protocol,
            )
        {
            protocol.report = plan;
        }
        if let Some(breaks) = &raw.breaks {
            let main_count = phase_trials(&protocol, &protocol.main).len();
            if let Some(every) = self.positive(&breaks.every, "breaks.every") {
                if every >= main_count {
                    self.error(
                        breaks.every.span(),
                        format!("breaks.every = {every} but the main phase has {main_count} trials, so no break would ever be offered"),
                        Some(format!("use a number below {main_count}, or remove the [breaks] table")),
                    );
                }
                protocol.breaks = Some(Breaks {
                    every,
                    message: breaks.message.clone(),
                });
            }
        }
        Some(protocol)
    }

    /// `stimulus_ms` needs images and `clip = "loop"` needs clips among the stimulus files;
    /// otherwise the setting would silently do nothing.
    pub(crate) fn timeline_fits_stimuli(
        &mut self,
        raw: Option<&Spanned<crate::format::RawTimeline>>,
        timeline: &crate::texts::Timeline,
        sets: &[StimulusSet],
    ) {
        let Some(raw) = raw else { return };
        let templates: Vec<&str> = sets
            .iter()
            .flat_map(|s| s.files.values())
            .map(|t| t.0.as_str())
            .collect();
        let clips = templates.iter().any(|t| crate::model::is_clip_path(t));
        let images = templates.iter().any(|t| !crate::model::is_clip_path(t));
        if let (Some(_), false, Some(ms)) =
            (timeline.stimulus_s, images, &raw.get_ref().stimulus_ms)
        {
            self.error(
                ms.span(),
                "stimulus_ms limits how long an image shows, but every stimulus is a clip",
                Some("remove stimulus_ms (a clip plays once or loops: `clip`)".to_owned()),
            );
        }
        if let (crate::texts::ClipPlayback::Loop, false, Some(clip)) =
            (timeline.clip, clips, &raw.get_ref().clip)
        {
            self.error(
                clip.span(),
                "clip = \"loop\" loops clips, but every stimulus is an image",
                Some("remove `clip`, or name .mp4 files in the stimulus sets".to_owned()),
            );
        }
    }

    pub(crate) fn phase(
        &mut self,
        name: &str,
        raw: &RawPhase,
        sets: &[StimulusSet],
    ) -> Option<Phase> {
        if name == "main" && raw.sets.get_ref().is_empty() {
            self.error(
                raw.sets.span(),
                "the main phase names no stimulus sets",
                Some("e.g. sets = [\"human\", \"characters\"]".to_owned()),
            );
        }
        let ids: Vec<&str> = sets.iter().map(|s| s.id.as_str()).collect();
        let mut out = Vec::new();
        for set in raw.sets.get_ref() {
            if ids.contains(&set.get_ref().as_str()) {
                out.push(set.get_ref().clone());
            } else {
                self.error(
                    set.span(),
                    format!(
                        "{name} phase names stimulus set `{}`, which is not declared",
                        set.get_ref()
                    ),
                    Some(suggestion_help(set.get_ref(), &ids)),
                );
            }
        }
        let repeat = match &raw.repeat {
            None => 1,
            Some(r) => self.positive(r, "repeat")?,
        };
        Some(Phase { sets: out, repeat })
    }

    /// Every stimulus set and phase within [`MAX_TRIALS_PER_SESSION`], counted by
    /// multiplication (checked) before anything is expanded. False when one is not.
    pub(crate) fn design_sizes(&mut self, raw: &RawProtocol, protocol: &Protocol) -> bool {
        let errors_before = self.diagnostics.len();
        // A selecting set has per_cell stimuli in each cell of its crossing.
        let set_size = |set: &StimulusSet| -> Option<usize> {
            let copies = set.select.as_ref().map_or(1, |s| s.per_cell);
            set.cross.iter().try_fold(copies, |n, name| {
                n.checked_mul(protocol.factor(name).map_or(1, |f| f.levels.len()))
            })
        };
        for (set, raw_set) in protocol
            .stimulus_sets
            .iter()
            .zip(raw.stimulus_sets.get_ref())
        {
            let size = set_size(set);
            let limit = self.trials_per_session;
            if size.is_none_or(|n| n > limit) {
                let levels: Vec<String> = set
                    .cross
                    .iter()
                    .filter_map(|name| protocol.factor(name))
                    .map(|f| f.levels.len().to_string())
                    .collect();
                self.error(
                    raw_set.cross.as_ref().map_or(raw_set.id.span(), Spanned::span),
                    format!(
                        "stimulus set `{}` crosses {} levels, {} stimuli; a session has at most {limit} trials",
                        set.id,
                        levels.join(" × "),
                        size.map_or_else(|| "more than 2^64".to_owned(), |n| n.to_string())
                    ),
                    Some(format!("cross fewer factors or levels, or split the study; a design that really needs more sets [limits] trials_per_session = N (at most {CEILING_TRIALS_PER_SESSION})")),
                );
            }
        }
        if self.diagnostics.len() > errors_before {
            return false;
        }
        let phases = [
            ("main", Some(&raw.main), &protocol.main),
            ("practice", raw.practice.as_ref(), &protocol.practice),
        ];
        for (name, raw_phase, phase) in phases {
            let Some(raw_phase) = raw_phase else { continue };
            let one_pass: usize = phase
                .sets
                .iter()
                .filter_map(|id| protocol.stimulus_set(id))
                .filter_map(set_size)
                .sum();
            let total = one_pass.checked_mul(phase.repeat);
            let limit = self.trials_per_session;
            if total.is_none_or(|n| n > limit) {
                self.error(
                    raw_phase.repeat.as_ref().map_or(raw_phase.sets.span(), Spanned::span),
                    format!(
                        "the {name} phase would have {} trials ({one_pass} × {} repeats); a session has at most {limit}",
                        total.map_or_else(|| "more than 2^64".to_owned(), |n| n.to_string()),
                        phase.repeat
                    ),
                    Some(format!("lower `repeat`, or use fewer stimuli per phase; a session that really needs more sets [limits] trials_per_session = N (at most {CEILING_TRIALS_PER_SESSION})")),
                );
            }
        }
        self.diagnostics.len() == errors_before
    }

    pub(crate) fn trial_counts(&mut self, raw_protocol: &RawProtocol, protocol: &Protocol) {
        let phases = [
            ("main", Some(&raw_protocol.main), &protocol.main),
            (
                "practice",
                raw_protocol.practice.as_ref(),
                &protocol.practice,
            ),
        ];
        for (name, raw, phase) in phases {
            let Some(raw) = raw else { continue };
            let trials = phase_trials(protocol, phase);
            if let Some(expected) = &raw.expected_trials
                && usize::try_from(*expected.get_ref()).ok() != Some(trials.len())
            {
                let per_set: Vec<String> = phase
                    .sets
                    .iter()
                    .filter_map(|id| protocol.stimulus_set(id))
                    .map(|s| format!("{} {}", crate::design::set_trials(protocol, s).len(), s.id))
                    .collect();
                self.error(
                    expected.span(),
                    format!(
                        "the {name} phase yields {} trials ({}{}), but expected_trials = {}",
                        trials.len(),
                        per_set.join(" + "),
                        if phase.repeat > 1 {
                            format!(", × {} repeats", phase.repeat)
                        } else {
                            String::new()
                        },
                        expected.get_ref()
                    ),
                    Some("fix the design (sets, levels, repeat) or expected_trials".to_owned()),
                );
            }
        }
        let mut seen: BTreeMap<String, String> = BTreeMap::new();
        for set in &protocol.stimulus_sets {
            for trial in crate::design::set_trials(protocol, set) {
                if let Some(other) = seen.insert(trial.stimulus_id.clone(), set.id.clone())
                    && other != set.id
                {
                    let span = raw_protocol
                        .stimulus_sets
                        .get_ref()
                        .iter()
                        .find(|r| r.id.get_ref() == &set.id)
                        .map_or(0..0, |r| r.stimulus_id.span());
                    self.error(
                        span,
                        format!(
                            "stimulus id `{}` is produced by both stimulus sets `{other}` and `{}`",
                            trial.stimulus_id, set.id
                        ),
                        Some(
                            "make the stimulus_id templates distinct, e.g. with a prefix"
                                .to_owned(),
                        ),
                    );
                }
            }
        }
    }
}
