//! The parametric head: a pure function from a character's proportions and a [`FacePose`] to
//! a triangle mesh with vertex colours and 68 landmark vertices.
//!
//! Every pose produces the same topology, so a blendshape is simply
//! `build(spec, pose_of_shape) - build(spec, rest)`: each sculpted shape is defined by the
//! feature motion it causes (brow ends up, lid edge down, lip corners out, …), evaluated on the
//! character's own proportions. Coordinates: +y up, +z toward the camera, +x the character's
//! left (image right); the head centre is the origin.

use crate::character::{CharacterSpec, HairStyle, Rgb};
use crate::mesh::Mesh;

/// Index of the character's left side in per-side pose fields.
pub const LEFT: usize = 0;
/// Index of the character's right side.
pub const RIGHT: usize = 1;
/// +1 for the left side (+x), −1 for the right.
pub fn side_sign(side: usize) -> f32 {
    if side == LEFT { 1.0 } else { -1.0 }
}

/// Continuous feature positions; all zero is the rest face. Per-side fields are `[left, right]`.
/// Distances are head units, angles radians, openings fractions of the full motion.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FacePose {
    pub brow_inner: [f32; 2],
    pub brow_mid: [f32; 2],
    pub brow_outer: [f32; 2],
    /// Inner brow end toward the nose.
    pub brow_knit: [f32; 2],
    /// Upper lid: +1 closed, negative opens wider.
    pub upper_lid: [f32; 2],
    /// Lower lid: +1 raised to the eye's middle.
    pub lower_lid: [f32; 2],
    /// Eye rotation toward +x, and up.
    pub eye_yaw: [f32; 2],
    pub eye_pitch: [f32; 2],
    pub cheek_raise: [f32; 2],
    pub cheek_puff: f32,
    pub nose_sneer: [f32; 2],
    pub crease_forehead: f32,
    pub crease_glabella: f32,
    pub crease_nose: f32,
    pub crease_nasolabial: [f32; 2],
    /// Lip corner outward, and up.
    pub corner_dx: [f32; 2],
    pub corner_dy: [f32; 2],
    /// Upper lip raised on each side; lower lip lowered on each side.
    pub upper_raise: [f32; 2],
    pub lower_drop: [f32; 2],
    pub press: [f32; 2],
    pub roll_upper: f32,
    pub roll_lower: f32,
    pub pucker: f32,
    pub funnel: f32,
    /// Lips together against an open jaw.
    pub close: f32,
    pub jaw_open: f32,
    pub jaw_forward: f32,
    /// Jaw toward +x.
    pub jaw_side: f32,
    /// Mouth toward +x.
    pub mouth_side: f32,
    pub chin_raise: f32,
    pub tongue: f32,
}

/// The head for one pose, with its 68 iBUG landmarks as vertex indices.
#[derive(Debug, Clone, PartialEq)]
pub struct FaceGeometry {
    pub mesh: Mesh,
    pub landmarks: [u32; 68],
}

/// sRGB (0–1) to linear.
pub fn linear(c: Rgb) -> [f32; 3] {
    c.map(|v| {
        if v <= 0.04045 {
            v / 12.92
        } else {
            ((v + 0.055) / 1.055).powf(2.4)
        }
    })
}

