//! Which of a mesh's morph targets is each shape: a file may have two versions of one shape
//! (VRoid's `Fcl_EYE_Close_L` beside its `eyeBlinkLeft`), or an ARKit-named target that
//! moves nothing beside a VRoid one that does (`jawOpen` and `Fcl_MTH_A`). Per mesh and
//! shape the best-matched target that moves a vertex is the shape (`arkit::Match` ranks
//! them); the others are passed over, never added to it, and reported.

use crate::arkit::{Match, Part, Resolved, SHAPE_NAMES};
use crate::mesh::MorphTarget;

/// One mesh's morph targets by name, gathered over its primitives (which share the names),
/// each with the vertices it moves in the head's numbering.
#[derive(Default)]
pub(super) struct MeshTargets {
    pub(super) mesh: String,
    targets: Vec<NamedTarget>,
}

struct NamedTarget {
    name: String,
    resolved: Vec<Resolved>,
    moved: MorphTarget,
}

impl MeshTargets {
    pub(super) fn new(mesh: String) -> Self {
        Self {
            mesh,
            targets: vec![],
        }
    }

    /// The target `name` (whether or not this primitive moves any vertex of it).
    pub(super) fn target(&mut self, name: &str, resolved: Vec<Resolved>) -> &mut MorphTarget {
        let k = match self.targets.iter().position(|t| t.name == name) {
            Some(k) => k,
            None => {
                self.targets.push(NamedTarget {
                    name: name.to_owned(),
                    resolved,
                    moved: MorphTarget::default(),
                });
                self.targets.len() - 1
            }
        };
        &mut self.targets[k].moved
    }
}

/// Why a morph target does not drive the shape its name stands for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PassedOver {
    /// It moves no vertex (an empty placeholder, as VRoid files have for ARKit names).
    MovesNothing,
    /// Another version of the shape, better matched, was chosen; the two are not added.
    AnotherVersion,
}

/// How one shape of one mesh was chosen, where it had two targets or more, or an
/// approximation.
#[derive(Clone, Debug, PartialEq)]
pub struct TargetChoice {
    pub shape: &'static str,
    pub mesh: String,
    /// The target that is the shape, how its name matched and which part of it; `None` where
    /// no target of the shape moves a vertex.
    pub chosen: Option<(String, Match, Part)>,
    pub passed_over: Vec<(String, PassedOver)>,
}

/// Fills each shape of `targets` (indexed like `SHAPE_NAMES`, vertices sorted) from the meshes'
/// chosen targets, a half of a VRoid shape of both sides weighted across the face's midline,
/// and says what was chosen where a mesh had more than one target for a shape or an
/// approximation was used. `positions` are the head's placed vertices.
pub(super) fn choose(
    meshes: Vec<MeshTargets>,
    positions: &[[f32; 3]],
    targets: &mut [MorphTarget],
) -> Vec<TargetChoice> {
    let mut choices = vec![];
    // (shape, part, the chosen target's moves).
    let mut chosen: Vec<(usize, Part, MorphTarget)> = vec![];
    for mesh in meshes {
        let mut shapes: Vec<usize> = mesh
            .targets
            .iter()
            .flat_map(|t| t.resolved.iter().map(|r| r.shape))
            .collect();
        shapes.sort_unstable();
        shapes.dedup();
        for shape in shapes {
            // The candidates in file order; the best-matched one that moves wins, a whole
            // target before a half at one rank, the file's first before a later one.
            let mut candidates: Vec<(&NamedTarget, Resolved)> = mesh
                .targets
                .iter()
                .filter_map(|t| {
                    let r = t.resolved.iter().find(|r| r.shape == shape)?;
                    Some((t, *r))
                })
                .collect();
            candidates.sort_by_key(|(_, r)| (r.matched, r.part != Part::Whole));
            let winner = candidates
                .iter()
                .position(|(t, _)| !t.moved.vertices.is_empty());
            let passed_over: Vec<(String, PassedOver)> = candidates
                .iter()
                .enumerate()
                .filter(|(k, _)| Some(*k) != winner)
                .map(|(_, (t, _))| {
                    let why = if t.moved.vertices.is_empty() {
                        PassedOver::MovesNothing
                    } else {
                        PassedOver::AnotherVersion
                    };
                    (t.name.clone(), why)
                })
                .collect();
            let won = winner.map(|k| candidates[k]);
            if let Some((target, resolved)) = won {
                chosen.push((shape, resolved.part, target.moved.clone()));
            }
            // A lone target that moves nothing is no choice (an eye mesh carries every
            // shape's name); `characters --check` lists the shapes missing overall.
            let approximated = won.is_some_and(|(_, r)| r.matched == Match::Approximation);
            if candidates.len() > 1 || approximated {
                choices.push(TargetChoice {
                    shape: SHAPE_NAMES[shape],
                    mesh: mesh.mesh.clone(),
                    chosen: won.map(|(t, r)| (t.name.clone(), r.matched, r.part)),
                    passed_over,
                });
            }
        }
    }
    let left = left_side(&chosen, positions);
    for (shape, part, moved) in chosen {
        let target = &mut targets[shape];
        let weights = half_weights(&moved, part, left, positions);
        for (k, v) in moved.vertices.iter().enumerate() {
            let w = weights[k];
            if w <= 0.0 {
                continue;
            }
            target.vertices.push(*v);
            target.deltas.push(moved.deltas[k].map(|d| d * w));
            target
                .normal_deltas
                .push(moved.normal_deltas[k].map(|d| d * w));
        }
    }
    // Meshes number their vertices apart, so a shape lists each vertex once; the rig
    // binary-searches them in order.
    for target in targets.iter_mut() {
        let mut order: Vec<usize> = (0..target.vertices.len()).collect();
        order.sort_by_key(|k| target.vertices[*k]);
        target.vertices = order.iter().map(|k| target.vertices[*k]).collect();
        target.deltas = order.iter().map(|k| target.deltas[*k]).collect();
        target.normal_deltas = order.iter().map(|k| target.normal_deltas[*k]).collect();
    }
    choices
}

