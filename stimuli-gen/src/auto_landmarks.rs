//! The 68 iBUG landmarks of a rig found from what its blendshapes move, so an imported head
//! needs no hand-typed vertex ids. Pure: a rest mesh and its morph targets in, 68 vertex ids
//! out.
//!
//! The method (documented in ARCHITECTURE.md), with the face looking along +z, +y up and the
//! subject's left at +x (glTF's and ARKit's convention):
//!
//! - eyes 36–47: the upper lid's margin is, across the eye, the vertex `eyeBlink*` moves
//!   most; the corners are where that movement fades out, 37/38 (43/44) lie at a third and
//!   two thirds between them, and the lower lid points 40/41 (46/47) are the rest vertices
//!   nearest to where the blink closes the margin;
//! - brows 17–26: across what `browDown*` and `browOuterUp*` move (each normalised to its
//!   largest movement), above the upper lids, at five points the vertex moved most;
//! - nose 27–35: the bridge and tip are the front-most vertices of the midline between the
//!   eyes and the mouth; the alae are the lower outer points of what `noseSneer*` moves near
//!   the midline and above the upper lip, and the base runs between them under the tip;
//! - mouth 48–67: the corners are what `mouthSmile*` moves most; the inner contour is where
//!   `mouthRollUpper` and `mouthRollLower` meet (the bottom of the one, the top of the
//!   other), and the outer contour is the extent, above and below that line, of what
//!   `mouthPucker` pushes forward — at the columns the iBUG layout uses;
//! - jaw 0–16: the arc of the built-in heads — from beside the eyes down to the chin
//!   (the lowest midline vertex `jawOpen` moves) — at 0.97 of the face's half-width, the
//!   face being every vertex a blendshape moves.
//!
//! Every region is taken at a fraction of its blendshape's largest movement, so a shape's
//! small drag on the skin around it does not count. The test on the built-in heads, whose
//! landmark vertices are known, bounds the error (mean within 5 % of the outer-eye-corner
//! distance).

use crate::arkit::shape_index;
use crate::mesh::{Mesh, MorphTarget};

/// Finds the 68 landmark vertices of a rig, or names the blendshapes it lacks for them.
pub fn find(rest: &Mesh, targets: &[MorphTarget]) -> Result<[u32; 68], String> {
    let face = Face::new(rest, targets)?;
    let mut marks = [0u32; 68];
    let eyes = [face.eye(Side::Right), face.eye(Side::Left)];
    for (side, eye) in eyes.iter().enumerate() {
        marks[36 + 6 * side..42 + 6 * side].copy_from_slice(eye);
    }
    let eye_y = eyes
        .iter()
        .flat_map(|e| [e[0], e[3]])
        .map(|v| face.p(v)[1])
        .sum::<f32>()
        / 4.0;
    let outer = [face.p(eyes[0][0]), face.p(eyes[1][3])];
    let iod = (outer[1][0] - outer[0][0]).abs().max(f32::EPSILON);
    // The brows are above the upper lids.
    let lids = eyes
        .iter()
        .flat_map(|e| [e[1], e[2]])
        .map(|v| face.p(v)[1])
        .fold(f32::NEG_INFINITY, f32::max);
    let above = lids + 0.1 * iod;
    marks[17..22].copy_from_slice(&face.brow(Side::Right, above));
    marks[22..27].copy_from_slice(&face.brow(Side::Left, above));
    let mouth = face.mouth();
    marks[48..68].copy_from_slice(&mouth);
    let mouth_top = face.p(mouth[51 - 48])[1];
    marks[27..36].copy_from_slice(&face.nose(eye_y, mouth_top, iod));
    let corner_z = (outer[0][2] + outer[1][2]) / 2.0;
    marks[0..17].copy_from_slice(&face.jaw(eye_y, iod, corner_z));
    Ok(marks)
}

#[derive(Clone, Copy, PartialEq)]
enum Side {
    Right,
    Left,
}