fn mix(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

fn scale(a: [f32; 3], s: f32) -> [f32; 3] {
    a.map(|v| v * s)
}

fn rgba(c: [f32; 3], specular: f32) -> [f32; 4] {
    [c[0], c[1], c[2], specular]
}

fn smoothstep(edge0: f32, edge1: f32, x: f32) -> f32 {
    let t = ((x - edge0) / (edge1 - edge0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

fn add(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

impl Mesh {
    pub(crate) fn vertex(&mut self, p: [f32; 3], c: [f32; 4]) -> u32 {
        self.positions.push(p);
        self.colors.push(c);
        (self.positions.len() - 1) as u32
    }

    /// A rows × cols grid of vertices from `f(row, col)`, triangulated; `wrap` closes the columns.
    fn grid(
        &mut self,
        rows: usize,
        cols: usize,
        wrap: bool,
        mut f: impl FnMut(usize, usize) -> ([f32; 3], [f32; 4]),
    ) -> u32 {
        let base = self.positions.len() as u32;
        for r in 0..rows {
            for c in 0..cols {
                let (p, col) = f(r, c);
                self.vertex(p, col);
            }
        }
        let at = |r: usize, c: usize| base + (r * cols + c % cols) as u32;
        let col_steps = if wrap { cols } else { cols - 1 };
        for r in 0..rows - 1 {
            for c in 0..col_steps {
                let (a, b, d, e) = (at(r, c), at(r, c + 1), at(r + 1, c), at(r + 1, c + 1));
                self.indices.extend_from_slice(&[a, d, b, b, d, e]);
            }
        }
        base
    }
}

/// The head's outer surface: a super-ellipsoid whose width tapers toward the jaw.
#[derive(Debug, Clone, Copy)]
struct Skull {
    a: f32,
    b: f32,
    c: f32,
    jaw: f32,
    chin: f32,
}

const PX: f32 = 2.6;
const PY: f32 = 2.2;

impl Skull {
    fn new(spec: &CharacterSpec) -> Self {
        Self {
            a: spec.head.width / 2.0,
            b: spec.head.height / 2.0,
            c: spec.head.depth / 2.0,
            jaw: spec.head.jaw_width,
            chin: spec.head.chin,
        }
    }

    fn half_width(&self, y: f32) -> f32 {
        let s = (-y / self.b).clamp(0.0, 1.0);
        self.a * (1.0 - (1.0 - self.jaw) * s.powf(1.3))
    }

    fn half_depth(&self, y: f32) -> f32 {
        let s = (-y / self.b).clamp(0.0, 1.0);
        self.c * (1.0 + self.chin * (-((s - 0.8) / 0.15).powi(2)).exp())
    }

    /// The point of the surface for a unit-sphere direction.
    fn point(&self, d: [f32; 3]) -> [f32; 3] {
        let y = self.b * d[1].signum() * d[1].abs().powf(2.0 / PY);
        let x = self.half_width(y) * d[0].signum() * d[0].abs().powf(2.0 / PX);
        [x, y, self.half_depth(y) * d[2]]
    }

    /// z of the front surface at (x, y).
    fn front_z(&self, x: f32, y: f32) -> f32 {
        let u = (x / self.half_width(y)).abs().powf(PX) + (y / self.b).abs().powf(PY);
        self.half_depth(y) * (1.0 - u).max(0.0).sqrt()
    }

    fn front(&self, x: f32, y: f32, lift: f32) -> [f32; 3] {
        [x, y, self.front_z(x, y) + lift]
    }
}

/// Where the features sit, in head units, derived once from the spec.
#[derive(Debug, Clone, Copy)]
struct Layout {
    skull: Skull,
    eye_x: f32,
    eye_y: f32,
    eye_r: f32,
    mouth_y: f32,
    mouth_hw: f32,
    nose_y: f32,
}

impl Layout {
    fn new(spec: &CharacterSpec) -> Self {
        Self {
            skull: Skull::new(spec),
            eye_x: spec.eyes.spacing / 2.0,
            eye_y: spec.eyes.height,
            eye_r: spec.eyes.size,
            mouth_y: spec.mouth.height,
            mouth_hw: spec.mouth.width / 2.0,
            nose_y: spec.nose.height,
        }
    }

    fn eye_centre(&self, side: usize) -> [f32; 3] {
        let x = side_sign(side) * self.eye_x;
        let z = self.skull.front_z(x, self.eye_y) - 0.45 * self.eye_r;
        [x, self.eye_y, z]
    }
}

/// Builds the head for `pose`.
pub fn build(spec: &CharacterSpec, pose: &FacePose) -> FaceGeometry {
    let layout = Layout::new(spec);
    let mut mesh = Mesh::default();
    let mut marks = [0u32; 68];

    let head_start = head(&mut mesh, spec, &layout, pose);
    let head_end = mesh.positions.len();
    neck(&mut mesh, spec, &layout);
    ears(&mut mesh, spec, &layout);
    for side in [LEFT, RIGHT] {
        eye(&mut mesh, spec, &layout, pose, side, &mut marks);
        brow(&mut mesh, spec, &layout, pose, side, &mut marks);
    }
    nose(&mut mesh, spec, &layout, pose, &mut marks);
    mouth(&mut mesh, spec, &layout, pose, &mut marks);
    creases(&mut mesh, spec, &layout, pose);
    hair(&mut mesh, spec, &layout);

    // Jaw contour 0–16: head vertices nearest to points along the rest jaw line, from the
    // subject's right (image left) under the chin to the left.
    // Landmark vertices are chosen on the rest surface, so every pose has the same ones.
    let rest_skull = layout.skull;
    let rest_head: Vec<[f32; 3]> = (0..HEAD_ROWS * HEAD_COLS)
        .map(|i| rest_skull.point(head_dir(i / HEAD_COLS, i % HEAD_COLS)))
        .collect();
    debug_assert_eq!(rest_head.len(), head_end - head_start as usize);
    for (k, mark) in marks.iter_mut().take(17).enumerate() {
        let t = k as f32 / 16.0;
        let angle = std::f32::consts::PI * t;
        let y_top = layout.eye_y - 0.02;
        let y_chin = -rest_skull.b * 0.97;
        let y = y_top + (y_chin - y_top) * angle.sin();
        let x = -angle.cos() * rest_skull.half_width(y) * 0.97;
        let target = rest_skull.front(x, y, 0.0);
        *mark = nearest(&rest_head, target) + head_start;
    }
    FaceGeometry {
        mesh,
        landmarks: marks,
    }
}

fn nearest(points: &[[f32; 3]], target: [f32; 3]) -> u32 {
    let mut best = (f32::INFINITY, 0usize);
    for (i, p) in points.iter().enumerate() {
        let d =
            (p[0] - target[0]).powi(2) + (p[1] - target[1]).powi(2) + (p[2] - target[2]).powi(2);
        if d < best.0 {
            best = (d, i);
        }
    }
    best.1 as u32
}

fn sphere_dir(theta: f32, phi: f32) -> [f32; 3] {
    // theta from +y, phi around y with 0 at +z and +pi/2 at +x.
    [
        theta.sin() * phi.sin(),
        theta.cos(),
        theta.sin() * phi.cos(),
    ]
}

const HEAD_ROWS: usize = 72;
const HEAD_COLS: usize = 96;

fn head_dir(r: usize, c: usize) -> [f32; 3] {
    let theta = std::f32::consts::PI * r as f32 / (HEAD_ROWS - 1) as f32;
    let phi = std::f32::consts::TAU * c as f32 / HEAD_COLS as f32;
    sphere_dir(theta, phi)
}

fn head(mesh: &mut Mesh, spec: &CharacterSpec, l: &Layout, pose: &FacePose) -> u32 {
    let skin = linear(spec.head.skin);
    let blush = mix(skin, linear([0.95, 0.45, 0.45]), 0.5);
    let s = &l.skull;
    let x = &spec.expressiveness;
    mesh.grid(HEAD_ROWS, HEAD_COLS, true, |r, c| {
        let mut p = s.point(head_dir(r, c));
        let front = smoothstep(-0.1 * s.c, 0.4 * s.c, p[2]);
        // Cheeks: rest fullness, raise (AU6) and puff.
        let mut colour = skin;
        for side in [LEFT, RIGHT] {
            let sx = side_sign(side);
            let (cx, cy) = (sx * (l.eye_x + 0.02), l.eye_y - 0.2);
            let g = (-((p[0] - cx).powi(2) + (p[1] - cy).powi(2)) / (2.0 * 0.09f32.powi(2))).exp()
                * front;
            p[2] += 0.05 * spec.head.cheeks * g;
            let raise = pose.cheek_raise[side] * x.cheeks;
            p = add(
                p,
                [sx * 0.01 * raise * g, 0.04 * raise * g, 0.025 * raise * g],
            );
            colour = mix(colour, blush, spec.head.blush * g);
            let (px, py) = (sx * (l.mouth_hw + 0.06), l.mouth_y + 0.03);
            let g2 = (-((p[0] - px).powi(2) + (p[1] - py).powi(2)) / (2.0 * 0.1f32.powi(2))).exp()
                * front;
            p = add(
                p,
                [
                    sx * 0.05 * pose.cheek_puff * g2,
                    0.0,
                    0.05 * pose.cheek_puff * g2,
                ],
            );
        }
        // Jaw: everything below the mouth line on the front opens with it.
        let wj = smoothstep(l.mouth_y + 0.03, l.mouth_y - 0.1, p[1])
            * smoothstep(-0.3 * s.c, 0.2 * s.c, p[2]);
        let jaw = pose.jaw_open * x.jaw;
        let dy = (-0.2 * jaw + 0.02 * pose.chin_raise) * wj;
        // Skin slides along the face as the jaw drops, so it never stands in front of the
        // open mouth.
        if dy != 0.0 {
            let slide = smoothstep(0.2 * s.c, 0.6 * s.c, p[2]);
            let dz = s.front_z(p[0], p[1] + dy) - s.front_z(p[0], p[1]);
            p[2] += dz.clamp(-0.12, 0.0) * slide;
        }
        p = add(
            p,
            [
                0.05 * pose.jaw_side * wj,
                dy,
                (-0.03 * jaw + 0.05 * pose.jaw_forward + 0.01 * pose.chin_raise) * wj,
            ],
        );
        (p, rgba(colour, 0.12))
    })
}

fn neck(mesh: &mut Mesh, spec: &CharacterSpec, l: &Layout) {
    let skin = scale(linear(spec.head.skin), 0.85);
    let r = spec.head.width * 0.21;
    let top = -l.skull.b * 0.45;
    mesh.grid(6, 32, true, |row, c| {
        let phi = std::f32::consts::TAU * c as f32 / 32.0;
        let y = top - 2.2 * row as f32 / 5.0;
        let z = -0.1 * l.skull.c + r * phi.cos();
        ([r * phi.sin(), y, z], rgba(skin, 0.05))
    });
}

fn ellipsoid(
    mesh: &mut Mesh,
    centre: [f32; 3],
    radii: [f32; 3],
    rows: usize,
    cols: usize,
    mut colour: impl FnMut([f32; 3]) -> [f32; 4],
) -> u32 {
    mesh.grid(rows, cols, true, |r, c| {
        let theta = std::f32::consts::PI * r as f32 / (rows - 1) as f32;
        let phi = std::f32::consts::TAU * c as f32 / cols as f32;
        let d = sphere_dir(theta, phi);
        let p = [
            centre[0] + radii[0] * d[0],
            centre[1] + radii[1] * d[1],
            centre[2] + radii[2] * d[2],
        ];
        (p, colour(d))
    })
}

fn ears(mesh: &mut Mesh, spec: &CharacterSpec, l: &Layout) {
    let skin = scale(linear(spec.head.skin), 0.92);
    for side in [LEFT, RIGHT] {
        let y = l.eye_y - 0.08;
        let x = side_sign(side) * l.skull.half_width(y) * 0.97;
        ellipsoid(mesh, [x, y, -0.08], [0.05, 0.13, 0.09], 10, 16, |_| {
            rgba(skin, 0.1)
        });
    }
}

/// The eye: eyeball with iris and pupil rings (pole along the gaze), and two lid shells.
fn eye(
    mesh: &mut Mesh,
    spec: &CharacterSpec,
    l: &Layout,
    pose: &FacePose,
    side: usize,
    marks: &mut [u32; 68],
) {
    let centre = l.eye_centre(side);
    let r = l.eye_r;
    let x = &spec.expressiveness;
    let sclera = linear([0.96, 0.95, 0.93]);
    let iris = linear(spec.eyes.iris);
    let pupil = [0.01, 0.01, 0.012];
    let iris_a = spec.eyes.iris_degrees.to_radians();
    let pupil_a = iris_a * 0.45;
    // Rings (angle from the gaze pole, colour); repeated angles give hard colour edges.
    let mut rings: Vec<(f32, [f32; 3])> = vec![
        (0.0, pupil),
        (pupil_a, pupil),
        (pupil_a, iris),
        (iris_a * 0.75, mix(iris, [1.0, 1.0, 1.0], 0.1)),
        (iris_a, scale(iris, 0.55)),
        (iris_a, sclera),
    ];
    for k in 1..=12 {
        let a = iris_a + (std::f32::consts::PI - iris_a) * k as f32 / 12.0;
        rings.push((a, scale(sclera, 1.0 - 0.25 * (k as f32 / 12.0))));
    }
    let (yaw, pitch) = (pose.eye_yaw[side], pose.eye_pitch[side]);
    let (sy, cy, sp, cp) = (yaw.sin(), yaw.cos(), pitch.sin(), pitch.cos());
    let cols = 40;
    mesh.grid(rings.len(), cols, true, |ri, c| {
        let (a, colour) = rings[ri];
        let beta = std::f32::consts::TAU * c as f32 / cols as f32;
        // Local direction with the pole on +z, then pitch (about x) and yaw (about y).
        let d = [a.sin() * beta.cos(), a.sin() * beta.sin(), a.cos()];
        let d = [d[0], d[1] * cp + d[2] * sp, -d[1] * sp + d[2] * cp];
        let d = [d[0] * cy + d[2] * sy, d[1], -d[0] * sy + d[2] * cy];
        (add(centre, scale(d, r)), rgba(colour, 0.9))
    });

    // Lids: shells around the eyeball; the edge angle psi is measured from straight up toward
    // the camera. Both lids converge at the eye corners (chi = ±90°).
    let lid_skin = mix(linear(spec.head.skin), [0.6, 0.35, 0.35], 0.08);
    let liner = [0.03, 0.02, 0.02];
    let upper_rest = spec.eyes.upper_lid_degrees.to_radians();
    let lower_rest = 122f32.to_radians();
    let upper_edge =
        upper_rest + pose.upper_lid[side] * x.lids * (118f32.to_radians() - upper_rest);
    let lower_edge = lower_rest - pose.lower_lid[side] * x.lids * 28f32.to_radians();
    let chi_max = 88f32.to_radians();
    let cols = 21;
    let chi = |c: usize| -chi_max + 2.0 * chi_max * c as f32 / (cols - 1) as f32;
    let lid_point = |radius: f32, chi: f32, psi: f32| {
        let d = [chi.sin(), chi.cos() * psi.cos(), chi.cos() * psi.sin()];
        add(centre, scale(d, radius * r))
    };
    let rows = 9;
    let upper = mesh.grid(rows, cols, false, |ri, c| {
        let t = ri as f32 / (rows - 1) as f32;
        let psi = -1.1 + t * (upper_edge + 1.1);
        // Lashes: a heavier liner along the edge.
        let liner_rows = if spec.eyes.lashes { 3 } else { 2 };
        let colour = if ri >= rows - liner_rows {
            liner
        } else {
            lid_skin
        };
        (lid_point(1.18, chi(c), psi), rgba(colour, 0.15))
    });
    let lower = mesh.grid(rows, cols, false, |ri, c| {
        let t = ri as f32 / (rows - 1) as f32;
        let psi = 4.4 + t * (lower_edge - 4.4);
        let colour = if ri == rows - 1 {
            scale(lid_skin, 0.88)
        } else {
            lid_skin
        };
        (lid_point(1.14, chi(c), psi), rgba(colour, 0.15))
    });
    // Landmarks: 36–41 (right eye) and 42–47 (left eye), clockwise from the outer corner
    // for the right eye (iBUG order).
    let edge_u = |c: usize| upper + ((rows - 1) * cols + c) as u32;
    let edge_l = |c: usize| lower + ((rows - 1) * cols + c) as u32;
    let (inner_c, outer_c) = if side == LEFT {
        (2, cols - 3)
    } else {
        (cols - 3, 2)
    };
    let third = |from: usize, to: usize, k: f32| {
        (from as f32 + (to as f32 - from as f32) * k).round() as usize
    };
    let (base, outer_first) = if side == RIGHT {
        (36, true)
    } else {
        (42, false)
    };
    let (first, last) = if outer_first {
        (outer_c, inner_c)
    } else {
        (inner_c, outer_c)
    };
    marks[base] = edge_u(first);
    marks[base + 1] = edge_u(third(first, last, 1.0 / 3.0));
    marks[base + 2] = edge_u(third(first, last, 2.0 / 3.0));
    marks[base + 3] = edge_u(last);
    marks[base + 4] = edge_l(third(first, last, 2.0 / 3.0));
    marks[base + 5] = edge_l(third(first, last, 1.0 / 3.0));
}

/// A tube along a polyline with elliptical cross-sections (`ry` in the face plane, `rz` depth).
fn tube(
    mesh: &mut Mesh,
    centres: &[[f32; 3]],
    radii: &[(f32, f32)],
    colour: [f32; 4],
    ring: usize,
) -> u32 {
    mesh.grid(centres.len(), ring, true, |i, k| {
        let a = std::f32::consts::TAU * k as f32 / ring as f32;
        let (ry, rz) = radii[i];
        let c = centres[i];
        ([c[0], c[1] + ry * a.sin(), c[2] + rz * a.cos()], colour)
    })
}

fn brow(
    mesh: &mut Mesh,
    spec: &CharacterSpec,
    l: &Layout,
    pose: &FacePose,
    side: usize,
    marks: &mut [u32; 68],
) {
    let b = &spec.brows;
    let gain = spec.expressiveness.brows;
    let sx = side_sign(side);
    let n = 11;
    let inner_x = l.eye_x - b.length * 0.42;
    let mut centres = Vec::new();
    let mut radii = Vec::new();
    for i in 0..n {
        let t = i as f32 / (n - 1) as f32;
        let x = sx * (inner_x + t * b.length - (1.0 - t).powi(2) * pose.brow_knit[side] * gain);
        let lift = gain
            * (pose.brow_inner[side] * (1.0 - t).powi(2)
                + pose.brow_mid[side] * 2.0 * t * (1.0 - t)
                + pose.brow_outer[side] * t * t);
        let y =
            l.eye_y + b.height + b.arch * (std::f32::consts::PI * t).sin() - 0.03 * t * t + lift;
        let ry = b.thickness * (1.0 - 0.45 * t) / 2.0;
        let rz = ry * 0.6;
        centres.push(l.skull.front(x, y, rz * 0.6));
        radii.push((ry, rz));
    }
    let ring = 8;
    let base = tube(mesh, &centres, &radii, rgba(linear(b.color), 0.08), ring);
    // Top of the brow (ring index 2 = a = pi/2 → +y) at five points, outer → inner for the
    // subject's right brow (17–21), inner → outer for the left (22–26).
    let top = |i: usize| base + (i * ring + 2) as u32;
    for k in 0..5 {
        let i = (k as f32 * (n - 1) as f32 / 4.0).round() as usize;
        if side == RIGHT {
            marks[17 + k] = top(n - 1 - i);
        } else {
            marks[22 + k] = top(i);
        }
    }
}

fn nose(mesh: &mut Mesh, spec: &CharacterSpec, l: &Layout, pose: &FacePose, marks: &mut [u32; 68]) {
    let n = &spec.nose;
    let skin = scale(linear(spec.head.skin), 1.02);
    let gain = spec.expressiveness.nose;
    let sneer = (pose.nose_sneer[LEFT] + pose.nose_sneer[RIGHT]) * 0.5 * gain;
    let y = l.nose_y + 0.015 * sneer;
    let surface = l.skull.front_z(0.0, y);
    let centre = [0.0, y, surface - 0.25 * n.tip];
    let tip = ellipsoid(
        mesh,
        centre,
        [n.width * 0.42, n.length * 0.5, n.tip * 1.25],
        16,
        24,
        |_| rgba(skin, 0.2),
    );
    // The bridge: a long flat ellipsoid from between the eyes to the tip.
    let bridge_y = (l.eye_y + y) * 0.5 + 0.02;
    let bridge = ellipsoid(
        mesh,
        [0.0, bridge_y, l.skull.front_z(0.0, bridge_y) - 0.02],
        [n.width * 0.22, (l.eye_y - y) * 0.55 + 0.03, 0.05],
        12,
        16,
        |_| rgba(skin, 0.15),
    );
    let mut alae = [0u32; 2];
    for side in [LEFT, RIGHT] {
        let s = pose.nose_sneer[side] * gain;
        let sx = side_sign(side);
        let ay = l.nose_y - n.length * 0.25 + 0.045 * s;
        let ax = sx * (n.width * 0.45 + 0.025 * s);
        let az = l.skull.front_z(ax, ay) - 0.01 + 0.4 * n.tip;
        alae[side] = ellipsoid(
            mesh,
            [ax, ay, az],
            [n.width * 0.2, n.length * 0.18, n.tip * 0.6],
            10,
            14,
            |_| rgba(scale(skin, 0.97), 0.15),
        );
    }
    // Landmarks 27–30 along the bridge to the tip, 31–35 along the base.
    let front_of = |start: u32, _rows: usize, cols: usize, row: usize| start + (row * cols) as u32;
    marks[27] = front_of(bridge, 12, 16, 2);
    marks[28] = front_of(bridge, 12, 16, 4);
    marks[29] = front_of(bridge, 12, 16, 7);
    marks[30] = front_of(tip, 16, 24, 8);
    // Alae: column 6 of 14 is +x, 10 is −x (phi = 2π c/14 from +z toward +x).
    let ala_row = 8;
    marks[31] = alae[RIGHT] + (ala_row * 14 + 10) as u32;
    marks[35] = alae[LEFT] + (ala_row * 14 + 4) as u32;
    marks[33] = front_of(tip, 16, 24, 12);
    marks[32] = tip + (11 * 24 + 20) as u32;
    marks[34] = tip + (11 * 24 + 4) as u32;
}

/// Lip contours for a pose: for u in [-1, 1] (right corner to left corner), the x, the
/// upper and lower inner contour heights, the lip thicknesses and the depth offset.
struct Lips {
    x: Vec<f32>,
    upper_inner: Vec<f32>,
    lower_inner: Vec<f32>,
    upper_thick: Vec<f32>,
    lower_thick: Vec<f32>,
    forward: f32,
}

fn lips(spec: &CharacterSpec, l: &Layout, pose: &FacePose, us: &[f32]) -> Lips {
    let m = &spec.mouth;
    let g = spec.expressiveness.mouth;
    let jaw = pose.jaw_open * spec.expressiveness.jaw;
    let pucker = pose.pucker * g;
    let funnel = pose.funnel * g;
    let mut out = Lips {
        x: vec![],
        upper_inner: vec![],
        lower_inner: vec![],
        upper_thick: vec![],
        lower_thick: vec![],
        forward: 0.06 * pucker + 0.03 * funnel,
    };
    let narrow = 1.0 - 0.38 * pucker - 0.25 * funnel;
    for &u in us {
        let side = if u >= 0.0 { LEFT } else { RIGHT };
        let a = u.abs();
        let wl = smoothstep(-0.7, 0.7, u);
        let per_side = |v: [f32; 2]| v[LEFT] * wl + v[RIGHT] * (1.0 - wl);
        let hw = (l.mouth_hw + g * pose.corner_dx[side] - 0.03 * jaw) * narrow;
        out.x
            .push(pose.mouth_side * 0.05 * g + 0.02 * pose.jaw_side * (1.0 - a) + u * hw);
        let corner = g * pose.corner_dy[side] - 0.025 * jaw;
        let base = l.mouth_y + corner * a.powf(2.2);
        let env = (1.0 - a * a).max(0.0).powf(0.6);
        let rest_gap = 0.002;
        let up = rest_gap + g * per_side(pose.upper_raise) + 0.012 * jaw + 0.02 * funnel
            - 0.012 * spec.expressiveness.jaw * pose.close;
        let down = rest_gap + 0.2 * jaw + g * per_side(pose.lower_drop) + 0.025 * funnel
            - 0.02 * pose.chin_raise
            - 0.195 * spec.expressiveness.jaw * pose.close;
        out.upper_inner.push(base + up * env);
        out.lower_inner.push(base - down * env);
        let profile = 0.3 + 0.7 * (1.0 - a * a);
        let press = g * per_side(pose.press);
        out.upper_thick.push(
            m.upper_lip * profile * (1.0 - 0.5 * press - 0.6 * g * pose.roll_upper + 0.4 * pucker),
        );
        out.lower_thick.push(
            m.lower_lip * profile * (1.0 - 0.5 * press - 0.6 * g * pose.roll_lower + 0.4 * pucker),
        );
    }
    out
}

fn mouth(
    mesh: &mut Mesh,
    spec: &CharacterSpec,
    l: &Layout,
    pose: &FacePose,
    marks: &mut [u32; 68],
) {
    // Columns cluster at the corners, where the shape changes fastest.
    let n = 33;
    let us: Vec<f32> = (0..n)
        .map(|i| -(std::f32::consts::PI * i as f32 / (n - 1) as f32).cos())
        .collect();
    let lip = lips(spec, l, pose, &us);
    let lip_colour = rgba(linear(spec.mouth.color), 0.35);
    let z_at = |x: f32, y: f32| l.skull.front_z(x, y) + lip.forward;

    // The mouth's inside: rows from the upper inner contour to the lower one, coloured upper
    // teeth, dark cavity, lower teeth.
    let teeth = [0.82, 0.8, 0.74];
    let cavity = [0.09, 0.015, 0.02];
    let rows: [(f32, [f32; 3]); 8] = [
        (0.0, teeth),
        (0.22, teeth),
        (0.22, cavity),
        (0.5, scale(cavity, 1.4)),
        (0.86, cavity),
        (0.86, scale(teeth, 0.85)),
        (1.0, scale(teeth, 0.85)),
        (1.0, scale(teeth, 0.85)),
    ];
    mesh.grid(rows.len(), n, false, |r, c| {
        let (v, colour) = rows[r];
        let y = lip.upper_inner[c] + (lip.lower_inner[c] - lip.upper_inner[c]) * v;
        let x = lip.x[c];
        (
            // In front of the skin, behind the lips' front.
            [
                x,
                y,
                z_at(x, y) + 0.006 - 0.004 * (std::f32::consts::PI * v).sin(),
            ],
            rgba(colour, 0.3),
        )
    });
    // Tongue: grows out over the lower lip with tongueOut.
    let t = pose.tongue.max(0.0);
    let ty = lip.lower_inner[n / 2];
    ellipsoid(
        mesh,
        [lip.x[n / 2], ty - 0.01, z_at(0.0, ty) - 0.03 + 0.07 * t],
        [0.08 * t + 1e-4, 0.03 * t + 1e-4, 0.06 * t + 1e-4],
        8,
        12,
        |_| rgba(linear([0.8, 0.35, 0.4]), 0.3),
    );

    let ring = 10;
    let mut upper_c = vec![];
    let mut upper_r = vec![];
    let mut lower_c = vec![];
    let mut lower_r = vec![];
    for c in 0..n {
        let (tu, tl) = (lip.upper_thick[c], lip.lower_thick[c]);
        let yu = lip.upper_inner[c] + tu / 2.0;
        let yl = lip.lower_inner[c] - tl / 2.0;
        let x = lip.x[c];
        upper_c.push([x, yu, z_at(x, yu) + tu * 0.3]);
        upper_r.push((tu / 2.0, tu * 0.55));
        lower_c.push([x, yl, z_at(x, yl) + tl * 0.3]);
        lower_r.push((tl / 2.0, tl * 0.55));
    }
    let upper = tube(mesh, &upper_c, &upper_r, lip_colour, ring);
    let lower = tube(mesh, &lower_c, &lower_r, scale4(lip_colour, 1.08), ring);
    // Ring index k: angle 2πk/10; k=0 faces the camera, 2–3 ≈ up, 7–8 ≈ down.
    let top_of = |tube: u32, c: usize| tube + (c * ring + 5 / 2) as u32;
    let bottom_of = |tube: u32, c: usize| tube + (c * ring + 15 / 2) as u32;
    let col = |k: f32| ((k + 1.0) / 2.0 * (n - 1) as f32).round() as usize;
    // 48 right corner … 54 left corner along the top; 55–59 back along the bottom.
    marks[48] = upper + (col(-1.0) * ring) as u32;
    marks[54] = upper + (col(1.0) * ring) as u32;
    for (k, u) in [-0.66f32, -0.33, 0.0, 0.33, 0.66].iter().enumerate() {
        marks[49 + k] = top_of(upper, col(*u));
    }
    for (k, u) in [0.66f32, 0.33, 0.0, -0.33, -0.66].iter().enumerate() {
        marks[55 + k] = bottom_of(lower, col(*u));
    }
    // Inner lips: 60 right inner corner, 61–63 upper inner, 64 left inner corner, 65–67 lower.
    marks[60] = bottom_of(upper, col(-0.9));
    marks[64] = bottom_of(upper, col(0.9));
    for (k, u) in [-0.5f32, 0.0, 0.5].iter().enumerate() {
        marks[61 + k] = bottom_of(upper, col(*u));
    }
    for (k, u) in [0.5f32, 0.0, -0.5].iter().enumerate() {
        marks[65 + k] = top_of(lower, col(*u));
    }
}

fn scale4(c: [f32; 4], s: f32) -> [f32; 4] {
    [c[0] * s, c[1] * s, c[2] * s, c[3]]
}

/// A line on the face that widens from nothing as `amount` grows (a wrinkle).
fn crease(mesh: &mut Mesh, l: &Layout, points: &[(f32, f32)], amount: f32, colour: [f32; 4]) {
    let half = 0.006 * amount.clamp(0.0, 1.5);
    let n = points.len();
    mesh.grid(2, n, false, |r, i| {
        let (x, y) = points[i];
        let (px, py) = if i + 1 < n { points[i + 1] } else { points[i] };
        let (qx, qy) = if i > 0 { points[i - 1] } else { points[i] };
        let (dx, dy) = (px - qx, py - qy);
        let len = (dx * dx + dy * dy).sqrt().max(1e-6);
        // Taper to points at both ends.
        let taper = (std::f32::consts::PI * i as f32 / (n - 1) as f32)
            .sin()
            .max(0.15);
        let offset = if r == 0 { half } else { -half } * taper;
        let (nx, ny) = (-dy / len * offset, dx / len * offset);
        (l.skull.front(x + nx, y + ny, 0.004), colour)
    });
}

fn creases(mesh: &mut Mesh, spec: &CharacterSpec, l: &Layout, pose: &FacePose) {
    let colour = rgba(scale(linear(spec.head.skin), 0.55), 0.05);
    let brow_y = l.eye_y + spec.brows.height;
    let arc = |y: f32, w: f32| -> Vec<(f32, f32)> {
        (0..9)
            .map(|i| {
                let t = i as f32 / 8.0 * 2.0 - 1.0;
                (t * w, y + 0.02 * (1.0 - t * t))
            })
            .collect()
    };
    for (k, y) in [0.09f32, 0.15].iter().enumerate() {
        crease(
            mesh,
            l,
            &arc(brow_y + y, 0.14 - 0.03 * k as f32),
            pose.crease_forehead * spec.expressiveness.brows,
            colour,
        );
    }
    for sx in [-1.0f32, 1.0] {
        let x0 = sx * 0.035;
        let pts: Vec<(f32, f32)> = (0..5)
            .map(|i| (x0, brow_y - 0.04 + 0.02 * i as f32))
            .collect();
        crease(
            mesh,
            l,
            &pts,
            pose.crease_glabella * spec.expressiveness.brows,
            colour,
        );
    }
    let nose_top = (l.eye_y + l.nose_y) * 0.5;
    for k in 0..2 {
        let y = nose_top - 0.03 * k as f32;
        let pts: Vec<(f32, f32)> = (0..5).map(|i| (-0.05 + 0.025 * i as f32, y)).collect();
        let mut lifted = Mesh::default();
        crease(
            &mut lifted,
            l,
            &pts,
            pose.crease_nose * spec.expressiveness.nose,
            colour,
        );
        // The nose bridge stands proud of the skull: lift the wrinkle onto it.
        let base = mesh.positions.len() as u32;
        for p in &mut lifted.positions {
            p[2] += 0.05;
        }
        mesh.positions.extend(lifted.positions);
        mesh.colors.extend(lifted.colors);
        mesh.indices.extend(lifted.indices.iter().map(|i| i + base));
    }
    // Nasolabial folds: from beside the nose to outside the (current) mouth corner.
    let lip = lips(spec, l, pose, &[-1.0, 1.0]);
    for side in [LEFT, RIGHT] {
        let sx = side_sign(side);
        let top = (
            sx * (spec.nose.width * 0.62),
            l.nose_y - spec.nose.length * 0.15,
        );
        let corner_x = lip.x[if side == LEFT { 1 } else { 0 }] + sx * 0.03;
        let corner_y = lip.upper_inner[if side == LEFT { 1 } else { 0 }] - 0.01;
        let pts: Vec<(f32, f32)> = (0..7)
            .map(|i| {
                let t = i as f32 / 6.0;
                let bow = sx * 0.025 * (std::f32::consts::PI * t).sin();
                (
                    top.0 + (corner_x - top.0) * t + bow,
                    top.1 + (corner_y - top.1) * t,
                )
            })
            .collect();
        crease(
            mesh,
            l,
            &pts,
            pose.crease_nasolabial[side] * spec.expressiveness.cheeks,
            colour,
        );
    }
}

fn hair(mesh: &mut Mesh, spec: &CharacterSpec, l: &Layout) {
    let colour = linear(spec.hair.color);
    let s = l.skull;
    let shell = |d: [f32; 3], lift: f32| {
        let p = s.point(d);
        [
            p[0] * (1.0 + lift),
            p[1] * (1.0 + lift) + 0.01,
            p[2] * (1.0 + lift),
        ]
    };
    // (front, side, back) hairline angles from the crown, and how far the hair falls below.
    let (front, side, back, fall) = match spec.hair.style {
        HairStyle::None => return,
        HairStyle::Crew => (0.72, 1.25, 1.75, 0.0),
        HairStyle::Quiff => (0.62, 1.2, 1.8, 0.0),
        HairStyle::Bob => (0.9, 1.9, 2.2, 0.0),
        HairStyle::Long => (0.85, 1.8, 2.1, 0.9),
        HairStyle::Bun => (0.7, 1.45, 1.9, 0.0),
    };
    let rows = 24;
    let cols = 72;
    mesh.grid(rows, cols, true, |r, c| {
        let phi = std::f32::consts::TAU * c as f32 / cols as f32;
        let cf = phi.cos();
        let limit = if cf >= 0.0 {
            side + (front - side) * cf.powi(2)
        } else {
            side + (back - side) * cf.powi(2)
        };
        let t = r as f32 / (rows - 1) as f32;
        // Rows past 80 % fall straight down (long hair), except over the face.
        let (theta, drop) = if t <= 0.8 {
            (limit * t / 0.8, 0.0)
        } else {
            let over_face = smoothstep(-0.2, 0.2, cf);
            (limit, (t - 0.8) / 0.2 * fall * (1.0 - over_face))
        };
        let mut p = shell(sphere_dir(theta, phi), 0.06 + 0.03 * (1.0 - t));
        p[1] -= drop;
        let shade = 0.85 + 0.15 * ((phi * 9.0).sin() * 0.5 + 0.5);
        (p, rgba(scale(colour, shade), 0.3))
    });
    match spec.hair.style {
        HairStyle::Quiff => {
            ellipsoid(
                mesh,
                [0.05, s.b * 0.88, s.c * 0.35],
                [s.a * 0.55, 0.12, 0.2],
                10,
                16,
                |_| rgba(colour, 0.3),
            );
        }
        HairStyle::Bun => {
            ellipsoid(
                mesh,
                [0.0, s.b * 0.95, -s.c * 0.45],
                [0.2, 0.18, 0.2],
                12,
                18,
                |_| rgba(scale(colour, 0.9), 0.3),
            );
        }
        HairStyle::Bob | HairStyle::Long | HairStyle::Crew | HairStyle::None => {}
    }
}

#[cfg(test)]
mod tests;