/// The sign of x on the character's left: from the file's own sided shapes (the first whole
/// `…Left`/`…Right` pair chosen, by where each moves most), else +1 (glTF faces +z, so its
/// left is +x).
fn left_side(chosen: &[(usize, Part, MorphTarget)], positions: &[[f32; 3]]) -> f32 {
    let centre_x = |shape: usize| -> Option<f32> {
        let (mut sum, mut weight) = (0.0f32, 0.0f32);
        for (s, part, moved) in chosen {
            if *s != shape || *part != Part::Whole {
                continue;
            }
            for (v, d) in moved.vertices.iter().zip(&moved.deltas) {
                let length = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                sum += positions.get(*v as usize)?[0] * length;
                weight += length;
            }
        }
        (weight > 0.0).then_some(sum / weight)
    };
    SHAPE_NAMES
        .iter()
        .enumerate()
        .filter_map(|(i, name)| {
            let stem = name.strip_suffix("Left")?;
            let right = SHAPE_NAMES
                .iter()
                .position(|n| *n == format!("{stem}Right"))?;
            let (l, r) = (centre_x(i)?, centre_x(right)?);
            (l != r).then_some(if l > r { 1.0 } else { -1.0 })
        })
        .next()
        .unwrap_or(1.0)
}

/// Per moved vertex, the share of it a part drives: all of it for a whole target; for a half,
/// a smoothstep across the midline of the target's moved vertices, over a fifth of its width,
/// so the two halves add up to the whole target and meet without a seam.
fn half_weights(moved: &MorphTarget, part: Part, left: f32, positions: &[[f32; 3]]) -> Vec<f32> {
    if part == Part::Whole {
        return vec![1.0; moved.vertices.len()];
    }
    let xs: Vec<f32> = moved
        .vertices
        .iter()
        .map(|v| positions.get(*v as usize).map_or(0.0, |p| p[0]))
        .collect();
    let (lo, hi) = xs
        .iter()
        .fold((f32::MAX, f32::MIN), |(lo, hi), x| (lo.min(*x), hi.max(*x)));
    let (middle, ramp) = ((lo + hi) / 2.0, ((hi - lo) / 10.0).max(1e-6));
    xs.iter()
        .map(|x| {
            let t = ((left * (x - middle) / ramp + 1.0) / 2.0).clamp(0.0, 1.0);
            let on_left = t * t * (3.0 - 2.0 * t);
            if part == Part::LeftHalf {
                on_left
            } else {
                1.0 - on_left
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arkit::shape_index;

    fn resolved(shape: &str, matched: Match, part: Part) -> Resolved {
        Resolved {
            shape: shape_index(shape).unwrap(),
            matched,
            part,
        }
    }

    /// A target moving `vertices` by `delta` each.
    fn moves(mesh: &mut MeshTargets, name: &str, r: Vec<Resolved>, vertices: &[u32], delta: f32) {
        let target = mesh.target(name, r);
        for v in vertices {
            target.vertices.push(*v);
            target.deltas.push([0.0, delta, 0.0]);
            target.normal_deltas.push([0.0; 3]);
        }
    }

    #[test]
    fn the_best_matched_moving_target_is_the_shape_and_nothing_is_added() {
        let positions: Vec<[f32; 3]> = (0..6).map(|v| [v as f32 - 2.5, 0.0, 0.0]).collect();
        let mut mesh = MeshTargets::new("Face".into());
        let blink = |m| vec![resolved("eyeBlinkLeft", m, Part::Whole)];
        moves(
            &mut mesh,
            "Fcl_EYE_Close_L",
            blink(Match::ExporterAlias),
            &[3, 4],
            2.0,
        );
        moves(
            &mut mesh,
            "eyeBlinkLeft",
            blink(Match::ExactName),
            &[4, 5],
            1.0,
        );
        let jaw = |m| vec![resolved("jawOpen", m, Part::Whole)];
        moves(&mut mesh, "jawOpen", jaw(Match::ExactName), &[], 0.0);
        moves(
            &mut mesh,
            "Fcl_MTH_A",
            jaw(Match::Approximation),
            &[0, 1],
            3.0,
        );
        let mut targets: Vec<MorphTarget> =
            SHAPE_NAMES.iter().map(|_| MorphTarget::default()).collect();
        let choices = choose(vec![mesh], &positions, &mut targets);
        let eye = &targets[shape_index("eyeBlinkLeft").unwrap()];
        assert_eq!(eye.vertices, [4, 5]);
        assert_eq!(
            eye.deltas,
            [[0.0, 1.0, 0.0]; 2],
            "one target's deltas, not a sum"
        );
        let jaw_open = &targets[shape_index("jawOpen").unwrap()];
        assert_eq!(jaw_open.vertices, [0, 1]);
        assert_eq!(
            choices,
            [
                TargetChoice {
                    shape: "eyeBlinkLeft",
                    mesh: "Face".into(),
                    chosen: Some(("eyeBlinkLeft".into(), Match::ExactName, Part::Whole)),
                    passed_over: vec![("Fcl_EYE_Close_L".into(), PassedOver::AnotherVersion)],
                },
                TargetChoice {
                    shape: "jawOpen",
                    mesh: "Face".into(),
                    chosen: Some(("Fcl_MTH_A".into(), Match::Approximation, Part::Whole)),
                    passed_over: vec![("jawOpen".into(), PassedOver::MovesNothing)],
                },
            ]
        );
    }

    #[test]
    fn a_shape_of_both_sides_splits_into_halves_that_add_up_to_it() {
        // Eleven vertices across x = -1 … 1; the file's eyeBlinkLeft moves the -x side, so
        // its left is -x (a model facing -z).
        let positions: Vec<[f32; 3]> = (0..11).map(|v| [v as f32 / 5.0 - 1.0, 0.0, 0.0]).collect();
        let mut mesh = MeshTargets::new("Face".into());
        moves(
            &mut mesh,
            "Fcl_EYE_Close_L",
            vec![resolved("eyeBlinkLeft", Match::ExporterAlias, Part::Whole)],
            &[0, 1],
            1.0,
        );
        moves(
            &mut mesh,
            "Fcl_EYE_Close_R",
            vec![resolved("eyeBlinkRight", Match::ExporterAlias, Part::Whole)],
            &[9, 10],
            1.0,
        );
        let smile = vec![
            resolved("mouthSmileLeft", Match::Approximation, Part::LeftHalf),
            resolved("mouthSmileRight", Match::Approximation, Part::RightHalf),
        ];
        moves(
            &mut mesh,
            "Fcl_MTH_Joy",
            smile,
            &(0..11).collect::<Vec<_>>(),
            1.0,
        );
        let mut targets: Vec<MorphTarget> =
            SHAPE_NAMES.iter().map(|_| MorphTarget::default()).collect();
        choose(vec![mesh], &positions, &mut targets);
        let share = |shape: &str, v: u32| {
            let t = &targets[shape_index(shape).unwrap()];
            t.vertices
                .iter()
                .position(|x| *x == v)
                .map_or(0.0, |k| t.deltas[k][1])
        };
        for v in 0..11 {
            let sum = share("mouthSmileLeft", v) + share("mouthSmileRight", v);
            assert!((sum - 1.0).abs() < 1e-6, "vertex {v}: {sum}");
        }
        assert_eq!(share("mouthSmileLeft", 0), 1.0, "-x is this file's left");
        assert_eq!(share("mouthSmileRight", 10), 1.0);
        assert!(
            (share("mouthSmileLeft", 5) - 0.5).abs() < 1e-6,
            "the midline"
        );
    }

    /// The VRoid-style fixture (`tests/data/web-avatar/make-vroid.mjs`: juno with
    /// `Fcl_EYE_Close_L` a copy of `eyeBlinkLeft`, an empty `jawOpen` beside `Fcl_MTH_A`,
    /// empty smiles beside `Fcl_MTH_Joy`; nine 2048² WebP textures, 246 joints, meshopt) read
    /// at scale 1, against juno's own rig.
    #[test]
    fn a_vroid_avatar_blinks_once_and_opens_its_mouth() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/data/web-avatar/vroid_web.glb");
        let gltf = crate::character::GltfMesh {
            file: path.clone(),
            landmark_vertices: None,
            scale: Some(1.0),
            max_vertices: None,
            head_joint: None,
        };
        let (head, notes) = super::super::load_head(&gltf, &Default::default(), &path).unwrap();
        assert_eq!(head.rest.textures.len(), 9);
        assert!(
            head.rest
                .textures
                .iter()
                .all(|t| t.dimensions() == (2048, 2048))
        );
        let juno = crate::rig::Rig::procedural(&crate::character::built_in("juno").unwrap().spec);
        let marks = juno.landmark_vertices().unwrap();
        let shape = |name: &str| shape_index(name).unwrap();
        // The imported vertex at each of juno's landmarks (meshopt reorders vertices).
        let at = |landmark: usize| -> u32 {
            let p = juno.rest.positions[marks[landmark] as usize];
            let gap = |q: &[f32; 3]| (0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f32>();
            (0..head.rest.positions.len() as u32)
                .min_by(|a, b| {
                    gap(&head.rest.positions[*a as usize])
                        .total_cmp(&gap(&head.rest.positions[*b as usize]))
                })
                .unwrap()
        };
        let delta = |targets: &[MorphTarget], s: usize, v: u32| -> [f32; 3] {
            let t = &targets[s];
            t.vertices
                .binary_search(&v)
                .map_or([0.0; 3], |k| t.deltas[k])
        };
        let length = |d: [f32; 3]| (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let largest = |t: &MorphTarget| t.deltas.iter().map(|d| length(*d)).fold(0.0, f32::max);
        // The lid moves as far as one target moves it, not twice as far (positions are 14-bit).
        let (imported, own) = (
            largest(&head.targets[shape("eyeBlinkLeft")]),
            largest(&juno.targets[shape("eyeBlinkLeft")]),
        );
        assert!((imported / own - 1.0).abs() < 0.01, "{imported} for {own}");
        let upper_lid = at(44);
        let (moved, want) = (
            delta(&head.targets, shape("eyeBlinkLeft"), upper_lid),
            delta(&juno.targets, shape("eyeBlinkLeft"), marks[44]),
        );
        assert!(length(want) > 0.01);
        assert!(
            (0..3).all(|k| (moved[k] - want[k]).abs() < 0.01 * length(want)),
            "the lid: {moved:?} for {want:?}"
        );
        // jawOpen, from Fcl_MTH_A, moves the lower lip down as juno's jawOpen does.
        let lower_lip = at(57);
        let (moved, want) = (
            delta(&head.targets, shape("jawOpen"), lower_lip),
            delta(&juno.targets, shape("jawOpen"), marks[57]),
        );
        assert!(want[1] < -0.05, "juno's jaw opens: {want:?}");
        assert!(
            (0..3).all(|k| (moved[k] - want[k]).abs() < 0.01 * length(want)),
            "the lower lip: {moved:?} for {want:?}"
        );
        // Fcl_MTH_Joy's halves: the left corner (54) smiles with mouthSmileLeft only.
        let (left, right) = (at(54), at(48));
        // Both smiles at a vertex, as Fcl_MTH_Joy was made.
        let smile = |targets: &[MorphTarget], v: u32| {
            let (a, b) = (
                delta(targets, shape("mouthSmileLeft"), v),
                delta(targets, shape("mouthSmileRight"), v),
            );
            length([a[0] + b[0], a[1] + b[1], a[2] + b[2]])
        };
        let juno_smile = |m: u32| smile(&juno.targets, m);
        assert!((smile(&head.targets, left) / juno_smile(marks[54]) - 1.0).abs() < 0.01);
        let own_side = length(delta(&head.targets, shape("mouthSmileLeft"), left));
        let other_side = length(delta(&head.targets, shape("mouthSmileLeft"), right));
        assert!(own_side > 0.9 * juno_smile(marks[54]), "{own_side}");
        assert!(
            other_side < 0.01 * own_side,
            "{other_side} at the right corner"
        );
        // What was chosen is said.
        let chosen = |s: &str| {
            notes
                .choices
                .iter()
                .find(|c| c.shape == s)
                .and_then(|c| c.chosen.clone())
                .map(|c| c.0)
        };
        assert_eq!(chosen("eyeBlinkLeft").as_deref(), Some("eyeBlinkLeft"));
        assert_eq!(chosen("jawOpen").as_deref(), Some("Fcl_MTH_A"));
        assert_eq!(chosen("mouthSmileRight").as_deref(), Some("Fcl_MTH_Joy"));
    }
}
