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
    fn names_are_unique_and_found() {
        for (i, name) in NAMES.iter().enumerate() {
            assert_eq!(index(name), Some(i));
            assert_eq!(index_ignore_case(&name.to_uppercase()), Some(i));
        }
        assert_eq!(closest("browInnrUp"), Some("browInnerUp"));
        assert_eq!(closest("completely different"), None);
    }
}
