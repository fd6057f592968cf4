//! Shortest paths over the walking nodes of every level: Dijkstra (8-connected along
//! continuing surfaces, no corner cutting, a cost that keeps paths away from walls), path
//! extraction, line-of-sight smoothing (string pulling along the surfaces) and arc-length
//! resampling of polylines.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::walk::Walk;

/// Clearance below which a cell costs more to cross, so paths keep to the middle of passages.
const COMFORT_M: f64 = 0.5;
/// Clearance a smoothed segment must keep (the agent radius is 0.18 m).
pub(crate) const SMOOTH_CLEARANCE_M: f32 = 0.28;
pub(crate) const NO_PRED: u32 = u32::MAX;

#[derive(Debug, Clone, Copy, PartialEq)]
struct Entry {
    cost: f64,
    idx: usize,
}

impl Eq for Entry {}

impl Ord for Entry {
    // Min-heap on cost; ties broken by index so the result never depends on heap internals.
    fn cmp(&self, other: &Self) -> Ordering {
        other.cost.total_cmp(&self.cost).then_with(|| other.idx.cmp(&self.idx))
    }
}

impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// Cost-weighted distances (horizontal metres times a wall-proximity factor >= 1) from node
/// `start` to every walkable node, and the predecessor tree.
pub(crate) fn dijkstra(walk: &Walk, start: usize) -> (Vec<f64>, Vec<u32>) {
    let g = &walk.grid;
    let n = walk.walkable.len();
    let mut dist = vec![f64::INFINITY; n];
    let mut pred = vec![NO_PRED; n];
    if !walk.walkable[start] {
        return (dist, pred);
    }
    let penalty = |k: usize| 1.0 + 4.0 * (COMFORT_M - f64::from(walk.clearance_m[k])).max(0.0) / COMFORT_M;
    let mut heap = BinaryHeap::new();
    dist[start] = 0.0;
    heap.push(Entry { cost: 0.0, idx: start });
    while let Some(Entry { cost, idx }) = heap.pop() {
        if cost > dist[idx] {
            continue;
        }
        let (i, j) = g.ij(walk.cell_of(idx));
        for (a, b) in g.neighbours8(i, j) {
            let Some(k) = walk.continue_to(idx, g.idx(a, b)) else { continue };
            let diagonal = a != i && b != j;
            // No corner cutting: a diagonal step needs both orthogonal neighbours walkable.
            if diagonal && !(walk.continue_to(idx, g.idx(a, j)).is_some() && walk.continue_to(idx, g.idx(i, b)).is_some()) {
                continue;
            }
            let step = if diagonal { std::f64::consts::SQRT_2 } else { 1.0 } * g.cell_m;
            let c = cost + step * 0.5 * (penalty(idx) + penalty(k));
            if c < dist[k] {
                dist[k] = c;
                pred[k] = idx as u32;
                heap.push(Entry { cost: c, idx: k });
            }
        }
    }
    (dist, pred)
}

/// Nodes from the tree's root to `goal`, inclusive (empty if unreachable).
pub(crate) fn extract(pred: &[u32], dist: &[f64], goal: usize) -> Vec<usize> {
    if !dist[goal].is_finite() {
        return Vec::new();
    }
    let mut nodes = vec![goal];
    let mut k = goal;
    while pred[k] != NO_PRED {
        k = pred[k] as usize;
        nodes.push(k);
    }
    nodes.reverse();
    nodes
}

/// A smoothed path: waypoints (world XZ) and the node of each.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Route {
    pub points: Vec<[f64; 2]>,
    pub nodes: Vec<usize>,
}

/// String pulling: from each anchor, the farthest later node still in clear line of sight
/// (reached along the surfaces through walkable nodes with comfortable clearance) becomes the
/// next waypoint. Consecutive nodes are always accepted, so the result exists whenever the node
/// path does.
pub(crate) fn smooth(walk: &Walk, nodes: &[usize]) -> Route {
    let clear = |k: usize| walk.walkable[k] && walk.clearance_m[k] >= SMOOTH_CLEARANCE_M;
    let Some(&first) = nodes.first() else {
        return Route { points: Vec::new(), nodes: Vec::new() };
    };
    let mut out = Route { points: vec![walk.centre(first)], nodes: vec![first] };
    let mut anchor = 0;
    let mut j = 1;
    while j < nodes.len() {
        let (a, b) = (nodes[anchor], nodes[j]);
        let ok = j == anchor + 1 || walk.walk_segment(a, walk.centre(a), walk.centre(b), clear) == Some(b);
        if ok {
            j += 1;
            continue;
        }
        anchor = j - 1;
        out.points.push(walk.centre(nodes[anchor]));
        out.nodes.push(nodes[anchor]);
    }
    if nodes.len() > 1 {
        let last = nodes[nodes.len() - 1];
        out.points.push(walk.centre(last));
        out.nodes.push(last);
    }
    out
}

