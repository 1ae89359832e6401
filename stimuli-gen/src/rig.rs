//! A character's rig: its rest mesh, one morph target (vertex deltas) per blendshape, and its
//! controllers. Evaluating a pose is linear: `positions = rest + Σ weight_i · delta_i`.
//!
//! Blendshapes are the ARKit-52 set plus per-side halves of the bilateral `browInnerUp`
//! (`browInnerUpLeft`/`Right`), which a rig needs for its per-side inner-brow controllers.
//! Controllers are sliders in `[0, 1]`; each drives blendshapes with the gains its character
//! file gives, so two rigs can answer the same controller differently.

use std::sync::OnceLock;

use nalgebra::{DMatrix, DVector, Dyn, SVD};

use crate::arkit::{self, SHAPE_NAMES, shape_index};
use crate::character::CharacterSpec;
use crate::face::{self, FacePose, LEFT, RIGHT};
use crate::mesh::{Mesh, MorphTarget};

/// What a blendshape at weight 1 does to the face, before the character's expressiveness.
/// These follow the FACS action each ARKit shape stands for (shared/notes/face-domain.md §2.3).
pub fn shape_pose(name: &str) -> FacePose {
    let mut p = FacePose::default();
    let s = if name.ends_with("Left") { LEFT } else { RIGHT };
    let base = name.trim_end_matches("Left").trim_end_matches("Right");
    let inward = if s == LEFT { -1.0 } else { 1.0 };
    match base {
        "eyeBlink" => {
            p.upper_lid[s] = 1.0;
            p.lower_lid[s] = 0.1;
        }
        "eyeWide" => p.upper_lid[s] = -0.6,
        "eyeSquint" => {
            p.lower_lid[s] = 0.6;
            p.upper_lid[s] = 0.12;
        }
        "eyeLookUp" => {
            p.eye_pitch[s] = 0.35;
            p.upper_lid[s] = -0.1;
        }
        "eyeLookDown" => {
            p.eye_pitch[s] = -0.35;
            p.upper_lid[s] = 0.2;
        }
        "eyeLookIn" => p.eye_yaw[s] = 0.4 * inward,
        "eyeLookOut" => p.eye_yaw[s] = -0.4 * inward,
        "jawOpen" => p.jaw_open = 1.0,
        "jawForward" => p.jaw_forward = 1.0,
        "jaw" if name == "jawLeft" => p.jaw_side = 1.0,
        "jaw" if name == "jawRight" => p.jaw_side = -1.0,
        "mouthClose" => p.close = 1.0,
        "mouthFunnel" => p.funnel = 1.0,
        "mouthPucker" => p.pucker = 1.0,
        "mouth" if name == "mouthLeft" => p.mouth_side = 1.0,
        "mouth" if name == "mouthRight" => p.mouth_side = -1.0,
        "mouthSmile" => {
            p.corner_dy[s] = 0.12;
            p.corner_dx[s] = 0.06;
            p.crease_nasolabial[s] = 0.7;
            p.cheek_raise[s] = 0.25;
        }
        "mouthFrown" => {
            p.corner_dy[s] = -0.075;
            p.corner_dx[s] = -0.005;
        }
        "mouthDimple" => {
            p.corner_dx[s] = 0.035;
            p.corner_dy[s] = 0.01;
        }
        "mouthStretch" => {
            p.corner_dx[s] = 0.07;
            p.corner_dy[s] = -0.025;
            p.lower_drop[s] = 0.012;
        }
        "mouthRollLower" => p.roll_lower = 1.0,
        "mouthRollUpper" => p.roll_upper = 1.0,
        "mouthShrugLower" => p.chin_raise = 1.0,
        "mouthShrugUpper" => p.upper_raise = [0.012, 0.012],
        "mouthPress" => p.press[s] = 1.0,
        "mouthLowerDown" => p.lower_drop[s] = 0.05,
        "mouthUpperUp" => p.upper_raise[s] = 0.07,
        "browDown" => {
            p.brow_inner[s] = -0.1;
            p.brow_mid[s] = -0.05;
            p.brow_outer[s] = -0.015;
            p.brow_knit[s] = 0.05;
            p.upper_lid[s] = 0.15;
            p.crease_glabella = 0.5;
        }
        "browInnerUp" => {
            let sides: &[usize] = if name == "browInnerUp" {
                &[LEFT, RIGHT]
            } else {
                &[s]
            };
            for &k in sides {
                p.brow_inner[k] = 0.12;
                p.brow_mid[k] = 0.04;
                p.crease_forehead += 0.5;
            }
        }
        "browOuterUp" => {
            p.brow_outer[s] = 0.12;
            p.brow_mid[s] = 0.06;
        }
        "cheekPuff" => p.cheek_puff = 1.0,
        "cheekSquint" => {
            p.cheek_raise[s] = 1.0;
            p.lower_lid[s] = 0.35;
        }
        "noseSneer" => {
            p.nose_sneer[s] = 1.0;
            p.crease_nose = 0.5;
            p.upper_raise[s] = 0.015;
            p.brow_inner[s] = -0.015;
        }
        "tongueOut" => p.tongue = 1.0,
        _ => {}
    }
    p
}

