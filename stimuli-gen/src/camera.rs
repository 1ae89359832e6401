//! The camera and the head's pose as matrices: plain math, shared by the renderer, the
//! landmark projection and the learned methods' features (none of which needs the GPU).

use nalgebra::{Matrix4, Point3, Vector3, Vector4};

/// The camera every stimulus is rendered with, so framing is the same across conditions.
#[derive(Debug, Clone, Copy)]
pub struct Camera {
    pub eye: [f32; 3],
    pub target: [f32; 3],
    pub fov_y_degrees: f32,
}

impl Default for Camera {
    fn default() -> Self {
        Self {
            eye: [0.0, 0.0, 7.0],
            target: [0.0, 0.0, 0.0],
            fov_y_degrees: 14.0,
        }
    }
}

impl Camera {
    /// Right-handed view-projection with wgpu's 0..1 depth range.
    pub fn view_projection(&self) -> Matrix4<f32> {
        let view = Matrix4::look_at_rh(
            &Point3::from(self.eye),
            &Point3::from(self.target),
            &Vector3::y(),
        );
        let (near, far) = (1.0f32, 20.0f32);
        let f = 1.0 / (self.fov_y_degrees.to_radians() / 2.0).tan();
        #[rustfmt::skip]
        let projection = Matrix4::new(
            f, 0.0, 0.0, 0.0,
            0.0, f, 0.0, 0.0,
            0.0, 0.0, far / (near - far), near * far / (near - far),
            0.0, 0.0, -1.0, 0.0,
        );
        projection * view
    }

    /// Pixel coordinates (x right, y down) of a world point in a `size`² image.
    pub fn project(&self, view_projection: &Matrix4<f32>, p: [f32; 3], size: u32) -> [f32; 2] {
        let clip = view_projection * Vector4::new(p[0], p[1], p[2], 1.0);
        let (x, y) = (clip.x / clip.w, clip.y / clip.w);
        [(x + 1.0) * 0.5 * size as f32, (1.0 - y) * 0.5 * size as f32]
    }
}

/// Head pose as a model matrix: yaw (about y), pitch (about x), roll (about z), in radians,
/// about a pivot at the top of the neck.
pub fn head_pose_matrix(yaw: f32, pitch: f32, roll: f32) -> Matrix4<f32> {
    let pivot = Vector3::new(0.0, -0.55, -0.1);
    let rotation = Matrix4::from_axis_angle(&Vector3::y_axis(), yaw)
        * Matrix4::from_axis_angle(&Vector3::x_axis(), -pitch)
        * Matrix4::from_axis_angle(&Vector3::z_axis(), roll);
    Matrix4::new_translation(&pivot) * rotation * Matrix4::new_translation(&-pivot)
}
