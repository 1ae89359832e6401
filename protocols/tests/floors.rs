//! The floors of `protocols` as ARCHITECTURE.md states them, checked against the code: every
//! module of `src/` is on one floor, and every `crate::…` or `super::…` path outside tests and
//! comments names a module on a floor that its own floor may import.
#![allow(clippy::unwrap_used)] // Test helpers: a failed unwrap is a failed test.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The table after `<!-- protocols floors -->` in ARCHITECTURE.md: module (or `m::*` for
/// every submodule of `m`) → floor, and floor → the floors it may import.
fn floors() -> (BTreeMap<String, u32>, BTreeMap<u32, Vec<u32>>) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../ARCHITECTURE.md");
    let text = std::fs::read_to_string(&path).unwrap();
    let start = text
        .find("<!-- protocols floors -->")
        .expect("ARCHITECTURE.md has the protocols floors table");
    let mut modules = BTreeMap::new();
    let mut allowed = BTreeMap::new();
    for line in text[start..]
        .lines()
        .skip(1)
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .skip(2)
    {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        let floor: u32 = cells[1].split_whitespace().next().unwrap().parse().unwrap();
        for name in cells[2].split('`').skip(1).step_by(2) {
            modules.insert(name.to_owned(), floor);
        }
        let may: Vec<u32> = cells[3]
            .split(|c: char| !c.is_ascii_digit())
            .filter(|n| !n.is_empty())
            .map(|n| n.parse().unwrap())
            .collect();
        allowed.insert(floor, may);
    }
    assert!(!modules.is_empty(), "the floors table is empty");
    (modules, allowed)
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// `validate/mod.rs` is `validate`, `validate/texts.rs` is `validate::texts`.
fn module_name(src: &Path, file: &Path) -> String {
    let relative = file.strip_prefix(src).unwrap().with_extension("");
    let mut parts: Vec<String> = relative
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if parts.last().is_some_and(|p| p == "mod" || p == "lib") {
        parts.pop();
    }
    parts.join("::")
}

/// The code outside `#[cfg(test)]` and comments.
fn code(text: &str) -> String {
    let body = text.split("#[cfg(test)]").next().unwrap_or_default();
    body.lines()
        .map(|l| l.split("//").next().unwrap_or_default())
        .collect::<Vec<_>>()
        .join("\n")
}

/// The modules `code` of module `module` names by `crate::` or `super::` paths (the longest
/// known module each path starts with).
fn referenced(module: &str, code: &str, known: &[String]) -> Vec<(String, String)> {
    let parent = module.rsplit_once("::").map_or("", |(p, _)| p);
    let mut out = Vec::new();
    for (prefix, base) in [
        ("crate::", String::new()),
        ("super::", format!("{parent}::")),
    ] {
        for (at, _) in code.match_indices(prefix) {
            let rest = &code[at + prefix.len()..];
            let path: String = rest
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_' || *c == ':')
                .collect();
            let full = format!("{base}{path}");
            let full = full.trim_start_matches("::");
            let parts: Vec<&str> = full.split("::").collect();
            let target = (1..=parts.len())
                .rev()
                .map(|k| parts[..k].join("::"))
                .find(|candidate| known.contains(candidate));
            if let Some(target) = target
                && target != module
            {
                let line = code[..at].lines().count();
                out.push((target, format!("{}{path} (code line {line})", prefix)));
            }
        }
    }
    out
}

fn floor_of(module: &str, floors: &BTreeMap<String, u32>) -> Option<u32> {
    floors.get(module).copied().or_else(|| {
        let mut parts: Vec<&str> = module.split("::").collect();
        while parts.len() > 1 {
            parts.pop();
            if let Some(floor) = floors.get(&format!("{}::*", parts.join("::"))) {
                return Some(*floor);
            }
        }
        None
    })
}

#[test]
fn every_module_imports_only_the_floors_architecture_md_allows() {
    let (floors, allowed) = floors();
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let modules: Vec<(String, PathBuf)> = files
        .iter()
        .map(|f| (module_name(&src, f), f.clone()))
        .filter(|(m, _)| !m.is_empty())
        .collect();
    let known: Vec<String> = modules.iter().map(|(m, _)| m.clone()).collect();
    let mut problems = Vec::new();
    for (module, file) in &modules {
        let Some(floor) = floor_of(module, &floors) else {
            problems.push(format!("`{module}` is on no floor of ARCHITECTURE.md"));
            continue;
        };
        let text = std::fs::read_to_string(file).unwrap();
        for (target, path) in referenced(module, &code(&text), &known) {
            let Some(target_floor) = floor_of(&target, &floors) else {
                continue; // reported as a module of its own
            };
            if !allowed[&floor].contains(&target_floor) {
                problems.push(format!(
                    "`{module}` (floor {floor}) imports `{target}` (floor {target_floor}): {path}"
                ));
            }
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}
