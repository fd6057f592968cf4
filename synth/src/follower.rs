//! The greedy ground-truth follower: pure pursuit of a lookahead point on the smoothed shortest
//! path with VLN-CE's discrete actions. It turns when the lookahead point is more than half a
//! turn off its heading, steps forward otherwise, and never steps onto (or across) a cell that
//! is not walkable: a blocked step becomes a turn, repeated in one direction until the way is
//! free. It stops exactly once, within `STOP_RADIUS_M` of the goal (horizontally). Positions
//! follow the walking surface: a step is taken on the surface that continues the agent's
//! (climbing a stair with the same 0.25 m steps) and the height is the navmesh's there.

use crate::path::{self, dist2};
use crate::pose::{self, Pose, MOVE_FORWARD, STOP, TURN_LEFT, TURN_RIGHT};

const LOOKAHEAD_M: f64 = 0.6;
pub(crate) const STOP_RADIUS_M: f64 = 0.2;

/// The follower's result: actions (ending in one STOP), the location after each forward step
/// (first = start) and the pose before every action, in the world (Y up).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Follow {
    pub actions: Vec<u8>,
    pub locations: Vec<[f64; 3]>,
    pub poses: Vec<([f64; 3], f64)>,
}

/// Where the agent can walk: nodes of a walking surface.
pub(crate) trait Surface {
    /// The node reached from node `from` at world (x, z), if walkable there.
    fn step_to(&self, from: usize, x: f64, z: f64) -> Option<usize>;
    /// The height of node `node`'s surface at world (x, z).
    fn surface_y(&self, node: usize, x: f64, z: f64) -> f64;
}

impl Surface for crate::walk::Walk {
    fn step_to(&self, from: usize, x: f64, z: f64) -> Option<usize> {
        crate::walk::Walk::step_to(self, from, x, z)
    }
    fn surface_y(&self, node: usize, x: f64, z: f64) -> f64 {
        crate::walk::Walk::surface_y(self, node, x, z)
    }
}

pub(crate) struct Motion {
    pub step_m: f64,
    pub turn_rad: f64,
    pub max_actions: usize,
}

/// Follows `waypoints` (first = start, last = goal) from node `start` of `surface` and
/// `start_yaw_rad`. None if the goal is not reached within the budget.
pub(crate) fn follow(waypoints: &[[f64; 2]], start: usize, start_yaw_rad: f64, motion: &Motion, surface: &dyn Surface) -> Option<Follow> {
    let goal = *waypoints.last()?;
    let total = path::polyline_length(waypoints);
    let mut pos = *waypoints.first()?;
    let mut node = start;
    let world = |node: usize, p: [f64; 2]| [p[0], surface.surface_y(node, p[0], p[1]), p[1]];
    let mut net_turns: i64 = 0;
    let mut progress = 0.0;
    let mut escape: Option<u8> = None;
    let mut out = Follow { actions: Vec::new(), locations: vec![world(node, pos)], poses: Vec::new() };
    while out.actions.len() < motion.max_actions {
        // Yaw from the net turn count, exactly as a replay computes it.
        let yaw = start_yaw_rad + net_turns as f64 * motion.turn_rad;
        out.poses.push((world(node, pos), yaw));
        // Near the goal only at the end of the path (it may pass under the goal a floor
        // below).
        let near_end = progress >= total - 1.0;
        if near_end && dist2(pos, goal) <= STOP_RADIUS_M {
            out.actions.push(STOP);
            return Some(out);
        }
        progress = path::project(waypoints, pos, progress, progress + 1.0);
        let target = path::point_at(waypoints, (progress + LOOKAHEAD_M).min(total));
        let target = if near_end && dist2(pos, goal) < LOOKAHEAD_M { goal } else { target };
        let err = pose::wrap_angle(pose::yaw_of_direction([target[0] - pos[0], target[1] - pos[1]]) - yaw);
        let f = pose::forward_xz(yaw);
        let next = [pos[0] + motion.step_m * f[0], pos[1] + motion.step_m * f[1]];
        let mid = [pos[0] + 0.5 * motion.step_m * f[0], pos[1] + 0.5 * motion.step_m * f[1]];
        let reached = surface.step_to(node, mid[0], mid[1]).and_then(|m| surface.step_to(m, next[0], next[1]));
        let free = reached.is_some();
        let action = match escape {
            Some(turn) if !free => turn,
            Some(_) => MOVE_FORWARD,
            None if err.abs() > 0.5 * motion.turn_rad + 1e-9 => turn_towards(err),
            None if free => MOVE_FORWARD,
            None => {
                let turn = turn_towards(err);
                escape = Some(turn);
                turn
            }
        };
        match action {
            MOVE_FORWARD => {
                pos = next;
                node = reached.unwrap_or(node);
                out.locations.push(world(node, pos));
                escape = None;
            }
            TURN_LEFT => net_turns += 1,
            _ => net_turns -= 1,
        }
        out.actions.push(action);
    }
    None
}

