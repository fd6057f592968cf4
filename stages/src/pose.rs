//! Poses in the Habitat world frame (+Y up, agent forward is -Z of its body) and the ego frame
//! (x_fwd forward, y_lft left, metres, origin at the agent's foot).

/// An agent pose: foot position in the world and yaw about +Y.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub position: [f64; 3],
    pub yaw_rad: f64,
}

impl Pose {
    /// World XZ direction the agent faces: (-sin yaw, -cos yaw).
    pub fn forward_xz(&self) -> [f64; 2] {
        [-self.yaw_rad.sin(), -self.yaw_rad.cos()]
    }

    /// World XZ direction of the agent's left: (-cos yaw, sin yaw).
    pub fn left_xz(&self) -> [f64; 2] {
        [-self.yaw_rad.cos(), self.yaw_rad.sin()]
    }

    /// Ego (x_fwd, y_lft) of a world point (its height is ignored).
    pub fn ego_from_world(&self, p: [f64; 3]) -> [f64; 2] {
        self.ego_from_world_basis().apply(p)
    }

    /// The transform of [`Pose::ego_from_world`] with its sines and cosines evaluated once, for
    /// callers that transform many points.
    pub fn ego_from_world_basis(&self) -> EgoFromWorld {
        EgoFromWorld { origin_xz: [self.position[0], self.position[2]], forward_xz: self.forward_xz(), left_xz: self.left_xz() }
    }

    /// World XZ of an ego point.
    pub fn world_xz_from_ego(&self, e: [f64; 2]) -> [f64; 2] {
        let (f, l) = (self.forward_xz(), self.left_xz());
        [self.position[0] + e[0] * f[0] + e[1] * l[0], self.position[2] + e[0] * f[1] + e[1] * l[1]]
    }
}

/// World-to-ego transform of a pose (see [`Pose::ego_from_world_basis`]).
#[derive(Debug, Clone, Copy)]
pub struct EgoFromWorld {
    origin_xz: [f64; 2],
    forward_xz: [f64; 2],
    left_xz: [f64; 2],
}

impl EgoFromWorld {
    /// Ego (x_fwd, y_lft) of a world point (its height is ignored).
    pub fn apply(&self, p: [f64; 3]) -> [f64; 2] {
        let d = [p[0] - self.origin_xz[0], p[2] - self.origin_xz[1]];
        let (f, l) = (self.forward_xz, self.left_xz);
        [d[0] * f[0] + d[1] * f[1], d[0] * l[0] + d[1] * l[1]]
    }
}

/// Yaw of a quaternion (x, y, z, w) that rotates about +Y: 2 * atan2(q_y, q_w).
pub fn yaw_from_quaternion(q: [f64; 4]) -> f64 {
    2.0 * q[1].atan2(q[3])
}

/// The +Y rotation quaternion (x, y, z, w) of a yaw.
pub fn quaternion_from_yaw(yaw_rad: f64) -> [f64; 4] {
    [0.0, (0.5 * yaw_rad).sin(), 0.0, (0.5 * yaw_rad).cos()]
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut x = a.rem_euclid(two_pi);
    if x > std::f64::consts::PI {
        x -= two_pi;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ego_axes_follow_habitat_conventions() {
        // Yaw 0 looks down -Z; its left is -X.
        let p = Pose { position: [1.0, 0.0, 1.0], yaw_rad: 0.0 };
        let e = p.ego_from_world([1.0, 0.0, -1.0]);
        assert!((e[0] - 2.0).abs() < 1e-12 && e[1].abs() < 1e-12);
        let e = p.ego_from_world([0.0, 0.0, 1.0]);
        assert!(e[0].abs() < 1e-12 && (e[1] - 1.0).abs() < 1e-12);
        // Turning left (yaw + 90 deg) makes the old left the new forward.
        let q = Pose { yaw_rad: std::f64::consts::FRAC_PI_2, ..p };
        let e = q.ego_from_world([0.0, 0.0, 1.0]);
        assert!((e[0] - 1.0).abs() < 1e-12 && e[1].abs() < 1e-12);
    }

    #[test]
    fn ego_world_round_trip_and_quaternions() {
        let p = Pose { position: [3.0, 1.0, -2.0], yaw_rad: 0.7 };
        let w = p.world_xz_from_ego([1.5, -0.25]);
        let e = p.ego_from_world([w[0], 0.0, w[1]]);
        assert!((e[0] - 1.5).abs() < 1e-12 && (e[1] + 0.25).abs() < 1e-12);
        for yaw in [-3.0, -1.0, 0.0, 0.5, 3.1] {
            assert!((yaw_from_quaternion(quaternion_from_yaw(yaw)) - yaw).abs() < 1e-12);
        }
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_angle(-0.1) + 0.1).abs() < 1e-12);
    }
}