impl Side {
    fn shape(self, base: &str) -> String {
        match self {
            Side::Right => format!("{base}Right"),
            Side::Left => format!("{base}Left"),
        }
    }
}

/// A rest mesh and, per blendshape, how far each vertex it moves goes.
struct Face<'a> {
    rest: &'a Mesh,
    targets: &'a [MorphTarget],
    /// Every vertex any blendshape moves: the face.
    moved: Vec<u32>,
}

/// The blendshapes the method reads.
const NEEDED: [&str; 14] = [
    "eyeBlinkLeft",
    "eyeBlinkRight",
    "browDownLeft",
    "browDownRight",
    "browOuterUpLeft",
    "browOuterUpRight",
    "noseSneerLeft",
    "noseSneerRight",
    "mouthSmileLeft",
    "mouthSmileRight",
    "mouthRollUpper",
    "mouthRollLower",
    "mouthPucker",
    "jawOpen",
];

impl<'a> Face<'a> {
    fn new(rest: &'a Mesh, targets: &'a [MorphTarget]) -> Result<Self, String> {
        let missing: Vec<&str> = NEEDED
            .iter()
            .copied()
            .filter(|name| {
                // A shape that moves no vertex (one that only turns normals) is missing too.
                shape_index(name)
                    .and_then(|i| targets.get(i))
                    .is_none_or(|t| t.deltas.iter().all(|d| d.iter().all(|x| *x == 0.0)))
            })
            .collect();
        if !missing.is_empty() {
            return Err(format!(
                "the automatic landmarks need the blendshapes {}, which the head lacks",
                missing.join(", ")
            ));
        }
        let mut moved: Vec<u32> = targets
            .iter()
            .flat_map(|t| t.vertices.iter().copied())
            .collect();
        moved.sort_unstable();
        moved.dedup();
        Ok(Face {
            rest,
            targets,
            moved,
        })
    }

    fn p(&self, v: u32) -> [f32; 3] {
        self.rest.positions[v as usize]
    }

