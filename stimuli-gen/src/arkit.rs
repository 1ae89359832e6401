//! The ARKit-52 blendshape vocabulary (`ARFaceAnchor.BlendShapeLocation`), in Apple's order.
//! "Left" is the performer's (and the character's) own left, which is image right.

/// Number of ARKit blendshapes.
pub const COUNT: usize = 52;

/// The 52 names, in the order Apple documents them (and Live Link Face writes them).
pub const NAMES: [&str; COUNT] = [
    "eyeBlinkLeft",
    "eyeLookDownLeft",
    "eyeLookInLeft",
    "eyeLookOutLeft",
    "eyeLookUpLeft",
    "eyeSquintLeft",
    "eyeWideLeft",
    "eyeBlinkRight",
    "eyeLookDownRight",
    "eyeLookInRight",
    "eyeLookOutRight",
    "eyeLookUpRight",
    "eyeSquintRight",
    "eyeWideRight",
    "jawForward",
    "jawLeft",
    "jawRight",
    "jawOpen",
    "mouthClose",
    "mouthFunnel",
    "mouthPucker",
    "mouthLeft",
    "mouthRight",
    "mouthSmileLeft",
    "mouthSmileRight",
    "mouthFrownLeft",
    "mouthFrownRight",
    "mouthDimpleLeft",
    "mouthDimpleRight",
    "mouthStretchLeft",
    "mouthStretchRight",
    "mouthRollLower",
    "mouthRollUpper",
    "mouthShrugLower",
    "mouthShrugUpper",
    "mouthPressLeft",
    "mouthPressRight",
    "mouthLowerDownLeft",
    "mouthLowerDownRight",
    "mouthUpperUpLeft",
    "mouthUpperUpRight",
    "browDownLeft",
    "browDownRight",
    "browInnerUp",
    "browOuterUpLeft",
    "browOuterUpRight",
    "cheekPuff",
    "cheekSquintLeft",
    "cheekSquintRight",
    "noseSneerLeft",
    "noseSneerRight",
    "tongueOut",
];

/// The rig's blendshapes: ARKit-52 followed by the two rig-only halves of `browInnerUp`.
pub const SHAPE_NAMES: [&str; 54] = {
    let mut names = [""; 54];
    let mut i = 0;
    while i < COUNT {
        names[i] = NAMES[i];
        i += 1;
    }
    names[52] = "browInnerUpLeft";
    names[53] = "browInnerUpRight";
    names
};

/// Index of a blendshape in [`SHAPE_NAMES`].
pub fn shape_index(name: &str) -> Option<usize> {
    SHAPE_NAMES.iter().position(|n| *n == name)
}

/// Index of an ARKit name (exact, case-sensitive).
pub fn index(name: &str) -> Option<usize> {
    NAMES.iter().position(|n| *n == name)
}

/// Index of a name written with any capitalisation (Live Link Face writes `EyeBlinkLeft`).
pub fn index_ignore_case(name: &str) -> Option<usize> {
    NAMES.iter().position(|n| n.eq_ignore_ascii_case(name))
}

/// Exporters' names for the rig's shapes that word-matching (see [`resolve`]) does not find:
/// (the name's key — its words in lower case, a side word moved to the end —, rig shape).
/// Character Creator 4's ARKit-like set, Faceshift's 51 (ARKit's predecessor) and VRoid's
/// eye closing, the VRoid `Fcl_*` shape that is an ARKit one.
pub const ALIASES: &[(&str, &str)] = &[
    // Character Creator 4 (Reallusion), per side where CC splits it.
    ("browraiseinnerleft", "browInnerUpLeft"),
    ("browraiseinnerright", "browInnerUpRight"),
    ("browraiseouterleft", "browOuterUpLeft"),
    ("browraiseouterright", "browOuterUpRight"),
    ("browdropleft", "browDownLeft"),
    ("browdropright", "browDownRight"),
    ("cheekraiseleft", "cheekSquintLeft"),
    ("cheekraiseright", "cheekSquintRight"),
    ("mouthrollinupper", "mouthRollUpper"),
    ("mouthrollinlower", "mouthRollLower"),
    ("mouthupupperleft", "mouthUpperUpLeft"),
    ("mouthupupperright", "mouthUpperUpRight"),
    ("mouthdownlowerleft", "mouthLowerDownLeft"),
    ("mouthdownlowerright", "mouthLowerDownRight"),
    // Faceshift.
    ("browsdleft", "browDownLeft"),
    ("browsdright", "browDownRight"),
    ("browsuc", "browInnerUp"),
    ("browsuleft", "browOuterUpLeft"),
    ("browsuright", "browOuterUpRight"),
    ("lipsfunnel", "mouthFunnel"),
    ("lipspucker", "mouthPucker"),
    ("puff", "cheekPuff"),
    // VRoid.
    ("fcleyecloseleft", "eyeBlinkLeft"),
    ("fcleyecloseright", "eyeBlinkRight"),
];