/// TURN_LEFT raises the yaw, so a positive heading error needs a left turn.
fn turn_towards(err_rad: f64) -> u8 {
    if err_rad >= 0.0 {
        TURN_LEFT
    } else {
        TURN_RIGHT
    }
}

/// Poses of a follow result.
pub(crate) fn poses(follow: &Follow) -> Vec<Pose> {
    follow.poses.iter().map(|&(p, yaw)| Pose { position: p, yaw_rad: yaw }).collect()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// An L-shaped corridor: x in [0, 4] for z in [0, 1], then z up to 4 for x in [3, 4],
    /// rising by 0.5 m per metre of z along its second leg; one node.
    struct Corridor;

    fn walkable(x: f64, z: f64) -> bool {
        ((0.2..=3.8).contains(&x) && (0.2..=0.8).contains(&z)) || ((3.2..=3.8).contains(&x) && (0.2..=3.8).contains(&z))
    }

    impl Surface for Corridor {
        fn step_to(&self, from: usize, x: f64, z: f64) -> Option<usize> {
            walkable(x, z).then_some(from)
        }
        fn surface_y(&self, _: usize, _: f64, z: f64) -> f64 {
            0.5 * (z - 0.5).max(0.0)
        }
    }

    #[test]
    fn reaches_the_goal_with_one_stop_and_stays_on_walkable_ground() {
        let path = [[0.5, 0.5], [3.5, 0.5], [3.5, 3.5]];
        let motion = Motion { step_m: 0.25, turn_rad: 15f64.to_radians(), max_actions: 500 };
        let f = follow(&path, 0, 1.0, &motion, &Corridor).unwrap();
        assert_eq!(f.actions.iter().filter(|&&a| a == STOP).count(), 1);
        assert_eq!(*f.actions.last().unwrap(), STOP);
        assert_eq!(f.poses.len(), f.actions.len());
        assert_eq!(f.locations.len(), f.actions.iter().filter(|&&a| a == MOVE_FORWARD).count() + 1);
        assert!(f.locations.iter().all(|p| walkable(p[0], p[2]) && p[1] == Corridor.surface_y(0, p[0], p[2])));
        assert!(f.poses.iter().all(|(p, _)| p[1] == Corridor.surface_y(0, p[0], p[2])));
        let last = f.locations.last().unwrap();
        assert!(dist2([last[0], last[2]], [3.5, 3.5]) <= STOP_RADIUS_M);
        assert!(last[1] > 1.2, "climbed the ramp");
        // Replaying the actions reproduces the locations.
        let (mut p, mut yaw) = ([0.5, 0.5], 1.0);
        let mut k = 1;
        for &a in &f.actions {
            match a {
                MOVE_FORWARD => {
                    let d = pose::forward_xz(yaw);
                    p = [p[0] + 0.25 * d[0], p[1] + 0.25 * d[1]];
                    assert!(dist2(p, [f.locations[k][0], f.locations[k][2]]) < 1e-9);
                    k += 1;
                }
                TURN_LEFT => yaw += motion.turn_rad,
                TURN_RIGHT => yaw -= motion.turn_rad,
                _ => {}
            }
        }
        assert!(follow(&path, 0, 1.0, &Motion { max_actions: 10, ..motion }, &Corridor).is_none());
    }
}