/// A rig controller: its name and its column of blendshape gains.
#[derive(Debug, Clone, PartialEq)]
pub struct RigController {
    pub name: String,
    /// (blendshape index, gain)
    pub drives: Vec<(usize, f32)>,
}

/// A built rig, ready to evaluate.
#[derive(Debug, Clone)]
pub struct Rig {
    pub name: String,
    pub rest: Mesh,
    /// Indexed like [`SHAPE_NAMES`].
    pub targets: Vec<MorphTarget>,
    /// The 68 iBUG landmark vertices: the sculpt's, the character file's, or found from the
    /// blendshapes (`auto_landmarks`); `Err(why)` where none could be found (the rig can be
    /// posed, not tracked: `generate` refuses it before writing).
    pub landmarks: Result<[u32; 68], String>,
    pub controllers: Vec<RigController>,
    /// An imported avatar's head joint: a performance's head rotation turns what hangs on
    /// it, and the rest (neck, shoulders) stays; `None`: the whole head turns about the
    /// built-ins' neck pivot (`camera::head_pose_matrix`).
    pub head_bone: Option<crate::mesh::HeadBone>,
    /// The SVD of the controllers' gain matrix, made on first use by
    /// [`Rig::controllers_from_weights`] (which runs once per rendered frame).
    pub gain_svd: OnceLock<SVD<f64, Dyn, Dyn>>,
}

/// A posed mesh, ready to render ([`Rig::posed`]).
#[derive(Debug, Clone)]
pub struct Posed {
    pub positions: Vec<[f32; 3]>,
    /// The file's normals, morphed and turned; `None`: compute them from `positions`.
    pub normals: Option<Vec<[f32; 3]>>,
    /// The model matrix: the head rotation where no head bone applied it to `positions`.
    pub model: nalgebra::Matrix4<f32>,
}

/// `jawOpen` → `jaw_open`: an ARKit name as a controller name (lowercase identifier).
fn snake_case(name: &str) -> String {
    let mut out = String::new();
    for c in name.chars() {
        if c.is_ascii_uppercase() {
            out.push('_');
        }
        out.push(c.to_ascii_lowercase());
    }
    out
}

impl Rig {
    /// Sculpts every blendshape of the procedural head described by `spec`.
    pub fn procedural(spec: &CharacterSpec) -> Self {
        let rest = face::build(spec, &FacePose::default());
        let targets = SHAPE_NAMES
            .iter()
            .map(|name| {
                let posed = face::build(spec, &shape_pose(name));
                debug_assert_eq!(posed.mesh.positions.len(), rest.mesh.positions.len());
                let mut target = MorphTarget::default();
                for (i, (a, b)) in rest
                    .mesh
                    .positions
                    .iter()
                    .zip(&posed.mesh.positions)
                    .enumerate()
                {
                    let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
                    if d.iter().any(|v| v.abs() > 1e-6) {
                        target.vertices.push(i as u32);
                        target.deltas.push(d);
                    }
                }
                target
            })
            .collect();
        Self::from_parts(spec, rest.mesh, targets, Some(rest.landmarks))
    }