/// A name's key for matching across conventions: a namespace (`blendShape1.`, `Head:`) dropped,
/// split into words at `_`, `-`, `.`, spaces and lower-to-upper case changes, lower-cased, a
/// side word (`l`, `left`, `r`, `right`) moved to the end as `left`/`right`. So `eyeBlink_L`,
/// `Eye_Blink_L`, `EyeBlinkLeft`, `eyeBlinkL` and `Eye_L_Blink` all key as `eyeblinkleft`.
pub fn key(name: &str) -> String {
    let name = name.rsplit(['.', ':', '|']).next().unwrap_or(name);
    let mut words: Vec<String> = Vec::new();
    let mut word = String::new();
    let mut previous_lower = false;
    for c in name.chars() {
        if matches!(c, '_' | '-' | ' ') {
            if !word.is_empty() {
                words.push(std::mem::take(&mut word));
            }
            previous_lower = false;
            continue;
        }
        if c.is_uppercase() && previous_lower && !word.is_empty() {
            words.push(std::mem::take(&mut word));
        }
        previous_lower = c.is_lowercase() || c.is_ascii_digit();
        word.extend(c.to_lowercase());
    }
    if !word.is_empty() {
        words.push(word);
    }
    let mut side = None;
    words.retain(|w| match w.as_str() {
        "l" | "left" => {
            side = Some("left");
            false
        }
        "r" | "right" => {
            side = Some("right");
            false
        }
        _ => true,
    });
    let mut out = words.concat();
    if let Some(side) = side {
        out.push_str(side);
    }
    out
}

/// VRoid Studio's own expressions (`Fcl_MTH_A`, `Fcl_MTH_Joy`, …) read as the ARKit shapes
/// nearest in what they move: (key, shape, or for a shape VRoid makes once for both sides,
/// the left and right shapes its two halves drive). An approximation: VRoid's mouth vowels
/// move jaw and lips together, its emotions whole regions; used only where the file has no
/// moving target of the ARKit name, and a character's `[aliases]` overrides it.
pub const VROID_APPROXIMATIONS: &[(&str, VroidShape)] = &[
    // The open "a" mouth: mostly the jaw.
    ("fclmtha", VroidShape::Whole("jawOpen")),
    ("fclmthu", VroidShape::Whole("mouthPucker")),
    ("fclmtho", VroidShape::Whole("mouthFunnel")),
    // The spread "i" lips: the corners pulled out.
    (
        "fclmthi",
        VroidShape::Halves("mouthStretchLeft", "mouthStretchRight"),
    ),
    (
        "fclmthjoy",
        VroidShape::Halves("mouthSmileLeft", "mouthSmileRight"),
    ),
    (
        "fclmthsorrow",
        VroidShape::Halves("mouthFrownLeft", "mouthFrownRight"),
    ),
    (
        "fclbrwangry",
        VroidShape::Halves("browDownLeft", "browDownRight"),
    ),
    ("fclbrwsurprised", VroidShape::Whole("browInnerUp")),
    (
        "fcleyesurprised",
        VroidShape::Halves("eyeWideLeft", "eyeWideRight"),
    ),
];