    /// The vertices `shape` moves by at least `fraction` of its largest movement, with how
    /// far each goes.
    fn region(&self, shape: &str, fraction: f32) -> Vec<(u32, f32)> {
        let Some(target) = shape_index(shape).and_then(|i| self.targets.get(i)) else {
            return vec![];
        };
        let length = |d: &[f32; 3]| (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let largest = target.deltas.iter().map(length).fold(0.0f32, f32::max);
        target
            .vertices
            .iter()
            .zip(&target.deltas)
            .map(|(v, d)| (*v, length(d)))
            .filter(|(_, m)| *m >= fraction * largest && *m > 0.0)
            .collect()
    }

    fn delta(&self, shape: &str, v: u32) -> [f32; 3] {
        shape_index(shape)
            .and_then(|i| self.targets.get(i))
            .and_then(|t| {
                let k = t.vertices.binary_search(&v).ok()?;
                Some(t.deltas[k])
            })
            .unwrap_or([0.0; 3])
    }

    /// Among `candidates`, the one whose x is within `half` of `x` and that is best by
    /// `better` (a key to maximise); else the one nearest in x.
    fn pick(&self, candidates: &[u32], x: f32, half: f32, key: impl Fn([f32; 3]) -> f32) -> u32 {
        candidates
            .iter()
            .copied()
            .filter(|v| (self.p(*v)[0] - x).abs() <= half)
            .max_by(|a, b| key(self.p(*a)).total_cmp(&key(self.p(*b))))
            .or_else(|| {
                candidates.iter().copied().min_by(|a, b| {
                    (self.p(*a)[0] - x)
                        .abs()
                        .total_cmp(&(self.p(*b)[0] - x).abs())
                })
            })
            .unwrap_or(0)
    }

    /// The rest vertex nearest `point` in the frontal (x, y) plane among `candidates`, ties
    /// to the front-most.
    fn nearest(&self, candidates: &[u32], point: [f32; 3]) -> u32 {
        candidates
            .iter()
            .copied()
            .min_by(|a, b| {
                let d = |v: u32| {
                    let p = self.p(v);
                    (p[0] - point[0]).powi(2)
                        + (p[1] - point[1]).powi(2)
                        + 0.1 * (p[2] - point[2]).powi(2)
                };
                d(*a).total_cmp(&d(*b))
            })
            .unwrap_or(0)
    }

    /// 36–41 for the subject's right eye (outer corner, upper lid ×2, inner corner, lower
    /// lid ×2), 42–47 for the left (inner corner first), clockwise in the image.
    fn eye(&self, side: Side) -> [u32; 6] {
        let shape = side.shape("eyeBlink");
        let region = self.region(&shape, 0.05);
        let lo = region
            .iter()
            .map(|(v, _)| self.p(*v)[0])
            .fold(f32::INFINITY, f32::min);
        let hi = region
            .iter()
            .map(|(v, _)| self.p(*v)[0])
            .fold(f32::NEG_INFINITY, f32::max);
        // The margin: per x-bin the vertex the blink moves most.
        let bins = 24;
        let width = (hi - lo) / bins as f32;
        let margin: Vec<(u32, f32)> = (0..bins)
            .filter_map(|b| {
                let (a, z) = (lo + b as f32 * width, lo + (b + 1) as f32 * width);
                region
                    .iter()
                    .filter(|(v, _)| (a..=z).contains(&self.p(*v)[0]))
                    .max_by(|x, y| x.1.total_cmp(&y.1))
                    .copied()
            })
            .collect();
        let top = margin.iter().map(|m| m.1).fold(0.0f32, f32::max);
        // The corners: the first and last bins where the margin still moves a quarter of
        // the most.
        let moving: Vec<&(u32, f32)> = margin.iter().filter(|m| m.1 >= 0.25 * top).collect();
        let (first, last) = match (moving.first(), moving.last()) {
            (Some(a), Some(b)) => (a.0, b.0),
            _ => (0, 0),
        };
        let (x0, x1) = (self.p(first)[0], self.p(last)[0]);
        let margin_ids: Vec<u32> = margin.iter().map(|m| m.0).collect();
        let at = |t: f32| self.pick(&margin_ids, x0 + (x1 - x0) * t, width, |p| p[1]);
        let (u1, u2) = (at(1.0 / 3.0), at(2.0 / 3.0));
        // The lower lid: where the closed margin lands, on what the blink leaves still.
        let still: Vec<u32> = self
            .moved
            .iter()
            .copied()
            .filter(|v| {
                let p = self.p(*v);
                p[0] >= lo && p[0] <= hi && {
                    let d = self.delta(&shape, *v);
                    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() < 0.25 * top
                }
            })
            .collect();
        let closed = |v: u32| {
            let (p, d) = (self.p(v), self.delta(&shape, v));
            [p[0] + d[0], p[1] + d[1], p[2] + d[2]]
        };
        let (l1, l2) = (
            self.nearest(&still, closed(u1)),
            self.nearest(&still, closed(u2)),
        );
        // Image order: x increasing from the outer corner for the right eye (−x side) and
        // from the inner corner for the left.
        [first, u1, u2, last, l2, l1]
    }

    /// 17–21 (the subject's right brow, outer to inner) or 22–26 (left, inner to outer): the
    /// top of what the brow lowering moves, at five points across it, left to right.
    fn brow(&self, side: Side, above: f32) -> [u32; 5] {
        // Lowering moves the inner brow most and raising the outer brow: together, the brow,
        // which is where each moves the skin most (a painted brow included).
        let lowering = self.region(&side.shape("browDown"), 0.5);
        let raising = self.region(&side.shape("browOuterUp"), 0.5);
        let scale = |r: &[(u32, f32)]| r.iter().map(|x| x.1).fold(f32::EPSILON, f32::max);
        let (a, b) = (scale(&lowering), scale(&raising));
        let mut moved: Vec<(u32, f32)> = lowering
            .iter()
            .map(|(v, m)| (*v, m / a))
            .chain(raising.iter().map(|(v, m)| (*v, m / b)))
            .collect();
        moved.sort_by(|x, y| x.0.cmp(&y.0).then(y.1.total_cmp(&x.1)));
        moved.dedup_by_key(|x| x.0);
        moved.retain(|(v, _)| self.p(*v)[1] > above);
        let xs = moved.iter().map(|(v, _)| self.p(*v)[0]);
        let lo = xs.clone().fold(f32::INFINITY, f32::min);
        let hi = xs.fold(f32::NEG_INFINITY, f32::max);
        let step = (hi - lo) / 4.0;
        std::array::from_fn(|k| {
            let x = lo + step * k as f32;
            let off = |v: u32| (self.p(v)[0] - x).abs();
            moved
                .iter()
                .filter(|(v, _)| off(*v) <= step / 2.0)
                .max_by(|p, q| p.1.total_cmp(&q.1))
                .or_else(|| moved.iter().min_by(|p, q| off(p.0).total_cmp(&off(q.0))))
                .map_or(0, |r| r.0)
        })
    }

    /// 27–30 down the bridge to the tip, 31–35 along the base from the subject's right.
    fn nose(&self, eye_y: f32, mouth_top: f32, iod: f32) -> [u32; 9] {
        let midline: Vec<u32> = self
            .moved
            .iter()
            .copied()
            .filter(|v| self.p(*v)[0].abs() < 0.04 * iod)
            .collect();
        let front_at = |y: f32, band: f32| {
            midline
                .iter()
                .copied()
                .filter(|v| (self.p(*v)[1] - y).abs() < band)
                .max_by(|a, b| self.p(*a)[2].total_cmp(&self.p(*b)[2]))
                .unwrap_or_else(|| self.nearest(&midline, [0.0, y, 0.0]))
        };
        let tip = midline
            .iter()
            .copied()
            .filter(|v| {
                let y = self.p(*v)[1];
                y < eye_y && y > mouth_top
            })
            .max_by(|a, b| self.p(*a)[2].total_cmp(&self.p(*b)[2]))
            .unwrap_or(0);
        let tip_y = self.p(tip)[1];
        let band = 0.02 * iod;
        // The nasion a little above the eyes' line, then thirds of the way to the tip.
        let nasion_y = eye_y + 0.08 * (eye_y - tip_y);
        let bridge = |t: f32| front_at(nasion_y + (tip_y - nasion_y) * t, band);
        let ala = |side: Side| {
            let region: Vec<u32> = self
                .region(&side.shape("noseSneer"), 0.3)
                .iter()
                .map(|r| r.0)
                .filter(|v| {
                    let p = self.p(*v);
                    let y = p[1];
                    y < tip_y + 0.5 * (eye_y - tip_y)
                        && y > mouth_top + 0.25 * (tip_y - mouth_top)
                        && p[0].abs() < 0.2 * iod
                })
                .collect();
            let sign = if side == Side::Left { 1.0 } else { -1.0 };
            // The ala's lower outer edge.
            let key = |v: u32| sign * self.p(v)[0] - self.p(v)[1];
            region
                .iter()
                .copied()
                .max_by(|a, b| key(*a).total_cmp(&key(*b)))
                .unwrap_or(tip)
        };
        let (right, left) = (ala(Side::Right), ala(Side::Left));
        let base_y = (self.p(right)[1] + self.p(left)[1]) / 2.0;
        let base = front_at(base_y, band);
        let between = |a: u32, b: u32| {
            let (p, q) = (self.p(a), self.p(b));
            let mid = [
                (p[0] + q[0]) / 2.0,
                (p[1] + q[1]) / 2.0,
                (p[2] + q[2]) / 2.0,
            ];
            self.moved
                .iter()
                .copied()
                .filter(|v| {
                    let r = self.p(*v);
                    (r[0] - mid[0]).abs() < band && (r[1] - mid[1]).abs() < band
                })
                .max_by(|a, b| self.p(*a)[2].total_cmp(&self.p(*b)[2]))
                .unwrap_or(base)
        };
        [
            bridge(0.0),
            bridge(1.0 / 3.0),
            bridge(2.0 / 3.0),
            tip,
            right,
            between(right, base),
            base,
            between(base, left),
            left,
        ]
    }

    /// 48–67: corners, the outer contour (upper 49–53 left to right, lower 55–59 right to
    /// left in the image), the inner contour (60, 61–63, 64, 65–67).
    fn mouth(&self) -> [u32; 20] {
        let corner = |side: Side| {
            self.region(&side.shape("mouthSmile"), 0.0)
                .iter()
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .map_or(0, |r| r.0)
        };
        let (right, left) = (corner(Side::Right), corner(Side::Left));
        let (x0, x1) = (self.p(right)[0], self.p(left)[0]);
        let mid = (x0 + x1) / 2.0;
        let half = (x1 - x0) / 2.0;
        let lip = |shapes: [&str; 2]| -> Vec<u32> {
            let mut all: Vec<u32> = shapes
                .iter()
                .flat_map(|s| self.region(s, 0.4))
                .map(|r| r.0)
                .collect();
            all.sort_unstable();
            all.dedup();
            all
        };
        // Rolling a lip in moves its red part: the roll shapes outline the lips.
        let upper = lip(["mouthRollUpper", "mouthRollUpper"]);
        let lower = lip(["mouthRollLower", "mouthRollLower"]);
        let band = 0.06 * half;
        let at = |region: &[u32], u: f32, top: bool| {
            self.pick(
                region,
                mid + u * half,
                band,
                |p| if top { p[1] } else { -p[1] },
            )
        };
        let mut m = [0u32; 20];
        m[0] = right;
        m[6] = left;
        // The outer contour: what puckering pushes forward most (the red of the lips), above
        // and below the lip line.
        let lip_line = self.p(at(&upper, 0.0, false))[1];
        let pucker = lip(["mouthPucker", "mouthPucker"]);
        let (above, below): (Vec<u32>, Vec<u32>) =
            pucker.iter().partition(|v| self.p(**v)[1] >= lip_line);
        for (k, u) in [-0.66f32, -0.33, 0.0, 0.33, 0.66].iter().enumerate() {
            m[1 + k] = at(&above, *u, true);
        }
        for (k, u) in [0.66f32, 0.33, 0.0, -0.33, -0.66].iter().enumerate() {
            m[7 + k] = at(&below, *u, false);
        }
        m[12] = at(&upper, -0.9, false);
        m[16] = at(&upper, 0.9, false);
        for (k, u) in [-0.5f32, 0.0, 0.5].iter().enumerate() {
            m[13 + k] = at(&upper, *u, false);
        }
        for (k, u) in [0.5f32, 0.0, -0.5].iter().enumerate() {
            m[17 + k] = at(&lower, *u, true);
        }
        m
    }

    /// 0–16: the jaw arc from beside the subject's right eye, under the chin, to the left.
    fn jaw(&self, eye_y: f32, iod: f32, corner_z: f32) -> [u32; 17] {
        // The chin: the front-most of the lowest midline vertices the jaw moves.
        let midline: Vec<u32> = self
            .region("jawOpen", 0.5)
            .iter()
            .map(|r| r.0)
            .filter(|v| self.p(*v)[0].abs() < 0.05 * iod)
            .collect();
        let lowest = midline
            .iter()
            .map(|v| self.p(*v)[1])
            .fold(f32::INFINITY, f32::min);
        let chin = midline
            .iter()
            .copied()
            .filter(|v| self.p(*v)[1] < lowest + 0.05 * iod)
            .max_by(|a, b| self.p(*a)[2].total_cmp(&self.p(*b)[2]))
            .unwrap_or(0);
        let y_top = eye_y - 0.02 * iod;
        let y_chin = self.p(chin)[1];
        let band = 0.03 * iod;
        // The face: what the blendshapes move, less what lies far behind the eyes' outer
        // corners (an avatar's ears, which its jaw drags along, sit about 0.8 of the
        // inter-ocular distance behind them; the face's edge at most about half of it).
        let face: Vec<u32> = self
            .moved
            .iter()
            .copied()
            .filter(|v| self.p(*v)[2] > corner_z - 0.55 * iod)
            .collect();
        // The face's half-width at height y: its widest vertices there.
        let half_width = |y: f32| {
            face.iter()
                .map(|v| self.p(*v))
                .filter(|p| (p[1] - y).abs() < band)
                .map(|p| p[0].abs())
                .fold(0.0f32, f32::max)
        };
        std::array::from_fn(|k| {
            if k == 8 {
                return chin;
            }
            let angle = std::f32::consts::PI * k as f32 / 16.0;
            let y = y_top + (y_chin - y_top) * angle.sin();
            let x = -angle.cos() * half_width(y) * 0.97;
            let front = face
                .iter()
                .copied()
                .filter(|v| {
                    let p = self.p(*v);
                    (p[1] - y).abs() < band && (p[0] - x).abs() < band
                })
                .map(|v| self.p(v)[2])
                .fold(f32::NEG_INFINITY, f32::max);
            let z = if front.is_finite() { front } else { 0.0 };
            self.nearest(&face, [x, y, z])
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::character;
    use crate::rig::Rig;

    /// On every built-in head, whose landmark vertices the procedural sculpt knows, the
    /// automatic points lie on average within 5 % of the outer-eye-corner distance of the
    /// known ones (in the frontal plane, as a landmark is seen).
    #[test]
    fn automatic_landmarks_match_the_built_in_heads() {
        let mut failures = vec![];
        for name in ["mira", "juno", "rafe", "milo", "performer"] {
            let rig = Rig::procedural(&character::built_in(name).unwrap().spec);
            let known = rig.landmarks.unwrap();
            let found = find(&rig.rest, &rig.targets).unwrap();
            let p = |v: u32| rig.rest.positions[v as usize];
            let iod = (p(known[45])[0] - p(known[36])[0]).abs();
            let errors: Vec<f32> = known
                .iter()
                .zip(&found)
                .map(|(a, b)| {
                    let (a, b) = (p(*a), p(*b));
                    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt() / iod
                })
                .collect();
            let mean = errors.iter().sum::<f32>() / 68.0;
            let worst: Vec<(usize, f32)> = {
                let mut e: Vec<(usize, f32)> = errors.iter().copied().enumerate().collect();
                e.sort_by(|a, b| b.1.total_cmp(&a.1));
                e.truncate(6);
                e
            };
            let region = |r: std::ops::Range<usize>| {
                let n = r.len() as f32;
                errors[r].iter().sum::<f32>() / n
            };
            eprintln!(
                "{name}: mean {mean:.3}; jaw {:.3} brows {:.3} nose {:.3} eyes {:.3} mouth {:.3}; worst {worst:?}",
                region(0..17),
                region(17..27),
                region(27..36),
                region(36..48),
                region(48..68)
            );
            if mean >= 0.05 {
                failures.push(format!(
                    "{name}: mean {mean:.3} of the IOD; worst {worst:?}"
                ));
            }
        }
        assert!(failures.is_empty(), "{failures:?}");
    }

    #[test]
    fn a_head_without_the_shapes_is_told_which_it_lacks() {
        let mut rig = Rig::procedural(&character::built_in("juno").unwrap().spec);
        rig.targets[shape_index("noseSneerLeft").unwrap()] = MorphTarget::default();
        let error = find(&rig.rest, &rig.targets).unwrap_err();
        assert!(
            error.contains("need the blendshapes noseSneerLeft"),
            "{error}"
        );
    }
}