pub(crate) fn polyline_length(points: &[[f64; 2]]) -> f64 {
    points.windows(2).map(|w| dist2(w[0], w[1])).sum()
}

pub(crate) fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt()
}

/// The point at arc length `s` along a polyline (clamped to its ends).
pub(crate) fn point_at(points: &[[f64; 2]], s: f64) -> [f64; 2] {
    let mut left = s.max(0.0);
    for w in points.windows(2) {
        let len = dist2(w[0], w[1]);
        if left <= len && len > 0.0 {
            let t = left / len;
            return [w[0][0] + t * (w[1][0] - w[0][0]), w[0][1] + t * (w[1][1] - w[0][1])];
        }
        left -= len;
    }
    points.last().copied().unwrap_or([0.0, 0.0])
}

/// Arc length of the projection of `p` onto the polyline, searching only arc lengths in
/// [from_s, to_s] (so a follower's progress never jumps back or far ahead).
pub(crate) fn project(points: &[[f64; 2]], p: [f64; 2], from_s: f64, to_s: f64) -> f64 {
    let mut best = (f64::INFINITY, from_s);
    let mut s0 = 0.0;
    for w in points.windows(2) {
        let len = dist2(w[0], w[1]);
        if s0 + len >= from_s && s0 <= to_s && len > 0.0 {
            let t = (((p[0] - w[0][0]) * (w[1][0] - w[0][0]) + (p[1] - w[0][1]) * (w[1][1] - w[0][1])) / (len * len)).clamp(0.0, 1.0);
            let s = (s0 + t * len).clamp(from_s, to_s);
            let q = point_at(points, s);
            let d = dist2(p, q);
            if d < best.0 {
                best = (d, s);
            }
        }
        s0 += len;
    }
    best.1
}

/// `n >= 2` points evenly spaced by arc length, first and last being the polyline's ends.
pub(crate) fn resample(points: &[[f64; 2]], n: usize) -> Vec<[f64; 2]> {
    let total = polyline_length(points);
    let n = n.max(2);
    (0..n)
        .map(
            |k| {
                if k + 1 == n {
                    points.last().copied().unwrap_or([0.0, 0.0])
                } else {
                    point_at(points, total * k as f64 / (n - 1) as f64)
                }
            },
        )
        .collect()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::grid::Grid;
    use crate::scene::Scene;

    /// Two rooms joined by a gap in a wall at x in [1.0, 1.05].
    fn two_rooms() -> Scene {
        let mut s = Scene::new("t", Grid::new(60, 40, 0.0, 0.0, 0.05), 0.0);
        let r = s.add_region("office", 0).unwrap();
        for j in 0..40 {
            for i in 0..60 {
                s.grid_mut(0).cell_mut(i, j).region = r;
                let outer = i < 2 || j < 2 || i >= 58 || j >= 38;
                let divider = i == 20 && !(8..=20).contains(&j);
                if outer || divider {
                    s.set_wall(0, i, j, 0.0);
                }
            }
        }
        s
    }

    #[test]
    fn shortest_path_goes_through_the_gap_and_smooths_to_few_waypoints() {
        let s = two_rooms();
        let walk = Walk::new(&s, 0.18, 1.5);
        let g = s.grid(0);
        let (start, goal) = (g.idx(10, 30), g.idx(45, 30));
        let (dist, pred) = dijkstra(&walk, start);
        let cells = extract(&pred, &dist, goal);
        assert_eq!(cells.first(), Some(&start));
        assert_eq!(cells.last(), Some(&goal));
        assert!(cells.iter().all(|&k| walk.walkable[k]));
        assert!(cells.iter().any(|&k| g.ij(k).0 == 20 && (8..=20).contains(&g.ij(k).1)));
        let route = smooth(&walk, &cells);
        let pts = &route.points;
        assert_eq!(route.nodes.len(), pts.len());
        assert!(pts.len() >= 3 && pts.len() < 8, "{pts:?}");
        for (w, n) in pts.windows(2).zip(route.nodes.windows(2)) {
            assert_eq!(walk.walk_segment(n[0], w[0], w[1], |k| walk.walkable[k]), Some(n[1]));
        }
        let len = polyline_length(pts);
        assert!(len > dist2(pts[0], pts[pts.len() - 1]) + 0.3 && len < 3.2, "{len}");
        let rs = resample(pts, 4);
        assert_eq!(rs[0], pts[0]);
        assert_eq!(rs[3], pts[pts.len() - 1]);
        let s = project(pts, rs[1], 0.0, len);
        assert!((s - len / 3.0).abs() < 1e-6);
    }
}