/// What one VRoid expression stands for (see [`VROID_APPROXIMATIONS`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VroidShape {
    /// One shape.
    Whole(&'static str),
    /// A shape of both sides: its character-left half drives the first, its right the second.
    Halves(&'static str, &'static str),
}

/// How a morph target's name was matched to a shape, best first: where a file has two
/// targets for one shape, the best-matched one that moves vertices is the shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Match {
    /// The character file's own `[aliases]`.
    CharacterAlias,
    /// The ARKit name exactly.
    ExactName,
    /// The name in another capitalisation (`EyeBlinkLeft`).
    AnyCase,
    /// The name's words in another convention (`Eye_Blink_L`).
    Words,
    /// An exporter's other name for it ([`ALIASES`]).
    ExporterAlias,
    /// A VRoid expression read as the nearest shape ([`VROID_APPROXIMATIONS`]).
    Approximation,
}

/// Which part of a morph target drives a shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Part {
    Whole,
    /// The character-left half (a VRoid shape of both sides).
    LeftHalf,
    RightHalf,
}

/// A shape a morph target stands for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Resolved {
    /// Index in [`SHAPE_NAMES`].
    pub shape: usize,
    pub matched: Match,
    pub part: Part,
}

/// The rig shapes a morph target's name stands for: the character's own `aliases` first
/// (name → shape, exact), then the name itself, exactly or in any capitalisation, then its
/// [`key`] against the shapes' keys and [`ALIASES`], then [`VROID_APPROXIMATIONS`] (two
/// shapes for a VRoid shape of both sides, one half each). Empty: not a blendshape (a
/// viseme, a corrective).
pub fn resolve(name: &str, aliases: &std::collections::BTreeMap<String, String>) -> Vec<Resolved> {
    let whole = |shape: usize, matched: Match| {
        vec![Resolved {
            shape,
            matched,
            part: Part::Whole,
        }]
    };
    if let Some(shape) = aliases.get(name) {
        return shape_index(shape).map_or_else(Vec::new, |i| whole(i, Match::CharacterAlias));
    }
    if let Some(i) = shape_index(name) {
        return whole(i, Match::ExactName);
    }
    if let Some(i) = SHAPE_NAMES
        .iter()
        .position(|n| n.eq_ignore_ascii_case(name))
    {
        return whole(i, Match::AnyCase);
    }
    let wanted = key(name);
    if let Some(i) = SHAPE_NAMES.iter().position(|n| key(n) == wanted) {
        return whole(i, Match::Words);
    }
    if let Some(i) = ALIASES
        .iter()
        .find(|(k, _)| *k == wanted)
        .and_then(|(_, shape)| shape_index(shape))
    {
        return whole(i, Match::ExporterAlias);
    }
    let Some((_, vroid)) = VROID_APPROXIMATIONS.iter().find(|(k, _)| *k == wanted) else {
        return vec![];
    };
    match *vroid {
        VroidShape::Whole(shape) => {
            shape_index(shape).map_or_else(Vec::new, |i| whole(i, Match::Approximation))
        }
        VroidShape::Halves(left, right) => [(left, Part::LeftHalf), (right, Part::RightHalf)]
            .into_iter()
            .filter_map(|(shape, part)| {
                Some(Resolved {
                    shape: shape_index(shape)?,
                    matched: Match::Approximation,
                    part,
                })
            })
            .collect(),
    }
}

/// The closest ARKit name, for "did you mean" help.
pub fn closest(name: &str) -> Option<&'static str> {
    NAMES
        .iter()
        .map(|n| {
            (
                strsim::damerau_levenshtein(&n.to_ascii_lowercase(), &name.to_ascii_lowercase()),
                *n,
            )
        })
        .filter(|(d, _)| *d <= 4)
        .min()
        .map(|(_, n)| n)
}

