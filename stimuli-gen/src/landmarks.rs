//! The 68 iBUG landmarks of a posed head, projected with the render camera, the 49-point
//! subset, and the geometric features the NRT retrieval compares (face-domain note §3.5).

use nalgebra::{Matrix4, Vector4};

use crate::camera::Camera;

/// 49-point (IntraFace) layout as indices into the 68 (face-domain note §3.4).
pub const FROM_68_TO_49: [usize; 49] = {
    let mut out = [0usize; 49];
    let mut i = 0;
    while i < 43 {
        out[i] = 17 + i;
        i += 1;
    }
    out[43] = 61;
    out[44] = 62;
    out[45] = 63;
    out[46] = 65;
    out[47] = 66;
    out[48] = 67;
    out
};

/// Pixel positions (x right, y down) of the 68 landmark vertices.
pub fn project(
    positions: &[[f32; 3]],
    landmark_vertices: &[u32; 68],
    model: &Matrix4<f32>,
    camera: &Camera,
    size: u32,
) -> [[f32; 2]; 68] {
    project_points(
        &landmark_vertices.map(|v| positions[v as usize]),
        model,
        camera,
        size,
    )
}

/// Pixel positions of 68 landmark points given directly (e.g. from a landmark-only rig).
pub fn project_points(
    points: &[[f32; 3]; 68],
    model: &Matrix4<f32>,
    camera: &Camera,
    size: u32,
) -> [[f32; 2]; 68] {
    let vp = camera.view_projection();
    points.map(|p| {
        let world = model * Vector4::new(p[0], p[1], p[2], 1.0);
        camera.project(&vp, [world.x, world.y, world.z], size)
    })
}

/// Names of [`features`], in order.
pub const FEATURE_NAMES: [&str; 13] = [
    "mouth_width",
    "mouth_height",
    "upper_lip_height",
    "lower_lip_height",
    "nose_width",
    "brow_height_right",
    "brow_height_left",
    "inner_brow_height_right",
    "inner_brow_height_left",
    "eyelid_height_right",
    "eyelid_height_left",
    "lip_corner_height_right",
    "lip_corner_height_left",
];

/// Geometric features of one face, each a distance divided by the inter-ocular distance
/// |p36 − p45| so they do not depend on image size or framing. Heights are positive upward.
pub fn features(p: &[[f32; 2]; 68]) -> [f32; 13] {
    let d = |a: [f32; 2], b: [f32; 2]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
    let mid = |a: [f32; 2], b: [f32; 2]| [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
    let iod = d(p[36], p[45]).max(1e-6);
    let up = |from: [f32; 2], to: [f32; 2]| (from[1] - to[1]) / iod;
    let lip_mid = mid(p[51], p[57]);
    [
        d(p[48], p[54]) / iod,
        d(p[62], p[66]) / iod,
        d(p[51], p[62]) / iod,
        d(p[57], p[66]) / iod,
        d(p[31], p[35]) / iod,
        up(mid(p[37], p[38]), p[19]),
        up(mid(p[43], p[44]), p[24]),
        up(p[39], p[21]),
        up(p[42], p[22]),
        (d(p[37], p[41]) + d(p[38], p[40])) / 2.0 / iod,
        (d(p[43], p[47]) + d(p[44], p[46])) / 2.0 / iod,
        up(lip_mid, p[48]),
        up(lip_mid, p[54]),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::head_pose_matrix;
    use crate::character;
    use crate::performance::prototype;
    use crate::rig::{Rig, from_arkit};

    fn features_of(rig: &Rig, emotion: &str) -> [f32; 13] {
        let weights = from_arkit(&prototype(emotion).unwrap());
        let positions = rig.evaluate(&weights);
        let marks = project(
            &positions,
            rig.landmark_vertices().unwrap(),
            &head_pose_matrix(0.0, 0.0, 0.0),
            &Camera::default(),
            512,
        );
        features(&marks)
    }

    #[test]
    fn the_49_subset_drops_the_jaw_and_inner_corners() {
        assert_eq!(FROM_68_TO_49[0], 17);
        assert_eq!(FROM_68_TO_49[42], 59);
        assert!(!FROM_68_TO_49.contains(&60) && !FROM_68_TO_49.contains(&64));
    }

    #[test]
    fn features_move_the_way_each_emotion_moves_the_face() {
        let rig = Rig::procedural(&character::built_in("performer").unwrap().spec);
        let neutral = features_of(&rig, "neutral");
        let f = |e: &str, name: &str| {
            let i = FEATURE_NAMES.iter().position(|n| *n == name).unwrap();
            features_of(&rig, e)[i] - neutral[i]
        };
        assert!(f("happiness", "lip_corner_height_left") > 0.02);
        assert!(f("happiness", "mouth_width") > 0.02);
        assert!(f("sadness", "lip_corner_height_right") < -0.02);
        assert!(f("surprise", "mouth_height") > 0.1);
        assert!(f("surprise", "brow_height_left") > 0.03);
        assert!(f("surprise", "eyelid_height_left") > 0.01);
        assert!(f("anger", "inner_brow_height_right") < -0.03);
        assert!(f("anger", "eyelid_height_right") < 0.0);
        assert!(f("fear", "mouth_width") > 0.02);
        assert!(f("disgust", "nose_width") > 0.01);
    }
}
