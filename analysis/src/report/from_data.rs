//! A protocol for data collected without one: another lab's files reanalysed with
//! `analysis report --within …` and no `--protocol`.
//!
//! The design is what the command line says (within and between columns, the answer columns
//! and their kinds) and what the data hold (each factor's levels, the responses given, or the
//! declared `--options`). The result is the text of an ordinary protocol file: the report
//! writes it beside itself (`protocol.toml`), loads it as any protocol is loaded and runs from
//! it, so a lab can read what was assumed and pass the file back with `--protocol` to change
//! it (level order, labels, exclusions).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use super::trials::{Mapping, TrialsError, read_rows};
use crate::load::MISSING_VALUES;

/// What the command line says about the design.
#[derive(Debug, Clone, Default)]
pub struct DataDesign {
    /// Within-participant factors: columns of the files (or of the path pattern).
    pub within: Vec<String>,
    /// The between-participants factor's column.
    pub between: Option<String>,
    /// Choice answers: one question per column.
    pub choices: Vec<String>,
    /// The within factor whose level is the correct choice (every choice is scored against it).
    pub target: Option<String>,
    /// The response set of the choices, when some option was never chosen; else the
    /// responses in the data and the target's levels.
    pub options: Vec<String>,
    /// Rating-scale answers: column, lowest and highest integer point.
    pub scales: Vec<(String, i64, i64)>,
    /// Slider answers (any number in a range): column, low and high end.
    pub sliders: Vec<(String, f64, f64)>,
}

#[derive(Debug, thiserror::Error)]
pub enum FromDataError {
    #[error(transparent)]
    Read(#[from] Box<TrialsError>),
    #[error("{0}")]
    Design(String),
    #[error(
        "{place}: {what} `{value}` is not a name a protocol can hold (letters, digits, `_` and `-`)\n  help: recode it, e.g. --recode \"{value}={suggestion}\""
    )]
    NotAName {
        place: String,
        what: String,
        value: String,
        suggestion: String,
    },
}

/// The distinct values of a column across the files, each with where it was first seen.
struct Values {
    column: String,
    seen: Vec<(String, String)>,
}

impl Values {
    fn sorted(&self) -> Vec<String> {
        let set: BTreeSet<&String> = self.seen.iter().map(|(v, _)| v).collect();
        set.into_iter().cloned().collect()
    }
}

