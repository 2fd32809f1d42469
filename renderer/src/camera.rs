//! The robot's camera and the projections of first-person views and top-down maps.

use glam::{Mat4, Vec3};
use serde::{Deserialize, Serialize};
use wmnav_scenes::Pose2;

/// The robot-mounted RGB camera (DESIGN.md "Robot and camera").
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// Image width in pixels (default 96; 224 for DINOv2).
    pub width: u32,
    /// Image height in pixels (default 96).
    pub height: u32,
    /// Horizontal field of view, degrees (default 90).
    pub hfov_deg: f64,
    /// Height of the optical centre above the floor, m (default 0.5).
    pub height_m: f64,
    /// How far ahead of the body centre the camera sits, m (default 0.3).
    pub mount_offset_m: f64,
    /// Near clipping plane, m.
    pub near_m: f64,
    /// Far clipping plane, m.
    pub far_m: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        CameraConfig {
            width: 96,
            height: 96,
            hfov_deg: 90.0,
            height_m: 0.5,
            mount_offset_m: 0.3,
            near_m: 0.05,
            far_m: 200.0,
        }
    }
}

impl CameraConfig {
    /// Vertical field of view in radians, from the horizontal one and the aspect ratio.
    pub fn vfov(&self) -> f32 {
        let h = (self.hfov_deg.to_radians() / 2.0).tan() * self.height as f64 / self.width as f64;
        (2.0 * h.atan()) as f32
    }

    /// World position of the optical centre for a body pose.
    pub fn eye(&self, pose: &Pose2) -> Vec3 {
        Vec3::new(
            (pose.x + self.mount_offset_m * pose.yaw.cos()) as f32,
            (pose.y + self.mount_offset_m * pose.yaw.sin()) as f32,
            self.height_m as f32,
        )
    }

    /// View-projection matrix (wgpu clip space, depth 0..1) for a body pose.
    pub fn view_proj(&self, pose: &Pose2) -> Mat4 {
        let eye = self.eye(pose);
        let dir = Vec3::new(pose.yaw.cos() as f32, pose.yaw.sin() as f32, 0.0);
        let view = Mat4::look_to_rh(eye, dir, Vec3::Z);
        let proj = Mat4::perspective_rh(
            self.vfov(),
            self.width as f32 / self.height as f32,
            self.near_m as f32,
            self.far_m as f32,
        );
        proj * view
    }
}

/// An orthographic camera looking straight down on a rectangle of the floor.
pub fn top_down_view_proj(min: [f64; 2], max: [f64; 2], top: f32) -> Mat4 {
    let c = Vec3::new(
        ((min[0] + max[0]) / 2.0) as f32,
        ((min[1] + max[1]) / 2.0) as f32,
        top + 1.0,
    );
    let hw = ((max[0] - min[0]) / 2.0) as f32;
    let hh = ((max[1] - min[1]) / 2.0) as f32;
    let view = Mat4::look_to_rh(c, -Vec3::Z, Vec3::Y);
    let proj = Mat4::orthographic_rh(-hw, hw, -hh, hh, 0.5, top + 2.0);
    proj * view
}