    /// A rig from a head's parts (an imported glTF head, say) and the character file's
    /// controllers; a file that declares none gets one per blendshape the head has, named
    /// in snake case (`jawOpen` → `jaw_open`) and driving it with gain 1. Landmarks not given
    /// are found from the blendshapes (`auto_landmarks::find`).
    pub fn from_parts(
        spec: &CharacterSpec,
        rest: Mesh,
        targets: Vec<MorphTarget>,
        landmarks: Option<[u32; 68]>,
    ) -> Self {
        let landmarks = match landmarks {
            Some(given) => Ok(given),
            None => crate::auto_landmarks::find(&rest, &targets),
        };
        let controllers = if spec.controllers.is_empty() {
            Self::shape_controllers(&targets)
        } else {
            Self::procedural_controllers(spec)
        };
        Self {
            name: spec.name.clone(),
            rest,
            targets,
            landmarks,
            controllers,
            head_bone: None,
            gain_svd: OnceLock::new(),
        }
    }

    /// The 68 landmark vertices, or why this rig cannot be tracked without them.
    pub fn landmark_vertices(&self) -> Result<&[u32; 68], String> {
        self.landmarks.as_ref().map_err(|why| {
            format!(
                "character `{}` has no landmark vertices: {why}; its landmark tracks and the learned methods (nrt, rt) need its 68 iBUG points: give them as `landmark_vertices` in its [gltf] section (`stimuli-gen pose` renders it without them)",
                self.name
            )
        })
    }

    /// One controller per blendshape that moves a vertex, driving it alone.
    fn shape_controllers(targets: &[MorphTarget]) -> Vec<RigController> {
        targets
            .iter()
            .enumerate()
            .filter(|(_, t)| !t.vertices.is_empty())
            .map(|(i, _)| RigController {
                name: snake_case(SHAPE_NAMES[i]),
                drives: vec![(i, 1.0)],
            })
            .collect()
    }

    /// The controllers a character file declares, resolved to blendshape indices.
    pub fn procedural_controllers(spec: &CharacterSpec) -> Vec<RigController> {
        spec.controllers
            .iter()
            .map(|c| RigController {
                name: c.name.clone(),
                drives: c
                    .drives
                    .iter()
                    .filter_map(|(shape, gain)| shape_index(shape).map(|i| (i, *gain)))
                    .collect(),
            })
            .collect()
    }

    /// Vertex positions for blendshape weights indexed like [`SHAPE_NAMES`].
    /// The posed mesh's normals from the file's normals and its targets' normal deltas,
    /// `normalize(n + Σ weight_i · Δn_i)` (glTF 2.0 §3.7.2.2, as for positions); `None` where
    /// the head has no normals of its own (then they come from the posed positions).
    pub fn morphed_normals(&self, weights: &[f32]) -> Option<Vec<[f32; 3]>> {
        if self.rest.normals.len() != self.rest.positions.len() {
            return None;
        }
        let mut normals = self.rest.normals.clone();
        for (target, &w) in self.targets.iter().zip(weights) {
            if w == 0.0 || target.normal_deltas.len() != target.vertices.len() {
                continue;
            }
            for (&v, d) in target.vertices.iter().zip(&target.normal_deltas) {
                let n = &mut normals[v as usize];
                for k in 0..3 {
                    n[k] += w * d[k];
                }
            }
        }
        for n in &mut normals {
            let length = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            if length > f32::EPSILON {
                *n = n.map(|x| x / length);
            }
        }
        Some(normals)
    }