/// The protocol text for `design` over `files`, read through `mapping`.
pub fn protocol_text(
    files: &[PathBuf],
    mapping: &Mapping,
    design: &DataDesign,
) -> Result<String, FromDataError> {
    check_design(design)?;
    let mut columns: Vec<Values> = design
        .within
        .iter()
        .chain(&design.between)
        .chain(&design.choices)
        .map(|c| Values {
            column: c.clone(),
            seen: Vec::new(),
        })
        .collect();
    for path in files {
        collect_values(path, mapping, &mut columns)?;
    }
    let values = |name: &str| {
        columns
            .iter()
            .find(|v| v.column == name)
            .expect("every design column is collected")
    };
    for v in &columns {
        for (value, place) in &v.seen {
            if !protocols::names::is_identifier(value) {
                let what = if design.choices.contains(&v.column) {
                    format!("the answer in `{}`", v.column)
                } else {
                    format!("the level of `{}`", v.column)
                };
                return Err(FromDataError::NotAName {
                    place: place.clone(),
                    what,
                    value: value.clone(),
                    suggestion: value
                        .chars()
                        .map(|c| {
                            if c.is_ascii_alphanumeric() || c == '-' {
                                c
                            } else {
                                '_'
                            }
                        })
                        .collect(),
                });
            }
        }
    }
    let mut toml = String::new();
    // A JSON string is a TOML basic string: the same quotes and escapes.
    let quote = |text: &str| serde_json::Value::String(text.to_owned()).to_string();
    let list = |items: &[String]| {
        format!(
            "[{}]",
            items
                .iter()
                .map(|i| quote(i))
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    // The folder holding every file: what the lab would call the dataset.
    let mut common = files
        .first()
        .and_then(|f| f.parent())
        .map(Path::to_path_buf);
    while let Some(folder) = &common {
        if files.iter().all(|f| f.starts_with(folder)) {
            break;
        }
        common = folder.parent().map(Path::to_path_buf);
    }
    let title = common
        .filter(|c| !c.as_os_str().is_empty())
        .map_or_else(|| "data".to_owned(), |p| p.display().to_string());
    toml.push_str(&format!(
        "# The design `analysis report` read from the data and its command line (no --protocol).\n\
         # Edit it (level order, labels, [exclusions]) and pass it back with --protocol.\n\n\
         format_version = 2\n\n[study]\nid = \"reanalysis\"\nversion = \"1.0.0\"\ntitle = {}\n",
        quote(&format!("Reanalysis of {title}"))
    ));
    for factor in &design.within {
        let levels = values(factor).sorted();
        if levels.len() < 2 {
            return Err(FromDataError::Design(format!(
                "--within {factor}: the data have {} level{} of `{factor}` ({})\n  help: a within factor needs at least two levels; check the column, --where filters and --recode",
                levels.len(),
                if levels.len() == 1 { "" } else { "s" },
                levels.join(", ")
            )));
        }
        toml.push_str(&format!(
            "\n[[factors]]\nname = {}\nlevels = {}\n",
            quote(factor),
            list(&levels)
        ));
    }
    if let Some(between) = &design.between {
        let levels = values(between).sorted();
        if levels.len() < 2 {
            return Err(FromDataError::Design(format!(
                "--between {between}: the data have one level of `{between}` ({})\n  help: leave --between out for a study without groups",
                levels.join(", ")
            )));
        }
        toml.push_str(&format!(
            "\n[between]\nname = {}\ncolumn = {}\nlevels = {}\nassignment = \"alternating\"\n",
            quote(between),
            quote(between),
            list(&levels)
        ));
    }
    let placeholders: Vec<String> = design.within.iter().map(|f| format!("{{{f}}}")).collect();
    toml.push_str(&format!(
        "\n[[stimulus_sets]]\nid = \"data\"\nkind = \"human\"\ncross = {}\nstimulus_id = {}\nfiles = {{ default = \"{{stimulus_id}}\" }}\n\n[main]\nsets = [\"data\"]\n",
        list(&design.within),
        quote(&placeholders.join("_"))
    ));
    let target_levels = design
        .target
        .as_deref()
        .map(|t| values(t).sorted())
        .unwrap_or_default();
    for choice in &design.choices {
        let options: Vec<String> = if design.options.is_empty() {
            let mut options = target_levels.clone();
            options.extend(
                values(choice)
                    .sorted()
                    .into_iter()
                    .filter(|o| !target_levels.contains(o)),
            );
            options
        } else {
            for (value, place) in &values(choice).seen {
                if !design.options.contains(value) {
                    return Err(FromDataError::Design(format!(
                        "{place}: `{choice}` holds `{value}`, which --options does not list ({})\n  help: add it to --options, or recode it with --recode {value}=OPTION",
                        design.options.join(", ")
                    )));
                }
            }
            design.options.clone()
        };
        if let Some(missing) = target_levels.iter().find(|l| !options.contains(l)) {
            return Err(FromDataError::Design(format!(
                "--options: `{missing}`, a level of the target `{}`, is not an option\n  help: the correct answer to each trial must be one of the options",
                design.target.as_deref().unwrap_or_default()
            )));
        }
        if options.len() < 2 {
            return Err(FromDataError::Design(format!(
                "--choice {choice}: one option ({}); a choice needs at least two\n  help: declare the response set with --options",
                options.join(", ")
            )));
        }
        toml.push_str(&format!(
            "\n[[questions]]\nid = {}\nkind = \"choice\"\nprompt = {}\noptions = {}\n",
            quote(choice),
            quote(choice),
            list(&options)
        ));
        if let Some(target) = &design.target {
            toml.push_str(&format!("correct_factor = {}\n", quote(target)));
        }
    }
    for (column, min, max) in &design.scales {
        toml.push_str(&format!(
            "\n[[questions]]\nid = {}\nkind = \"scale\"\nprompt = {}\nmin = {min}\nmax = {max}\nmin_label = \"{min}\"\nmax_label = \"{max}\"\n",
            quote(column),
            quote(column)
        ));
    }
    for (column, min, max) in &design.sliders {
        toml.push_str(&format!(
            "\n[[questions]]\nid = {}\nkind = \"slider\"\nprompt = {}\nmin = {min:?}\nmax = {max:?}\nmin_label = \"{min}\"\nmax_label = \"{max}\"\n",
            quote(column),
            quote(column)
        ));
    }
    toml.push_str(
        "\n[texts]\nconsent = \"Data collected with another tool, reanalysed with Mien.\"\n",
    );
    let measures: Vec<String> = design
        .choices
        .iter()
        .chain(design.scales.iter().map(|s| &s.0))
        .chain(design.sliders.iter().map(|s| &s.0))
        .cloned()
        .collect();
    toml.push_str(&format!(
        "\n[[analyses]]\nid = \"main\"\nsets = [\"data\"]\nwithin = {}\nmeasures = {}\n",
        list(&design.within),
        list(&measures)
    ));
    if design.target.is_some() {
        for choice in &design.choices {
            toml.push_str(&format!("\n[[confusions]]\nquestion = {}\n", quote(choice)));
        }
    }
    Ok(toml)
}

/// The command line's design, checked before any file is read.
fn check_design(design: &DataDesign) -> Result<(), FromDataError> {
    let fail = |m: String| Err(FromDataError::Design(m));
    if design.within.is_empty() {
        return fail("without --protocol, --within names the within-participant factor columns\n  help: e.g. --within emotion,actor; or pass the protocol the data were collected with".into());
    }
    if design.choices.is_empty() && design.scales.is_empty() && design.sliders.is_empty() {
        return fail("without --protocol, name the answer columns: --choice COLUMN (a categorical answer), --scale COLUMN=MIN..MAX (integer points), --slider COLUMN=MIN..MAX".into());
    }
    if let Some(target) = &design.target {
        if !design.within.contains(target) {
            return fail(format!(
                "--target {target}: not a --within factor ({})\n  help: the target is the factor whose level is the correct answer, e.g. --within emotion --target emotion",
                design.within.join(", ")
            ));
        }
        if design.choices.is_empty() {
            return fail(format!(
                "--target {target}: no --choice column to score against it"
            ));
        }
    }
    if !design.options.is_empty() && design.choices.is_empty() {
        return fail("--options: no --choice column whose options these are".into());
    }
    let mut names: Vec<&String> = design.within.iter().chain(&design.between).collect();
    names.extend(&design.choices);
    names.extend(design.scales.iter().map(|s| &s.0));
    names.extend(design.sliders.iter().map(|s| &s.0));
    for (i, name) in names.iter().enumerate() {
        if !protocols::names::is_identifier(name) {
            return fail(format!(
                "`{name}`: a column used as a factor or answer is named with letters, digits, `_` and `-`\n  help: rename it with --map, e.g. --map {}={name}",
                name.chars()
                    .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
                    .collect::<String>()
            ));
        }
        if names[..i].contains(name) {
            return fail(format!("`{name}` is given two roles"));
        }
    }
    for (column, min, max) in &design.scales {
        if min >= max {
            return fail(format!(
                "--scale {column}={min}..{max}: the low end must be below the high end"
            ));
        }
    }
    for (column, min, max) in &design.sliders {
        if min.partial_cmp(max) != Some(std::cmp::Ordering::Less) {
            return fail(format!(
                "--slider {column}={min}..{max}: the low end must be below the high end"
            ));
        }
    }
    Ok(())
}

/// Adds each design column's values in `path` (mapped, filtered, recoded as the report reads
/// them) to `columns`.
fn collect_values(
    path: &Path,
    mapping: &Mapping,
    columns: &mut [Values],
) -> Result<(), FromDataError> {
    let (names, rows) = read_rows(path, mapping).map_err(Box::new)?;
    for values in columns.iter_mut() {
        let theirs = mapping
            .columns
            .get(&values.column)
            .cloned()
            .unwrap_or_else(|| values.column.clone());
        let Some(index) = names.iter().position(|n| n == &theirs) else {
            return Err(Box::new(TrialsError::MissingColumn {
                path: path.to_path_buf(),
                suggestion: None,
                column: theirs,
                ours: values.column.clone(),
                available: protocols::diagnostic::short_list(&names),
            })
            .into());
        };
        for (i, row) in rows.iter().enumerate() {
            let Some(value) = row.get(index).map(str::trim) else {
                continue;
            };
            if value.is_empty() || MISSING_VALUES.contains(&value) {
                continue;
            }
            let value = mapping.levels.get(value).map_or(value, String::as_str);
            if !values.seen.iter().any(|(v, _)| v == value) {
                let line = row.position().map_or(i + 2, |p| p.line() as usize);
                values
                    .seen
                    .push((value.to_owned(), format!("{}:{line}", path.display())));
            }
        }
    }
    Ok(())
}
