//! The greedy ground-truth follower: pure pursuit of a lookahead point on the smoothed shortest
//! path with VLN-CE's discrete actions. It turns when the lookahead point is more than half a
//! turn off its heading, steps forward otherwise, and never steps onto (or across) a cell that
//! is not walkable: a blocked step becomes a turn, repeated in one direction until the way is
//! free. It stops exactly once, within `STOP_RADIUS_M` of the goal.

use crate::path::{self, dist2};
use crate::pose::{self, Pose, MOVE_FORWARD, STOP, TURN_LEFT, TURN_RIGHT};

const LOOKAHEAD_M: f64 = 0.6;
pub(crate) const STOP_RADIUS_M: f64 = 0.2;

/// The follower's result: actions (ending in one STOP), the location after each forward step
/// (first = start) and the pose before every action.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Follow {
    pub actions: Vec<u8>,
    pub locations: Vec<[f64; 2]>,
    pub poses: Vec<([f64; 2], f64)>,
}

pub(crate) struct Motion {
    pub step_m: f64,
    pub turn_rad: f64,
    pub max_actions: usize,
}

/// Follows `waypoints` (first = start, last = goal) from `start_yaw_rad`; `walkable(x, z)`
/// says whether a point may be stood on. None if the goal is not reached within the budget.
pub(crate) fn follow(waypoints: &[[f64; 2]], start_yaw_rad: f64, motion: &Motion, walkable: &dyn Fn(f64, f64) -> bool) -> Option<Follow> {
    let goal = *waypoints.last()?;
    let total = path::polyline_length(waypoints);
    let mut pos = *waypoints.first()?;
    let mut net_turns: i64 = 0;
    let mut progress = 0.0;
    let mut escape: Option<u8> = None;
    let mut out = Follow { actions: Vec::new(), locations: vec![pos], poses: Vec::new() };
    while out.actions.len() < motion.max_actions {
        // Yaw from the net turn count, exactly as a replay computes it.
        let yaw = start_yaw_rad + net_turns as f64 * motion.turn_rad;
        out.poses.push((pos, yaw));
        if dist2(pos, goal) <= STOP_RADIUS_M {
            out.actions.push(STOP);
            return Some(out);
        }
        progress = path::project(waypoints, pos, progress, progress + 1.0);
        let target = path::point_at(waypoints, (progress + LOOKAHEAD_M).min(total));
        let target = if dist2(pos, goal) < LOOKAHEAD_M { goal } else { target };
        let err = pose::wrap_angle(pose::yaw_of_direction([target[0] - pos[0], target[1] - pos[1]]) - yaw);
        let f = pose::forward_xz(yaw);
        let next = [pos[0] + motion.step_m * f[0], pos[1] + motion.step_m * f[1]];
        let mid = [pos[0] + 0.5 * motion.step_m * f[0], pos[1] + 0.5 * motion.step_m * f[1]];
        let free = walkable(next[0], next[1]) && walkable(mid[0], mid[1]);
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
                out.locations.push(pos);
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

/// Poses of a follow result as full poses at floor height `y`.
pub(crate) fn poses_at(follow: &Follow, y: f64) -> Vec<Pose> {
    follow.poses.iter().map(|&(p, yaw)| Pose { position: [p[0], y, p[1]], yaw_rad: yaw }).collect()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn reaches_the_goal_with_one_stop_and_stays_on_walkable_ground() {
        // An L-shaped corridor: x in [0, 4] for z in [0, 1], then z up to 4 for x in [3, 4].
        let walkable = |x: f64, z: f64| {
            ((0.2..=3.8).contains(&x) && (0.2..=0.8).contains(&z)) || ((3.2..=3.8).contains(&x) && (0.2..=3.8).contains(&z))
        };
        let path = [[0.5, 0.5], [3.5, 0.5], [3.5, 3.5]];
        let motion = Motion { step_m: 0.25, turn_rad: 15f64.to_radians(), max_actions: 500 };
        let f = follow(&path, 1.0, &motion, &walkable).unwrap();
        assert_eq!(f.actions.iter().filter(|&&a| a == STOP).count(), 1);
        assert_eq!(*f.actions.last().unwrap(), STOP);
        assert_eq!(f.poses.len(), f.actions.len());
        assert_eq!(f.locations.len(), f.actions.iter().filter(|&&a| a == MOVE_FORWARD).count() + 1);
        assert!(f.locations.iter().all(|p| walkable(p[0], p[1])));
        assert!(dist2(*f.locations.last().unwrap(), [3.5, 3.5]) <= STOP_RADIUS_M);
        // Replaying the actions reproduces the locations.
        let (mut p, mut yaw) = ([0.5, 0.5], 1.0);
        let mut k = 1;
        for &a in &f.actions {
            match a {
                MOVE_FORWARD => {
                    let d = pose::forward_xz(yaw);
                    p = [p[0] + 0.25 * d[0], p[1] + 0.25 * d[1]];
                    assert!(dist2(p, f.locations[k]) < 1e-9);
                    k += 1;
                }
                TURN_LEFT => yaw += motion.turn_rad,
                TURN_RIGHT => yaw -= motion.turn_rad,
                _ => {}
            }
        }
        assert!(follow(&path, 1.0, &Motion { max_actions: 10, ..motion }, &walkable).is_none());
    }
}