    /// The mesh posed by blendshape weights and a head rotation (yaw, pitch, roll in
    /// radians): positions, the file's normals where it has them, and the model matrix to
    /// render them with. With a head bone each vertex turns by its weight on it,
    /// `p' = (1 − h)·p + h·M·p` with `M` the rotation about the joint (linear blend skinning
    /// with the head and a still body); without one the model matrix turns the whole head.
    pub fn posed(&self, weights: &[f32], head: [f32; 3]) -> Posed {
        let mut positions = self.evaluate(weights);
        let mut normals = self.morphed_normals(weights);
        let turn = crate::camera::head_pose_matrix(head[0], head[1], head[2]);
        let Some(bone) = self
            .head_bone
            .as_ref()
            .filter(|b| b.weights.len() == positions.len())
        else {
            return Posed {
                positions,
                normals,
                model: turn,
            };
        };
        // head_pose_matrix turns about the built-ins' neck; the same rotation about the joint.
        let rotation = turn.fixed_view::<3, 3>(0, 0).into_owned();
        let pivot = nalgebra::Vector3::from(bone.pivot);
        for (p, h) in positions.iter_mut().zip(&bone.weights) {
            let v = nalgebra::Vector3::from(*p);
            let turned = pivot + rotation * (v - pivot);
            *p = (v + (turned - v) * *h).into();
        }
        if let Some(normals) = normals.as_mut() {
            for (n, h) in normals.iter_mut().zip(&bone.weights) {
                let v = nalgebra::Vector3::from(*n);
                let turned = v + (rotation * v - v) * *h;
                *n = turned.try_normalize(1e-12).unwrap_or(turned).into();
            }
        }
        Posed {
            positions,
            normals,
            model: nalgebra::Matrix4::identity(),
        }
    }

    pub fn evaluate(&self, weights: &[f32]) -> Vec<[f32; 3]> {
        let mut positions = self.rest.positions.clone();
        for (target, &w) in self.targets.iter().zip(weights) {
            if w == 0.0 {
                continue;
            }
            for (&v, d) in target.vertices.iter().zip(&target.deltas) {
                let p = &mut positions[v as usize];
                p[0] += w * d[0];
                p[1] += w * d[1];
                p[2] += w * d[2];
            }
        }
        positions
    }

    /// Blendshape weights (indexed like [`SHAPE_NAMES`]) for controller values, clamped to 0–1.
    pub fn weights_from_controllers(&self, values: &[f32]) -> Vec<f32> {
        let mut weights = vec![0.0f32; SHAPE_NAMES.len()];
        for (controller, &v) in self.controllers.iter().zip(values) {
            for &(shape, gain) in &controller.drives {
                weights[shape] += gain * v;
            }
        }
        weights.iter_mut().for_each(|w| *w = w.clamp(0.0, 1.0));
        weights
    }

    /// The controller values whose blendshapes come closest (least squares) to `weights`,
    /// clamped to the controllers' `[0, 1]` range: what an animator's rig shows for a pose
    /// that was set directly on the blendshapes.
    pub fn controllers_from_weights(&self, weights: &[f32]) -> Vec<f32> {
        let n = self.controllers.len();
        let svd = self.gain_svd.get_or_init(|| {
            DMatrix::from_fn(SHAPE_NAMES.len(), n, |row, col| {
                self.controllers[col]
                    .drives
                    .iter()
                    .filter(|(s, _)| *s == row)
                    .map(|(_, g)| *g)
                    .sum::<f32>() as f64
            })
            .svd(true, true)
        });
        let mut wanted: Vec<f64> = (0..SHAPE_NAMES.len())
            .map(|i| weights.get(i).copied().unwrap_or(0.0) as f64)
            .collect();
        // The bilateral browInnerUp is the sum of its two halves, which is what per-side
        // controllers drive: ask for the halves instead.
        if let (Some(both), Some(left), Some(right)) = (
            shape_index("browInnerUp"),
            shape_index("browInnerUpLeft"),
            shape_index("browInnerUpRight"),
        ) && !self
            .controllers
            .iter()
            .any(|c| c.drives.iter().any(|(s, _)| *s == both))
        {
            wanted[left] += wanted[both];
            wanted[right] += wanted[both];
            wanted[both] = 0.0;
        }
        let target = DVector::from_vec(wanted);
        match svd.solve(&target, 1e-9) {
            Ok(x) => x.iter().map(|v| (*v as f32).clamp(0.0, 1.0)).collect(),
            Err(_) => vec![0.0; n],
        }
    }
}

