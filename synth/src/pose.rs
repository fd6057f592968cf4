//! Agent poses in the Habitat world frame: +Y up, yaw about +Y, the agent faces
//! (-sin yaw, 0, -cos yaw) and its right is (cos yaw, 0, -sin yaw); TURN_LEFT adds the turn
//! angle to the yaw. Rotations are quaternions (x, y, z, w) = (0, sin(yaw/2), 0, cos(yaw/2)).

/// VLN-CE action codes.
pub(crate) const STOP: u8 = 0;
pub(crate) const MOVE_FORWARD: u8 = 1;
pub(crate) const TURN_LEFT: u8 = 2;
pub(crate) const TURN_RIGHT: u8 = 3;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Pose {
    /// Agent foot in the world (metres).
    pub position: [f64; 3],
    pub yaw_rad: f64,
}

impl Pose {
    pub(crate) fn forward_xz(&self) -> [f64; 2] {
        forward_xz(self.yaw_rad)
    }

    pub(crate) fn rotation(&self) -> [f64; 4] {
        quat_from_yaw(self.yaw_rad)
    }
}

pub(crate) fn forward_xz(yaw_rad: f64) -> [f64; 2] {
    [-yaw_rad.sin(), -yaw_rad.cos()]
}

/// The yaw whose forward direction is `dir` (need not be unit length).
pub(crate) fn yaw_of_direction(dir: [f64; 2]) -> f64 {
    (-dir[0]).atan2(-dir[1])
}

pub(crate) fn quat_from_yaw(yaw_rad: f64) -> [f64; 4] {
    [0.0, (0.5 * yaw_rad).sin(), 0.0, (0.5 * yaw_rad).cos()]
}

/// yaw = 2·atan2(q_y, q_w) for a quaternion (x, y, z, w) about +Y.
pub(crate) fn yaw_from_quat(q: [f64; 4]) -> f64 {
    2.0 * q[1].atan2(q[3])
}

/// Wraps an angle into (-pi, pi].
pub(crate) fn wrap_angle(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let w = a - t * (a / t).round();
    if w <= -std::f64::consts::PI {
        w + t
    } else {
        w
    }
}

/// Why a ground-truth entry cannot be replayed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct ReplayMismatch(pub String);

/// The pose before every action: turns change the yaw by `turn_rad`, forward steps take the
/// next logged location (which includes Habitat's sliding). `locations[0]` must be the start.
pub(crate) fn replay_poses(start_yaw_rad: f64, actions: &[u8], locations: &[[f64; 3]], turn_rad: f64) -> Result<Vec<Pose>, ReplayMismatch> {
    let forwards = actions.iter().filter(|&&a| a == MOVE_FORWARD).count();
    if locations.len() != forwards + 1 {
        return Err(ReplayMismatch(format!("{} locations for {} forward steps (expected forward steps + 1)", locations.len(), forwards)));
    }
    let mut poses = Vec::with_capacity(actions.len());
    let mut pose = Pose { position: locations[0], yaw_rad: start_yaw_rad };
    let mut next_location = 1;
    let mut net_turns: i64 = 0;
    for &a in actions {
        poses.push(pose);
        match a {
            MOVE_FORWARD => {
                pose.position = locations[next_location];
                next_location += 1;
            }
            TURN_LEFT | TURN_RIGHT => {
                net_turns += if a == TURN_LEFT { 1 } else { -1 };
                // From the net count, not by accumulation, so long episodes do not drift.
                pose.yaw_rad = start_yaw_rad + net_turns as f64 * turn_rad;
            }
            STOP => {}
            other => return Err(ReplayMismatch(format!("unknown action {other}"))),
        }
    }
    Ok(poses)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_yaw_and_forward_conventions() {
        let yaw = 0.7;
        assert!((yaw_from_quat(quat_from_yaw(yaw)) - yaw).abs() < 1e-12);
        // Real start_rotation with w < 0 round-trips to the same quaternion.
        let q = [0.0, 0.6198966754439885, 0.0, -0.7846834468583432];
        let back = quat_from_yaw(yaw_from_quat(q));
        assert!((back[1] - q[1]).abs() < 1e-12 && (back[3] - q[3]).abs() < 1e-12);
        assert_eq!(forward_xz(0.0), [-0.0, -1.0]);
        let f = forward_xz(std::f64::consts::FRAC_PI_2);
        assert!((f[0] + 1.0).abs() < 1e-12 && f[1].abs() < 1e-12, "turning left from -Z faces -X");
        assert!((yaw_of_direction(forward_xz(2.0)) - 2.0).abs() < 1e-12);
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
    }

    #[test]
    fn replay_takes_locations_on_forward_steps_only() {
        let locs = [[0.0, 0.0, 0.0], [0.0, 0.0, -0.25], [0.1, 0.0, -0.4]];
        let poses = replay_poses(0.0, &[2, 1, 3, 1, 0], &locs, 0.5).unwrap();
        assert_eq!(poses.len(), 5);
        assert_eq!(poses[1].yaw_rad, 0.5);
        assert_eq!(poses[2].position, locs[1]);
        assert_eq!(poses[3].yaw_rad, 0.0);
        assert_eq!(poses[4].position, locs[2]);
        assert!(replay_poses(0.0, &[1, 0], &locs, 0.5).is_err());
    }
}
