//! The pinhole depth camera of a bundle: intrinsics, pixel rays and the conversion of z-depth to
//! horizontal range. Conventions (shared with `cofls synth`): camera at the agent's foot plus
//! `camera_height_m`, yaw of the agent, no pitch or roll; focal f = (W/2)/tan(hfov/2), principal
//! point (W/2, H/2); pixel (u, v) has its centre at (u+0.5, v+0.5) and the camera-frame ray
//! ((u+0.5-W/2)/f, -(v+0.5-H/2)/f, -1): x right, y up, looking down -z. Depth is z-depth.

use cofls_bundle::meta::Sensor;

use crate::pose::Pose;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub width: u32,
    pub height: u32,
    pub focal_px: f64,
    pub hfov_rad: f64,
    pub height_m: f64,
    pub depth_min_m: f64,
    pub depth_max_m: f64,
}

impl Camera {
    /// The depth (and semantic) camera of a sensor block.
    pub fn depth_camera(s: &Sensor) -> Self {
        let hfov_rad = s.hfov_deg.to_radians();
        let width = s.depth[0];
        Self {
            width,
            height: s.depth[1],
            focal_px: 0.5 * f64::from(width) / (0.5 * hfov_rad).tan(),
            hfov_rad,
            height_m: s.camera_height_m,
            depth_min_m: s.depth_min_m,
            depth_max_m: s.depth_max_m,
        }
    }

    /// Camera-frame x of the ray through column u, per unit of z-depth (right positive).
    pub fn ray_x(&self, u: u32) -> f64 {
        (f64::from(u) + 0.5 - 0.5 * f64::from(self.width)) / self.focal_px
    }

    /// Camera-frame y of the ray through row v, per unit of z-depth (up positive).
    pub fn ray_y(&self, v: u32) -> f64 {
        -(f64::from(v) + 0.5 - 0.5 * f64::from(self.height)) / self.focal_px
    }

    /// Horizontal range of a return at z-depth `z_m` in column u.
    pub fn horizontal_range(&self, u: u32, z_m: f64) -> f64 {
        z_m * (1.0 + self.ray_x(u).powi(2)).sqrt()
    }

    /// The image column that sees ego bearing `theta_rad` (left positive), clamped to the image.
    pub fn column_of_bearing(&self, theta_rad: f64) -> u32 {
        let u = 0.5 * f64::from(self.width) - self.focal_px * theta_rad.tan();
        u.floor().clamp(0.0, f64::from(self.width) - 1.0) as u32
    }

    /// World point seen at pixel (u, v) with z-depth `z_m` from `pose`.
    pub fn back_project(&self, pose: &Pose, u: u32, v: u32, z_m: f64) -> [f64; 3] {
        let (x_right, y_up) = (z_m * self.ray_x(u), z_m * self.ray_y(v));
        let xz = pose.world_xz_from_ego([z_m, -x_right]);
        [xz[0], pose.position[1] + self.height_m + y_up, xz[1]]
    }

    /// Metres of a depth sample in millimetres; `None` when invalid (0 or out of range).
    pub fn depth_m(&self, mm: u16) -> Option<f64> {
        let z = f64::from(mm) * 1e-3;
        (mm > 0 && z >= self.depth_min_m).then_some(z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cofls_bundle::meta::{BundleMeta, Source};

    #[test]
    fn columns_and_back_projection_agree() {
        let cam = Camera::depth_camera(&BundleMeta::r2r_default(Source::Synth).sensor);
        assert!((cam.focal_px - 112.0).abs() < 1e-9);
        // Straight ahead is the centre; left bearings map to smaller columns.
        assert_eq!(cam.column_of_bearing(0.0), 112);
        assert!(cam.column_of_bearing(0.5) < 112 && cam.column_of_bearing(-0.5) > 112);
        assert_eq!(cam.column_of_bearing(0.79), 0);
        let pose = Pose { position: [1.0, 0.0, 2.0], yaw_rad: 0.3 };
        for u in [0, 50, 111, 112, 223] {
            let p = cam.back_project(&pose, u, 112, 3.0);
            let e = pose.ego_from_world(p);
            assert!((e[0] - 3.0).abs() < 1e-9, "z-depth is the forward distance");
            let theta = e[1].atan2(e[0]);
            assert_eq!(cam.column_of_bearing(theta), u, "bearing of column {u}");
            assert!((e[0].hypot(e[1]) - cam.horizontal_range(u, 3.0)).abs() < 1e-9);
        }
    }
}
