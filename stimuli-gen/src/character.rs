//! Characters as data: a TOML file per character (format version 1) that gives a parametric
//! head's proportions, colours and hair, how strongly its sculpted shapes move, and its rig —
//! named controllers, each driving the character's blendshapes with its own gains.
//!
//! The built-in four (mira, juno, rafe, milo) and the neutral performer head ship in
//! `stimuli-gen/characters/`. A lab adds its own by writing such a file; a file may instead
//! point at a glTF 2.0 head whose morph targets carry ARKit names (see [`crate::gltf_head`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use protocols::diagnostic::{Diagnostic, SourceMap};
use serde::{Deserialize, Serialize};

use crate::arkit;
use crate::arkit::SHAPE_NAMES;

pub const CHARACTER_FORMAT_VERSION: u32 = 1;

/// The built-in characters: (name, file text).
pub const BUILT_IN: [(&str, &str); 5] = [
    ("mira", include_str!("../characters/mira.toml")),
    ("juno", include_str!("../characters/juno.toml")),
    ("rafe", include_str!("../characters/rafe.toml")),
    ("milo", include_str!("../characters/milo.toml")),
    ("performer", include_str!("../characters/performer.toml")),
];

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Sex {
    Female,
    Male,
    Unspecified,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HairStyle {
    None,
    Crew,
    Quiff,
    Bob,
    Long,
    Bun,
}

/// A linear-sRGB-agnostic colour as the file writes it: sRGB components in 0–1.
pub type Rgb = [f32; 3];

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Head {
    /// Full width at the cheekbones, in head units (the camera frames about 3 units).
    pub width: f32,
    pub height: f32,
    pub depth: f32,
    /// Width near the chin as a fraction of `width` (smaller = more pointed jaw).
    pub jaw_width: f32,
    /// How far the chin juts forward.
    pub chin: f32,
    /// Cheek fullness (0 = flat, 1 = round).
    pub cheeks: f32,
    pub skin: Rgb,
    /// Cheek blush mixed into the skin (0–1).
    #[serde(default)]
    pub blush: f32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Eyes {
    /// Eyeball radius.
    pub size: f32,
    /// Centre-to-centre distance.
    pub spacing: f32,
    /// Height of the eye centres (0 = head centre).
    pub height: f32,
    pub iris: Rgb,
    /// Iris radius as an angle from the gaze axis, in degrees.
    pub iris_degrees: f32,
    /// Rest opening of the upper lid: its edge angle from straight up, in degrees (larger = sleepier).
    pub upper_lid_degrees: f32,
    #[serde(default)]
    pub lashes: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Brows {
    pub thickness: f32,
    pub length: f32,
    /// Height of the brow's inner end above the eye centre.
    pub height: f32,
    pub arch: f32,
    pub color: Rgb,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Nose {
    pub length: f32,
    pub width: f32,
    /// Protrusion of the tip from the face.
    pub tip: f32,
    /// Height of the nose centre.
    pub height: f32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mouth {
    pub width: f32,
    pub height: f32,
    pub upper_lip: f32,
    pub lower_lip: f32,
    pub color: Rgb,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Hair {
    pub style: HairStyle,
    pub color: Rgb,
}

/// How far each region's sculpted shapes move, relative to the reference sculpt (1 = as sculpted).
/// A rig built for a big-eyed cartoon moves its lids differently from a realistic head; this is
/// what makes a 1:1 blendshape retarget look different on each character.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Expressiveness {
    pub brows: f32,
    pub lids: f32,
    pub cheeks: f32,
    pub nose: f32,
    pub mouth: f32,
    pub jaw: f32,
}

/// A procedural head, or a glTF head with ARKit-named morph targets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GltfMesh {
    /// Relative to the character file.
    pub file: PathBuf,
    /// The 68 iBUG landmark vertices (0-based indices into the vertex order of the scene's
    /// meshes, in the order the import reads them). Absent: the character can be posed and
    /// rendered with the blendshape method, but not tracked or used by the learned methods.
    #[serde(default)]
    pub landmark_vertices: Option<Vec<u32>>,
    /// Multiplies the file's coordinates into head units (a head is about 1.2 tall; a head
    /// modelled in metres wants about 5). Absent: the head is framed automatically, its face
    /// (the vertices its blendshapes move) scaled and moved onto the built-in performer's, so
    /// every character of a study is framed by one rule.
    #[serde(default)]
    pub scale: Option<f32>,
    /// Raises the vertex limit (default [`crate::gltf_head::MAX_VERTICES`]) for a dense head,
    /// such as a photogrammetry scan.
    #[serde(default)]
    pub max_vertices: Option<u64>,
    /// The skeleton joint a performance's head rotation turns (default: the joint named
    /// `Head`, in any case and after any namespace, e.g. `mixamorig:Head`, `CC_Base_Head`).
    #[serde(default)]
    pub head_joint: Option<String>,
}

/// One rig controller: a named slider in `[0, 1]` that drives blendshapes with gains.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Controller {
    pub name: String,
    pub drives: BTreeMap<String, f32>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CharacterSpec {
    pub format_version: u32,
    pub name: String,
    pub label: String,
    #[serde(default)]
    pub description: String,
    pub sex: Sex,
    pub head: Head,
    pub eyes: Eyes,
    pub brows: Brows,
    pub nose: Nose,
    pub mouth: Mouth,
    pub hair: Hair,
    pub expressiveness: Expressiveness,
    #[serde(default)]
    pub gltf: Option<GltfMesh>,
    /// Empty for a glTF head whose file declares none: the rig then has one controller per
    /// blendshape the head has (`rigs::load`).
    pub controllers: Vec<Controller>,
    /// A glTF head's morph target name → the rig shape it is (`[aliases]`), for names no
    /// exporter convention explains (`arkit::resolve` tries this map first).
    #[serde(default)]
    pub aliases: BTreeMap<String, String>,
}

/// A character file as written: the procedural sections and the controllers may be left out
/// of a file with a `[gltf]` head, which then has the performer's (they shape no glTF head)
/// and one controller per blendshape the head has.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WrittenSpec {
    format_version: u32,
    name: String,
    label: String,
    #[serde(default)]
    description: String,
    sex: Option<Sex>,
    head: Option<Head>,
    eyes: Option<Eyes>,
    brows: Option<Brows>,
    nose: Option<Nose>,
    mouth: Option<Mouth>,
    hair: Option<Hair>,
    expressiveness: Option<Expressiveness>,
    #[serde(default)]
    gltf: Option<GltfMesh>,
    controllers: Option<Vec<Controller>>,
    #[serde(default)]
    aliases: BTreeMap<String, String>,
}

/// A loaded character: its spec and where it came from (for resolving a glTF path).
#[derive(Debug, Clone)]
pub struct CharacterFile {
    pub spec: CharacterSpec,
    pub path: PathBuf,
}

/// Parses a character file; every error carries file:line:column.
pub fn parse(path: &Path, text: &str) -> Result<CharacterFile, Diagnostic> {
    let map = SourceMap::new(path, text);
    let written: WrittenSpec = toml::from_str(text).map_err(|e| {
        let span = e.span().unwrap_or(0..0);
        map.diagnostic(
            span,
            e.message().trim().to_string(),
            Some("see stimuli-gen/characters/mira.toml for a complete character file".into()),
        )
    })?;
    let spec = complete(written).map_err(|missing| {
        map.diagnostic(
            0..0,
            format!("a character without a [gltf] head needs {missing}"),
            Some("give the procedural head's sections (see stimuli-gen/characters/mira.toml), or a [gltf] section with `file = \"head.glb\"`".into()),
        )
    })?;
    let locate = |needle: &str| -> (usize, usize) {
        text.find(needle)
            .map(|offset| map.line_column(offset))
            .unwrap_or((1, 1))
    };
    let fail = |needle: &str, message: String, help: Option<String>| {
        let (line, column) = locate(needle);
        Diagnostic {
            path: path.to_path_buf(),
            line,
            column,
            message,
            help,
        }
    };
    if spec.format_version != CHARACTER_FORMAT_VERSION {
        return Err(fail(
            "format_version",
            format!(
                "unsupported character format_version {}; this stimuli-gen reads {CHARACTER_FORMAT_VERSION}",
                spec.format_version
            ),
            None,
        ));
    }
    let identifier = |s: &str| {
        !s.is_empty()
            && s.chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
    };
    if !identifier(&spec.name) {
        return Err(fail(
            "name",
            format!(
                "character name `{}` is not a lowercase identifier",
                spec.name
            ),
            Some(
                "use letters a-z, digits and `_`; it must match the protocol's character level"
                    .into(),
            ),
        ));
    }
    for (field, value, low, high) in spec.numeric_fields() {
        if !value.is_finite() || value < low || value > high {
            // Point at the key inside its own [section].
            let (section, key) = field.split_once('.').unwrap_or(("", field));
            let section_start = text.find(&format!("[{section}]")).unwrap_or(0);
            let offset = text[section_start..]
                .find(&format!("\n{key} ="))
                .map_or(section_start, |o| section_start + o + 1);
            let (line, column) = map.line_column(offset);
            return Err(Diagnostic {
                path: path.to_path_buf(),
                line,
                column,
                message: format!("{field} = {value} is outside {low}..={high}"),
                help: None,
            });
        }
    }
    let mut seen = BTreeMap::new();
    for controller in &spec.controllers {
        let at = format!("\"{}\"", controller.name);
        if !identifier(&controller.name) {
            return Err(fail(
                &at,
                format!(
                    "controller name `{}` is not a lowercase identifier",
                    controller.name
                ),
                None,
            ));
        }
        if seen.insert(controller.name.clone(), ()).is_some() {
            return Err(fail(
                &at,
                format!("controller `{}` is declared twice", controller.name),
                None,
            ));
        }
        if controller.drives.is_empty() {
            return Err(fail(
                &at,
                format!("controller `{}` drives no blendshape", controller.name),
                Some("give it e.g. drives = { jawOpen = 1.0 }".into()),
            ));
        }
        for (shape, gain) in &controller.drives {
            if !SHAPE_NAMES.contains(&shape.as_str()) {
                let close = arkit::closest(shape)
                    .map(|n| format!("did you mean `{n}`?"))
                    .unwrap_or_else(|| {
                        "blendshapes are the ARKit-52 names (and browInnerUpLeft/Right)".into()
                    });
                return Err(fail(
                    shape,
                    format!(
                        "controller `{}` drives unknown blendshape `{shape}`",
                        controller.name
                    ),
                    Some(close),
                ));
            }
            if !gain.is_finite() || gain.abs() > 2.0 {
                return Err(fail(
                    shape,
                    format!(
                        "controller `{}`: gain {gain} for `{shape}` is outside -2..=2",
                        controller.name
                    ),
                    None,
                ));
            }
        }
    }
    for (name, shape) in &spec.aliases {
        if !SHAPE_NAMES.contains(&shape.as_str()) {
            let close = arkit::closest(shape)
                .map(|n| format!("did you mean `{n}`?"))
                .unwrap_or_else(|| {
                    "an alias names an ARKit-52 blendshape (or browInnerUpLeft/Right)".into()
                });
            return Err(fail(
                &format!("\"{shape}\""),
                format!("alias `{name}` names unknown blendshape `{shape}`"),
                Some(close),
            ));
        }
    }
    if let Some(marks) = spec
        .gltf
        .as_ref()
        .and_then(|g| g.landmark_vertices.as_ref())
        && marks.len() != 68
    {
        return Err(fail(
            "landmark_vertices",
            format!(
                "gltf.landmark_vertices has {} entries; the iBUG layout needs 68",
                marks.len()
            ),
            None,
        ));
    }
    Ok(CharacterFile {
        spec,
        path: path.to_path_buf(),
    })
}

/// The spec a written file means: with a `[gltf]` head, a missing procedural section is the
/// performer's; without one, every section and the controllers are required (`Err` names
/// what is missing).
fn complete(w: WrittenSpec) -> Result<CharacterSpec, String> {
    if w.gltf.is_none() {
        let missing: Vec<&str> = [
            (w.sex.is_none(), "`sex`"),
            (w.head.is_none(), "[head]"),
            (w.eyes.is_none(), "[eyes]"),
            (w.brows.is_none(), "[brows]"),
            (w.nose.is_none(), "[nose]"),
            (w.mouth.is_none(), "[mouth]"),
            (w.hair.is_none(), "[hair]"),
            (w.expressiveness.is_none(), "[expressiveness]"),
            (w.controllers.is_none(), "[[controllers]]"),
        ]
        .into_iter()
        .filter_map(|(absent, name)| absent.then_some(name))
        .collect();
        if !missing.is_empty() {
            return Err(missing.join(", "));
        }
    }
    // The performer's file has no [gltf] section, so reading it does not come back here.
    let defaults = match w.gltf {
        Some(_) => built_in("performer").map(|f| f.spec),
        None => None,
    };
    macro_rules! section {
        ($field:ident, $name:literal) => {
            match w.$field {
                Some(value) => value,
                None => defaults
                    .as_ref()
                    .map(|d| d.$field.clone())
                    .ok_or($name.to_owned())?,
            }
        };
    }
    Ok(CharacterSpec {
        format_version: w.format_version,
        sex: match w.sex {
            Some(sex) => sex,
            None => defaults
                .as_ref()
                .map(|_| Sex::Unspecified)
                .ok_or("`sex`".to_owned())?,
        },
        head: section!(head, "[head]"),
        eyes: section!(eyes, "[eyes]"),
        brows: section!(brows, "[brows]"),
        nose: section!(nose, "[nose]"),
        mouth: section!(mouth, "[mouth]"),
        hair: section!(hair, "[hair]"),
        expressiveness: section!(expressiveness, "[expressiveness]"),
        controllers: match w.controllers {
            Some(c) => c,
            None if defaults.is_some() => vec![],
            None => return Err("[[controllers]]".to_owned()),
        },
        name: w.name,
        label: w.label,
        description: w.description,
        gltf: w.gltf,
        aliases: w.aliases,
    })
}

/// Reads and parses a character file.
pub fn load(path: &Path) -> Result<CharacterFile, Diagnostic> {
    let text = protocols::diagnostic::read_text(path, "character file")?;
    parse(path, &text)
}

/// A built-in character by name.
pub fn built_in(name: &str) -> Option<CharacterFile> {
    let (_, text) = BUILT_IN.iter().find(|(n, _)| *n == name)?;
    // The built-in files are tested to parse; a failure here is a build defect.
    parse(
        Path::new(&format!("stimuli-gen/characters/{name}.toml")),
        text,
    )
    .ok()
}

/// Finds a character: `<dir>/<name>.toml` in each of `dirs` first, then the built-ins.
pub fn find(name: &str, dirs: &[PathBuf]) -> Result<CharacterFile, Diagnostic> {
    for dir in dirs {
        let path = dir.join(format!("{name}.toml"));
        if path.exists() {
            return load(&path);
        }
    }
    built_in(name).ok_or_else(|| Diagnostic {
        path: PathBuf::from(format!("{name}.toml")),
        line: 1,
        column: 1,
        message: format!("no character `{name}`: not built in and not found in {dirs:?}"),
        help: Some(format!(
            "built-in characters: {}; or write {name}.toml and pass its folder with --characters",
            BUILT_IN.map(|(n, _)| n).join(", ")
        )),
    })
}

impl CharacterSpec {
    /// Every numeric field with its plausible range (the parametric head breaks outside them).
    fn numeric_fields(&self) -> Vec<(&'static str, f32, f32, f32)> {
        let h = &self.head;
        let e = &self.eyes;
        let b = &self.brows;
        let n = &self.nose;
        let m = &self.mouth;
        let x = &self.expressiveness;
        let mut fields = vec![
            ("head.width", h.width, 0.6, 1.6),
            ("head.height", h.height, 0.8, 1.8),
            ("head.depth", h.depth, 0.6, 1.6),
            ("head.jaw_width", h.jaw_width, 0.3, 1.0),
            ("head.chin", h.chin, 0.0, 0.3),
            ("head.cheeks", h.cheeks, 0.0, 1.0),
            ("head.blush", h.blush, 0.0, 1.0),
            ("eyes.size", e.size, 0.05, 0.2),
            ("eyes.spacing", e.spacing, 0.2, 0.7),
            ("eyes.height", e.height, -0.2, 0.3),
            ("eyes.iris_degrees", e.iris_degrees, 10.0, 45.0),
            ("eyes.upper_lid_degrees", e.upper_lid_degrees, 35.0, 80.0),
            ("brows.thickness", b.thickness, 0.01, 0.1),
            ("brows.length", b.length, 0.1, 0.4),
            ("brows.height", b.height, 0.1, 0.35),
            ("brows.arch", b.arch, -0.05, 0.1),
            ("nose.length", n.length, 0.08, 0.4),
            ("nose.width", n.width, 0.05, 0.3),
            ("nose.tip", n.tip, 0.02, 0.2),
            ("nose.height", n.height, -0.35, 0.1),
            ("mouth.width", m.width, 0.15, 0.6),
            ("mouth.height", m.height, -0.6, -0.15),
            ("mouth.upper_lip", m.upper_lip, 0.01, 0.1),
            ("mouth.lower_lip", m.lower_lip, 0.01, 0.1),
            ("expressiveness.brows", x.brows, 0.0, 2.0),
            ("expressiveness.lids", x.lids, 0.0, 2.0),
            ("expressiveness.cheeks", x.cheeks, 0.0, 2.0),
            ("expressiveness.nose", x.nose, 0.0, 2.0),
            ("expressiveness.mouth", x.mouth, 0.0, 2.0),
            ("expressiveness.jaw", x.jaw, 0.0, 2.0),
        ];
        for (name, colour) in [
            ("head.skin", h.skin),
            ("eyes.iris", e.iris),
            ("brows.color", b.color),
            ("mouth.color", m.color),
            ("hair.color", self.hair.color),
        ] {
            for c in colour {
                fields.push((name, c, 0.0, 1.0));
            }
        }
        fields
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn built_in_characters_parse() {
        for (name, text) in BUILT_IN {
            let file = parse(Path::new(name), text).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(file.spec.name, name);
        }
    }

    /// A file with a glTF head may be five lines: the procedural sections are the
    /// performer's and the controllers and landmarks are left to the head. Without a head,
    /// everything missing is named.
    #[test]
    fn a_gltf_character_may_be_five_lines_and_a_procedural_one_may_not() {
        let short =
            "format_version = 1\nname = \"ada\"\nlabel = \"Ada\"\n[gltf]\nfile = \"ada.glb\"\n";
        let file = parse(Path::new("ada.toml"), short).unwrap();
        let performer = built_in("performer").unwrap().spec;
        assert_eq!(file.spec.head, performer.head);
        assert_eq!(file.spec.sex, Sex::Unspecified);
        assert!(file.spec.controllers.is_empty());
        assert_eq!(file.spec.gltf.unwrap().landmark_vertices, None);
        let bare = "format_version = 1\nname = \"ada\"\nlabel = \"Ada\"\n";
        let err = parse(Path::new("ada.toml"), bare).unwrap_err();
        assert!(
            err.message.contains(
                "a character without a [gltf] head needs `sex`, [head], [eyes], [brows], [nose], [mouth], [hair], [expressiveness], [[controllers]]"
            ),
            "{err}"
        );
        assert!(err.help.unwrap().contains("[gltf] section"));
    }

    #[test]
    fn unknown_blendshape_is_located_with_a_suggestion() {
        let text = BUILT_IN[0].1.replacen("jawOpen = ", "jawOpn = ", 1);
        let err = parse(Path::new("mira.toml"), &text).unwrap_err();
        assert!(err.message.contains("unknown blendshape `jawOpn`"), "{err}");
        assert_eq!(err.help.as_deref(), Some("did you mean `jawOpen`?"));
        let line = text.lines().position(|l| l.contains("jawOpn")).unwrap() + 1;
        assert_eq!(err.line, line);
    }

    #[test]
    fn aliases_name_known_blendshapes() {
        let with = |aliases: &str| format!("{}\n[aliases]\n{aliases}\n", BUILT_IN[0].1);
        let good = parse(
            Path::new("mira.toml"),
            &with("\"Smile_Big_R\" = \"mouthSmileRight\""),
        )
        .unwrap();
        assert_eq!(good.spec.aliases["Smile_Big_R"], "mouthSmileRight");
        let text = with("\"Smile_Big_R\" = \"mouthSmileRigth\"");
        let err = parse(Path::new("mira.toml"), &text).unwrap_err();
        assert!(
            err.message
                .contains("alias `Smile_Big_R` names unknown blendshape `mouthSmileRigth`"),
            "{err}"
        );
        assert_eq!(err.help.as_deref(), Some("did you mean `mouthSmileRight`?"));
        assert_eq!(err.line, text.lines().count());
    }

    #[test]
    fn out_of_range_and_syntax_errors_are_located() {
        let text = BUILT_IN[0].1.replacen("spacing = ", "spacing = 9.0 #", 1);
        let err = parse(Path::new("mira.toml"), &text).unwrap_err();
        assert!(err.message.contains("eyes.spacing = 9 is outside"), "{err}");
        let line = text.lines().position(|l| l.starts_with("spacing")).unwrap() + 1;
        assert_eq!(err.line, line);

        let text = BUILT_IN[0].1.replacen("[eyes]", "[eyes\n", 1);
        let err = parse(Path::new("mira.toml"), &text).unwrap_err();
        assert!(err.line > 1, "{err}");

        let text = BUILT_IN[0].1.replacen("[eyes]", "[eyes]\ncolour = 3", 1);
        let err = parse(Path::new("mira.toml"), &text).unwrap_err();
        assert!(err.message.contains("unknown field `colour`"), "{err}");
    }
}