/// ARKit weights (52) as rig blendshape weights (54): the rig-only halves stay zero.
pub fn from_arkit(weights: &arkit::Weights) -> Vec<f32> {
    let mut out = weights.to_vec();
    out.extend([0.0, 0.0]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::character;

    /// A head whose character file declares no controllers gets one per blendshape it has,
    /// named in snake case and driving that shape alone.
    #[test]
    fn a_rig_without_declared_controllers_has_one_per_shape_present() {
        let mut spec = character::built_in("juno").unwrap().spec;
        let juno = Rig::procedural(&spec);
        spec.controllers.clear();
        let mut targets = juno.targets.clone();
        let tongue = shape_index("tongueOut").unwrap();
        targets[tongue].vertices.clear();
        targets[tongue].deltas.clear();
        let rig = Rig::from_parts(&spec, juno.rest.clone(), targets, None);
        assert_eq!(rig.controllers.len(), SHAPE_NAMES.len() - 1);
        let jaw = rig
            .controllers
            .iter()
            .find(|c| c.name == "jaw_open")
            .unwrap();
        assert_eq!(jaw.drives, [(shape_index("jawOpen").unwrap(), 1.0)]);
        assert!(rig.controllers.iter().all(|c| c.name != "tongue_out"));
        assert!(rig.controllers.iter().any(|c| c.name == "eye_blink_left"));
        // Not given, the landmarks are found from the blendshapes.
        assert!(rig.landmarks.is_ok());
    }

    #[test]
    fn every_blendshape_moves_the_mesh() {
        let spec = character::built_in("mira").unwrap().spec;
        let rig = Rig::procedural(&spec);
        for (name, target) in SHAPE_NAMES.iter().zip(&rig.targets) {
            assert!(!target.vertices.is_empty(), "{name} moves nothing");
        }
    }

    #[test]
    fn left_shapes_move_the_characters_left_side() {
        let spec = character::built_in("mira").unwrap().spec;
        let rig = Rig::procedural(&spec);
        for name in [
            "eyeBlinkLeft",
            "mouthSmileLeft",
            "browOuterUpLeft",
            "noseSneerLeft",
        ] {
            let target = &rig.targets[shape_index(name).unwrap()];
            let (mut left, mut right) = (0.0f32, 0.0f32);
            for (v, d) in target.vertices.iter().zip(&target.deltas) {
                let size = d.iter().map(|x| x * x).sum::<f32>().sqrt();
                if rig.rest.positions[*v as usize][0] > 0.0 {
                    left += size;
                } else {
                    right += size;
                }
            }
            assert!(left > 3.0 * right, "{name}: left {left} right {right}");
        }
    }

    #[test]
    fn a_bilateral_inner_brow_raise_reaches_the_per_side_controllers() {
        let rig = Rig::procedural(&character::built_in("mira").unwrap().spec);
        let mut weights = vec![0.0; SHAPE_NAMES.len()];
        weights[shape_index("browInnerUp").unwrap()] = 0.8;
        let values = rig.controllers_from_weights(&weights);
        let at = |name: &str| values[rig.controllers.iter().position(|c| c.name == name).unwrap()];
        assert!((at("brow_inner_up_l") - 0.8).abs() < 1e-4);
        assert!((at("brow_inner_up_r") - 0.8).abs() < 1e-4);
    }

    #[test]
    fn controllers_round_trip_through_weights() {
        let spec = character::built_in("rafe").unwrap().spec;
        let rig = Rig::procedural(&spec);
        let values: Vec<f32> = (0..rig.controllers.len())
            .map(|i| (i % 5) as f32 * 0.1)
            .collect();
        let weights = rig.weights_from_controllers(&values);
        let back = rig.weights_from_controllers(&rig.controllers_from_weights(&weights));
        for (a, b) in weights.iter().zip(&back) {
            assert!((a - b).abs() < 1e-4, "{a} vs {b}");
        }
    }
}
