//! `[[stimulus_sets]]`: kinds, crossed and fixed factors, stimulus id templates, files per
//! between level (paths kept inside the stimulus folder), `[stimulus_sets.select]` and a set
//! of image sequences' `frame_rate`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Component, Path};

use toml::Spanned;

use crate::diagnostic::{short_list, suggestion_help};
use crate::format::{RawStimulusSet, Str};
use crate::model::{
    Between, COPY_ATTRIBUTE, Factor, STIMULUS_ID_ATTRIBUTE, STIMULUS_SET_ATTRIBUTE, Selection,
    StimulusKind, StimulusSet, Template,
};
use crate::names::is_identifier;
use crate::pattern::PathPattern;

use super::{MAX_PER_CELL, Validator};

impl Validator<'_> {
    pub(crate) fn stimulus_sets(
        &mut self,
        raw: &Spanned<Vec<RawStimulusSet>>,
        factors: &[Factor],
        between: Option<&Between>,
    ) -> Vec<StimulusSet> {
        if raw.get_ref().is_empty() {
            self.error(
                raw.span(),
                "the protocol declares no stimulus sets",
                Some("add a [[stimulus_sets]] table".to_owned()),
            );
        }
        let mut sets: Vec<StimulusSet> = Vec::new();
        for s in raw.get_ref() {
            if !self.identifier(&s.id, "stimulus set id") {
                continue;
            }
            if sets.iter().any(|t| &t.id == s.id.get_ref()) {
                self.error(
                    s.id.span(),
                    format!("duplicate stimulus set `{}`", s.id.get_ref()),
                    None,
                );
                continue;
            }
            if let Some(set) = self.stimulus_set(s, factors, between) {
                sets.push(set);
            }
        }
        sets
    }

    pub(crate) fn stimulus_set(
        &mut self,
        s: &RawStimulusSet,
        factors: &[Factor],
        between: Option<&Between>,
    ) -> Option<StimulusSet> {
        let context = format!("stimulus set `{}`", s.id.get_ref());
        let errors_before = self.diagnostics.len();
        let kind = match s.kind.get_ref().as_str() {
            "human" => StimulusKind::Human,
            "character" => StimulusKind::Character,
            other => {
                self.error(
                    s.kind.span(),
                    format!("unknown stimulus kind `{other}`"),
                    Some(suggestion_help(other, &["human", "character"])),
                );
                return None;
            }
        };
        let mut cross = Vec::new();
        for name in s.cross.iter().flat_map(|c| c.get_ref()) {
            if self.factor_ref(name, factors, &context).is_some() {
                if cross.contains(name.get_ref()) {
                    self.error(
                        name.span(),
                        format!("factor `{}` is crossed twice", name.get_ref()),
                        None,
                    );
                } else {
                    cross.push(name.get_ref().clone());
                }
            }
        }
        let mut fixed = BTreeMap::new();
        if let Some(raw_fixed) = &s.fixed {
            for (name, level) in raw_fixed.get_ref() {
                let Some(factor) = self.factor_ref(name, factors, &context) else {
                    continue;
                };
                if cross.contains(name.get_ref()) {
                    self.error(
                        name.span(),
                        format!(
                            "factor `{}` is both crossed and fixed in {context}",
                            name.get_ref()
                        ),
                        None,
                    );
                    continue;
                }
                let names: Vec<&str> = factor.level_names().collect();
                if !names.contains(&level.get_ref().as_str()) {
                    self.undeclared(level, "level", &factor.name, &names);
                    continue;
                }
                fixed.insert(name.get_ref().clone(), level.get_ref().clone());
            }
        }
        if self.diagnostics.len() > errors_before {
            return None; // Templates would only repeat the complaint about a factor.
        }
        let attributes: BTreeSet<&str> = cross
            .iter()
            .chain(fixed.keys())
            .map(String::as_str)
            .collect();
        self.needs_format_2(&s.select, "select");
        let per_cell = match s
            .select
            .as_ref()
            .and_then(|x| x.get_ref().per_cell.as_ref())
        {
            Some(n) => match self.positive(n, "per_cell") {
                Some(k) if k > MAX_PER_CELL => {
                    self.error(
                        n.span(),
                        format!("per_cell = {k}: a cell takes at most {MAX_PER_CELL} files"),
                        Some("more files per cell than that are better a factor of their own, read from the names".to_owned()),
                    );
                    1
                }
                Some(k) => k,
                None => 1,
            },
            None => 1,
        };
        let mut id_attributes = attributes.clone();
        if per_cell > 1 {
            id_attributes.insert(COPY_ATTRIBUTE);
        }
        let stimulus_id = self.template(&s.stimulus_id, &id_attributes, &context, "stimulus_id");
        if let Some(template) = &stimulus_id {
            let used: BTreeSet<&str> = template
                .placeholders()
                .unwrap_or_default()
                .into_iter()
                .collect();
            let missing: Vec<&str> = cross
                .iter()
                .map(String::as_str)
                .filter(|c| !used.contains(c))
                .collect();
            if per_cell > 1 && !used.contains(COPY_ATTRIBUTE) {
                self.error(
                    s.stimulus_id.span(),
                    format!("{context} takes per_cell = {per_cell} files of each cell, but its stimulus_id template does not use {{copy}}, so they would share one stimulus id"),
                    Some("number them with {copy}: append _{copy} to the template".to_owned()),
                );
            }
            if !missing.is_empty() {
                self.error(s.stimulus_id.span(), format!("the stimulus_id template of {context} does not use the crossed factor(s) {}, so several trials would share one stimulus id", short_list(&missing)), Some(format!("include {} in the template", missing.iter().map(|m| format!("{{{m}}}")).collect::<Vec<_>>().join(" and "))));
            }
        }
        let mut file_attributes = attributes.clone();
        file_attributes.insert(STIMULUS_ID_ATTRIBUTE);
        if let Some(b) = between {
            file_attributes.insert(b.name.as_str());
        }
        let mut files = BTreeMap::new();
        let condition_names: Vec<&str> = between
            .map(|b| b.levels.iter().map(|l| l.name.as_str()).collect())
            .unwrap_or_default();
        let mut allowed_keys = condition_names.clone();
        allowed_keys.push("default");
        let errors_before_files = self.diagnostics.len();
        for (key, value) in s.files.get_ref() {
            if !allowed_keys.contains(&key.get_ref().as_str()) {
                let owner = between.map_or("the between factor".to_owned(), |b| b.name.clone());
                self.error(
                    key.span(),
                    format!(
                        "files key `{}` is neither a level of `{owner}` nor `default`",
                        key.get_ref()
                    ),
                    Some(suggestion_help(key.get_ref(), &allowed_keys)),
                );
                continue;
            }
            if s.select.is_some() {
                if let Some(pattern) = self.file_pattern(value, &cross, &context)
                    && self.relative_path(value)
                {
                    files.insert(key.get_ref().clone(), Template(pattern.text().to_owned()));
                }
            } else if let Some(template) = self.template(value, &file_attributes, &context, "file")
            {
                if !self.relative_path(value) {
                    continue;
                }
                files.insert(key.get_ref().clone(), template);
            }
        }
        let frame_rate = self.frame_rate(s, &files, &context);
        let pairs = match &s.pairs {
            Some(raw) if s.select.is_some() => {
                self.error(
                    raw.span(),
                    format!("{context} picks its files by name ([stimulus_sets.select]) and presents pairs; this version pairs only stimuli its file templates name"),
                    Some("name the files with a template (files = { default = \"clips/{stimulus_id}.mp4\" })".to_owned()),
                );
                None
            }
            Some(raw) => self.pairs(raw, &cross, factors, &context),
            None => None,
        };
        let select = match &s.select {
            Some(raw) if self.diagnostics.len() == errors_before_files => {
                self.selection(raw, &files, factors, &cross, &fixed, per_cell, &context)
            }
            _ => None,
        };
        if !files.contains_key("default") && self.diagnostics.len() == errors_before_files {
            let missing: Vec<&str> = condition_names
                .iter()
                .copied()
                .filter(|c| !files.contains_key(*c))
                .collect();
            if !missing.is_empty() || s.files.get_ref().is_empty() {
                self.error(
                    s.files.span(),
                    format!(
                        "{context} has no stimulus file for: {}",
                        if missing.is_empty() {
                            "any condition".to_owned()
                        } else {
                            missing.join(", ")
                        }
                    ),
                    Some("add a file template per condition, or `default`".to_owned()),
                );
            }
        }
        Some(StimulusSet {
            id: s.id.get_ref().clone(),
            kind,
            description: s.description.clone(),
            cross,
            fixed,
            stimulus_id: stimulus_id?,
            files,
            select,
            frame_rate,
            pairs,
        })
    }

    /// `frame_rate`: required by a set whose templates name image sequences (a `#` run in a
    /// file name, only there, in one run), refused elsewhere; positive and at most 1,000.
    pub(crate) fn frame_rate(
        &mut self,
        s: &RawStimulusSet,
        files: &BTreeMap<String, Template>,
        context: &str,
    ) -> Option<f64> {
        self.needs_format_2(&s.frame_rate, "frame_rate");
        let mut sequences = false;
        for (key, value) in s.files.get_ref() {
            let text = value.get_ref();
            // (a selecting set's patterns refuse `#` themselves; a clip or a folder may have
            // one in its name)
            if s.select.is_some()
                || !files.contains_key(key.get_ref())
                || !crate::model::is_image_sequence(text)
            {
                continue;
            }
            let name = text.rsplit(['/', '\\']).next().unwrap_or(text);
            let runs = name
                .split(|c| c != '#')
                .filter(|run| !run.is_empty())
                .count();
            if runs > 1 {
                self.error(
                    value.span(),
                    format!("`{text}` in {context}: `#` numbers the frames of an image sequence, as one run in the file name"),
                    Some("e.g. \"frames/{stimulus_id}/f_####.png\" for f_0001.png, f_0002.png, …".to_owned()),
                );
                continue;
            }
            sequences = true;
        }
        match (&s.frame_rate, sequences) {
            (None, true) => {
                self.error(
                    s.files.span(),
                    format!(
                        "{context} names image sequences (`#` in a file name) but no frame_rate"
                    ),
                    Some("add frame_rate = 24 (frames per second) to the set".to_owned()),
                );
                None
            }
            (Some(rate), false) => {
                self.error(
                    rate.span(),
                    format!("frame_rate applies to image sequences, and {context} names none"),
                    Some("number a sequence's frames with `#` in its file template, e.g. \"f_####.png\", or remove frame_rate".to_owned()),
                );
                None
            }
            (Some(rate), true) => {
                let value = *rate.get_ref();
                if !(value > 0.0 && value <= 1000.0) {
                    self.error(
                        rate.span(),
                        format!("frame_rate = {value}: frames per second must be above 0 and at most 1000"),
                        None,
                    );
                    return None;
                }
                Some(value)
            }
            (None, false) => None,
        }
    }

    /// A `select` set's file pattern: valid [`PathPattern`] syntax, naming every crossed
    /// factor (the level a file shows is read from its name), never `{stimulus_id}` or
    /// `{copy}` (those come from the design, not from names).
    pub(crate) fn file_pattern(
        &mut self,
        value: &Str,
        cross: &[String],
        context: &str,
    ) -> Option<PathPattern> {
        let pattern = match PathPattern::parse(value.get_ref()) {
            Ok(p) => p,
            Err(e) => {
                let at = value.span().start
                    + 1
                    + value
                        .get_ref()
                        .char_indices()
                        .nth(e.column.saturating_sub(1))
                        .map_or(0, |(i, _)| i);
                self.error(
                    at..at + 1,
                    format!("the file pattern of {context}: {}", e.message),
                    Some("a pattern is a path with {field} placeholders and `*`, e.g. \"{speaker}-{level}-*.mp4\"".to_owned()),
                );
                return None;
            }
        };
        if value.get_ref().contains('#') {
            self.error(
                value.span(),
                format!("the file pattern of {context} holds `#`, which numbers the frames of an image sequence; a set that selects files by name picks files, not sequences"),
                Some("name the sequences with a template in a set without [stimulus_sets.select]".to_owned()),
            );
            return None;
        }
        let fields = pattern.fields();
        for reserved in ["kind", STIMULUS_SET_ATTRIBUTE] {
            if fields.contains(&reserved) {
                self.error(value.span(), format!("the file pattern of {context} names a field `{{{reserved}}}`, which the manifest uses for the stimulus's own {reserved}"), Some(format!("call the field something else, e.g. {{{reserved}_code}}")));
                return None;
            }
        }
        for reserved in [STIMULUS_ID_ATTRIBUTE, COPY_ATTRIBUTE] {
            if fields.contains(&reserved) {
                self.error(value.span(), format!("the file pattern of {context} uses `{{{reserved}}}`, but a selected file's name cannot say it: the design numbers the stimuli"), Some("name only the fields of the file names, e.g. {level}; the stimulus id comes from the stimulus_id template".to_owned()));
                return None;
            }
        }
        let missing: Vec<&str> = cross
            .iter()
            .map(String::as_str)
            .filter(|c| !fields.contains(c))
            .collect();
        if !missing.is_empty() {
            self.error(
                value.span(),
                format!(
                    "the file pattern of {context} does not name the crossed factor(s) {}, so a file's name cannot say which level it shows",
                    short_list(&missing)
                ),
                Some(format!(
                    "put {} where the names hold the level",
                    missing.iter().map(|m| format!("{{{m}}}")).collect::<Vec<_>>().join(" and ")
                )),
            );
            return None;
        }
        Some(pattern)
    }

    /// `[stimulus_sets.select]`: codes and `keep` name fields of the patterns; a factor's codes
    /// mean its declared levels; `keep` holds fields that are not crossed, at a value they can have.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn selection(
        &mut self,
        raw: &Spanned<crate::format::RawSelect>,
        files: &BTreeMap<String, Template>,
        factors: &[Factor],
        cross: &[String],
        fixed: &BTreeMap<String, String>,
        per_cell: usize,
        context: &str,
    ) -> Option<Selection> {
        let raw = raw.get_ref();
        let mut fields: BTreeSet<String> = BTreeSet::new();
        for template in files.values() {
            if let Ok(pattern) = PathPattern::parse(&template.0) {
                fields.extend(pattern.fields().into_iter().map(str::to_owned));
            }
        }
        let field_names: Vec<&str> = fields.iter().map(String::as_str).collect();
        let errors_before = self.diagnostics.len();
        let mut codes = BTreeMap::new();
        for (field, table) in raw.codes.iter().flat_map(|c| c.get_ref()) {
            if !fields.contains(field.get_ref()) {
                self.error(
                    field.span(),
                    format!(
                        "codes for `{}`, which the file pattern of {context} does not name",
                        field.get_ref()
                    ),
                    Some(suggestion_help(field.get_ref(), &field_names)),
                );
                continue;
            }
            let factor = factors.iter().find(|f| &f.name == field.get_ref());
            let mut map = BTreeMap::new();
            for (text, meaning) in table.get_ref() {
                if let Some(factor) = factor {
                    let names: Vec<&str> = factor.level_names().collect();
                    if !names.contains(&meaning.get_ref().as_str()) {
                        self.undeclared(meaning, "level", &factor.name, &names);
                        continue;
                    }
                } else if !is_identifier(meaning.get_ref()) {
                    self.identifier(meaning, "code meaning");
                    continue;
                }
                map.insert(text.get_ref().clone(), meaning.get_ref().clone());
            }
            codes.insert(field.get_ref().clone(), map);
        }
        let mut keep = BTreeMap::new();
        for (field, value) in raw.keep.iter().flat_map(|k| k.get_ref()) {
            if !fields.contains(field.get_ref()) {
                self.error(
                    field.span(),
                    format!(
                        "keep names `{}`, which the file pattern of {context} does not name",
                        field.get_ref()
                    ),
                    Some(suggestion_help(field.get_ref(), &field_names)),
                );
                continue;
            }
            if cross.contains(field.get_ref()) {
                self.error(
                    field.span(),
                    format!("keep fixes `{}`, a factor {context} crosses", field.get_ref()),
                    Some("a crossed factor takes each of its levels; to hold it at one, move it from `cross` to `fixed`".to_owned()),
                );
                continue;
            }
            if fixed.contains_key(field.get_ref()) {
                self.error(
                    field.span(),
                    format!("keep repeats `{}`, which `fixed` already holds at `{}`", field.get_ref(), fixed[field.get_ref()]),
                    Some("a fixed factor's files are those of its level already; remove it from keep".to_owned()),
                );
                continue;
            }
            if let Some(map) = codes.get(field.get_ref())
                && !map.values().any(|v| v == value.get_ref())
            {
                let meanings: Vec<&str> = map.values().map(String::as_str).collect();
                self.error(
                    value.span(),
                    format!(
                        "keep `{}` = `{}`, but the codes of `{}` mean none such",
                        field.get_ref(),
                        value.get_ref(),
                        field.get_ref()
                    ),
                    Some(suggestion_help(value.get_ref(), &meanings)),
                );
                continue;
            }
            keep.insert(field.get_ref().clone(), value.get_ref().clone());
        }
        (self.diagnostics.len() == errors_before).then_some(Selection {
            codes,
            keep,
            per_cell,
        })
    }

    /// A stimulus path must stay inside the stimulus folder.
    pub(crate) fn relative_path(&mut self, value: &Str) -> bool {
        let path = Path::new(value.get_ref());
        let escapes = path.is_absolute()
            || value.get_ref().starts_with('\\')
            || path
                .components()
                .any(|c| !matches!(c, Component::Normal(_) | Component::CurDir));
        if escapes {
            self.error(
                value.span(),
                format!(
                    "stimulus path `{}` leaves the stimulus folder",
                    value.get_ref()
                ),
                Some(
                    "use a relative path without `..`, e.g. \"images/{stimulus_id}.png\""
                        .to_owned(),
                ),
            );
        }
        !escapes
    }

    pub(crate) fn template(
        &mut self,
        value: &Str,
        allowed: &BTreeSet<&str>,
        context: &str,
        what: &str,
    ) -> Option<Template> {
        let template = Template(value.get_ref().clone());
        match template.placeholders() {
            Err(offset) => {
                let at = value.span().start + 1 + offset;
                self.error(
                    at..at + 1,
                    format!("unclosed `{{` in the {what} template of {context}"),
                    Some("placeholders look like {factor}, a factor's name in braces".to_owned()),
                );
                None
            }
            Ok(names) => {
                let mut ok = true;
                for name in names {
                    if !allowed.contains(name) {
                        let candidates: Vec<&str> = allowed.iter().copied().collect();
                        self.error(value.span(), format!("the {what} template of {context} uses `{{{name}}}`, which this set does not define"), Some(suggestion_help(name, &candidates)));
                        ok = false;
                    }
                }
                if template.0.trim().is_empty() {
                    self.error(
                        value.span(),
                        format!("the {what} template of {context} is empty"),
                        None,
                    );
                    ok = false;
                }
                ok.then_some(template)
            }
        }
    }
}