/// A full set of weights, indexed like [`NAMES`].
pub type Weights = [f32; COUNT];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exporters_names_resolve_to_the_rig_shapes() {
        let none = std::collections::BTreeMap::new();
        let cases = [
            ("eyeBlinkLeft", "eyeBlinkLeft"),
            ("EyeBlinkLeft", "eyeBlinkLeft"),
            ("eyeBlink_L", "eyeBlinkLeft"),
            ("Eye_Blink_L", "eyeBlinkLeft"),
            ("eyeBlinkL", "eyeBlinkLeft"),
            ("Eye_L_Look_Down", "eyeLookDownLeft"),
            ("blendShape1.mouthSmile_R", "mouthSmileRight"),
            ("Head:jawOpen", "jawOpen"),
            ("Jaw_L", "jawLeft"),
            ("Mouth_Roll_In_Upper", "mouthRollUpper"),
            ("Brow_Raise_Inner_L", "browInnerUpLeft"),
            ("Cheek_Raise_R", "cheekSquintRight"),
            ("BrowsU_C", "browInnerUp"),
            ("LipsFunnel", "mouthFunnel"),
            ("Fcl_EYE_Close_R", "eyeBlinkRight"),
        ];
        let shapes = |name: &str, aliases| -> Vec<(&str, Match, Part)> {
            resolve(name, aliases)
                .iter()
                .map(|r| (SHAPE_NAMES[r.shape], r.matched, r.part))
                .collect()
        };
        for (name, shape) in cases {
            let found = shapes(name, &none);
            assert_eq!(found.len(), 1, "{name}");
            assert_eq!(found[0].0, shape, "{name}");
            assert_eq!(found[0].2, Part::Whole, "{name}");
        }
        assert_eq!(shapes("eyeBlinkLeft", &none)[0].1, Match::ExactName);
        assert_eq!(shapes("EyeBlinkLeft", &none)[0].1, Match::AnyCase);
        assert_eq!(shapes("Eye_Blink_L", &none)[0].1, Match::Words);
        assert_eq!(shapes("Fcl_EYE_Close_L", &none)[0].1, Match::ExporterAlias);
        for name in ["viseme_aa", "Fcl_MTH_Close", "eyeLashes", "mouthSmile"] {
            assert!(resolve(name, &none).is_empty(), "{name}");
        }
        // VRoid's expressions, approximated: a vowel is one shape, a smile two halves.
        assert_eq!(
            shapes("Fcl_MTH_A", &none),
            [("jawOpen", Match::Approximation, Part::Whole)]
        );
        assert_eq!(
            shapes("Fcl_MTH_Joy", &none),
            [
                ("mouthSmileLeft", Match::Approximation, Part::LeftHalf),
                ("mouthSmileRight", Match::Approximation, Part::RightHalf)
            ]
        );
        for (_, vroid) in VROID_APPROXIMATIONS {
            let named = match vroid {
                VroidShape::Whole(a) => vec![*a],
                VroidShape::Halves(a, b) => vec![*a, *b],
            };
            assert!(named.iter().all(|n| shape_index(n).is_some()), "{named:?}");
        }
        let own: std::collections::BTreeMap<String, String> = [
            ("Smile_Big".to_owned(), "mouthSmileLeft".to_owned()),
            ("Fcl_MTH_A".to_owned(), "mouthFunnel".to_owned()),
        ]
        .into();
        assert_eq!(
            shapes("Smile_Big", &own),
            [("mouthSmileLeft", Match::CharacterAlias, Part::Whole)]
        );
        // The character's aliases override VRoid's approximations.
        assert_eq!(
            shapes("Fcl_MTH_A", &own),
            [("mouthFunnel", Match::CharacterAlias, Part::Whole)]
        );
        // Every shape's own key is distinct, so word-matching never picks between two.
        let keys: std::collections::BTreeSet<String> = SHAPE_NAMES.iter().map(|n| key(n)).collect();
        assert_eq!(keys.len(), SHAPE_NAMES.len());
    }

    #[test]
    fn names_are_unique_and_found() {
        for (i, name) in NAMES.iter().enumerate() {
            assert_eq!(index(name), Some(i));
            assert_eq!(index_ignore_case(&name.to_uppercase()), Some(i));
        }
        assert_eq!(closest("browInnrUp"), Some("browInnerUp"));
        assert_eq!(closest("completely different"), None);
    }
}
