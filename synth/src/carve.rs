//! Scenes carved around real episodes: free space is a corridor along every served episode's
//! ground-truth location polyline and reference path, plus a room around each reference point
//! (points closer than `SEED_MERGE_M` share a room). Each free cell belongs to the room of its
//! nearest seed; rooms are separated by walls except where the corridor crosses (those
//! crossings are the doorways); everything around the free space is wall, the rest outside.
//! Furniture goes into the rooms but never into the corridor, so every ground-truth location
//! stays walkable with the agent radius.

use crate::furnish::{self, RoomArea};
use crate::grid::{CellRect, Grid};
use crate::palette::{CONNECTOR_NAMES, ROOM_NAMES};
use crate::rng::{key_of_str, KeyedRng, Purpose};
use crate::scene::{IdsExhausted, Scene};

pub(crate) const CELL_M: f64 = 0.05;
/// Grid margin around the paths: more than a room reaches from its seed (4 m), so rooms and
/// their outer walls fit inside the grid.
const MARGIN_M: f64 = 4.5;
/// Rooms stop this many cells short of the grid border whatever the margin, so the outer
/// walls always close the scene (no ray may leave the grid).
const BORDER_CELLS: usize = 4;
const SEED_MERGE_M: f64 = 2.5;
/// Corridor half-width range (the corridor is 1.2-1.6 m wide).
const HALF_WIDTH_M: (f64, f64) = (0.6, 0.8);
/// Room side length range.
const ROOM_M: (f64, f64) = (3.0, 5.0);
/// Free floor around every GT location (agent radius 0.18 m plus a margin).
const POINT_CLEARANCE_M: f64 = 0.45;
/// Outer walls are this many cells thick.
const OUTER_WALL_CELLS: isize = 2;

/// What to carve for one scan, world XZ.
pub(crate) struct CarveInput {
    /// Smoothed GT location polylines and the reference paths of the scan's served episodes:
    /// the corridor's centre lines (smoothed, so the corridor walls do not follow every wiggle
    /// of the logged locations).
    pub polylines: Vec<Vec<[f64; 2]>>,
    /// Every GT location: each keeps at least `POINT_CLEARANCE_M` of free floor around it
    /// whatever the smoothing did.
    pub points: Vec<[f64; 2]>,
    /// Every reference point, in episode order: the room seeds.
    pub ref_points: Vec<[f64; 2]>,
}

/// The seeds: reference points, each dropped when within `SEED_MERGE_M` of an earlier one.
fn seeds(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut out: Vec<[f64; 2]> = Vec::new();
    for p in points {
        if out.iter().all(|s| crate::path::dist2(*s, *p) >= SEED_MERGE_M) {
            out.push(*p);
        }
    }
    out
}

/// A grid covering every point with `MARGIN_M` around, corners on whole multiples of the cell
/// size (so the navmesh vertices are exact and stable).
fn grid_around(input: &CarveInput) -> Grid {
    let all = input.polylines.iter().flatten().chain(&input.ref_points);
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in all {
        lo = [lo[0].min(p[0]), lo[1].min(p[1])];
        hi = [hi[0].max(p[0]), hi[1].max(p[1])];
    }
    let ox = ((lo[0] - MARGIN_M) / CELL_M).floor();
    let oz = ((lo[1] - MARGIN_M) / CELL_M).floor();
    let nx = (((hi[0] + MARGIN_M) / CELL_M).ceil() - ox) as usize;
    let nz = (((hi[1] + MARGIN_M) / CELL_M).ceil() - oz) as usize;
    Grid::new(nx, nz, ox * CELL_M, oz * CELL_M, CELL_M)
}

/// Cells within `half_width_m` of any polyline (a single point counts as a disk).
fn corridor_mask(grid: &Grid, polylines: &[Vec<[f64; 2]>], half_width_m: f64) -> Vec<bool> {
    let mut mask = vec![false; grid.len()];
    for line in polylines {
        let segments: Vec<([f64; 2], [f64; 2])> =
            if line.len() == 1 { vec![(line[0], line[0])] } else { line.windows(2).map(|w| (w[0], w[1])).collect() };
        for (a, b) in segments {
            for (i, j) in grid.cells_near_segment(a, b, half_width_m) {
                mask[grid.idx(i, j)] = true;
            }
        }
    }
    mask
}

/// A room rectangle around a seed, containing it at least 1 m from every side.
fn room_rect(grid: &Grid, seed: [f64; 2], rng: &mut KeyedRng) -> CellRect {
    let (w, d) = (rng.range_f64(ROOM_M.0, ROOM_M.1), rng.range_f64(ROOM_M.0, ROOM_M.1));
    let x0 = seed[0] - rng.range_f64(1.0, w - 1.0);
    let z0 = seed[1] - rng.range_f64(1.0, d - 1.0);
    let to_cell = |v: f64, o: f64, n: usize| (((v - o) / grid.cell_m).round().max(0.0) as usize).clamp(BORDER_CELLS, n - BORDER_CELLS);
    CellRect {
        i0: to_cell(x0, grid.origin_x, grid.nx),
        j0: to_cell(z0, grid.origin_z, grid.nz),
        i1: to_cell(x0 + w, grid.origin_x, grid.nx),
        j1: to_cell(z0 + d, grid.origin_z, grid.nz),
    }
}

fn nearest_seed(p: [f64; 2], seeds: &[[f64; 2]]) -> usize {
    seeds.iter().enumerate().map(|(k, s)| (crate::path::dist2(p, *s), k)).min_by(|a, b| a.0.total_cmp(&b.0)).map_or(0, |(_, k)| k)
}

/// Carves the scene of one scan at floor height `floor_y`.
pub(crate) fn carve(name: &str, floor_y: f64, input: &CarveInput, seed: u64, agent_height_m: f64) -> Result<Scene, IdsExhausted> {
    let scan_key = key_of_str(name);
    let mut rng = KeyedRng::new(seed, scan_key, 0, Purpose::CarveRooms);
    let grid = grid_around(input);
    let half_width_m = rng.range_f64(HALF_WIDTH_M.0, HALF_WIDTH_M.1);
    let mut corridor = corridor_mask(&grid, &input.polylines, half_width_m);
    let disks: Vec<Vec<[f64; 2]>> = input.points.iter().map(|p| vec![*p]).collect();
    for (c, d) in corridor.iter_mut().zip(corridor_mask(&grid, &disks, POINT_CLEARANCE_M)) {
        *c |= d;
    }
    let seeds = seeds(&input.ref_points);
    let rooms: Vec<CellRect> = seeds.iter().map(|s| room_rect(&grid, *s, &mut rng)).collect();
    let mut free = corridor.clone();
    for r in &rooms {
        for (i, j) in r.cells() {
            free[grid.idx(i, j)] = true;
        }
    }
    let mut scene = Scene::new(name, grid, floor_y);
    let mut names_rng = KeyedRng::new(seed, scan_key, 0, Purpose::RegionNames);
    let names: Vec<&str> = ROOM_NAMES.iter().chain(&CONNECTOR_NAMES).copied().collect();
    let mut region_ids = Vec::with_capacity(seeds.len());
    for _ in &seeds {
        let category = names_rng.pick(&names).copied().unwrap_or("hallway");
        region_ids.push(scene.add_region(category, 0)?);
    }
    assign_regions(&mut scene, &free, &seeds, &region_ids);
    build_outer_walls(&mut scene, &free);
    build_region_walls(&mut scene, &free, &corridor);
    furnish(&mut scene, &rooms, &region_ids, &corridor, seed, scan_key, agent_height_m)?;
    Ok(scene)
}

fn assign_regions(scene: &mut Scene, free: &[bool], seeds: &[[f64; 2]], region_ids: &[u16]) {
    for j in 0..scene.grid(0).nz {
        for i in 0..scene.grid(0).nx {
            if free[scene.grid(0).idx(i, j)] {
                let c = scene.grid(0).centre(i, j);
                scene.grid_mut(0).cell_mut(i, j).region = region_ids[nearest_seed(c, seeds)];
            }
        }
    }
}

/// Non-free cells within `OUTER_WALL_CELLS` of free space become wall of the first free
/// cell (row-major) that reaches them.
fn build_outer_walls(scene: &mut Scene, free: &[bool]) {
    let (nx, nz) = (scene.grid(0).nx as isize, scene.grid(0).nz as isize);
    for j in 0..nz {
        for i in 0..nx {
            let k = (j * nx + i) as usize;
            if !free[k] {
                continue;
            }
            let region = scene.grid(0).cells[k].region;
            for dj in -OUTER_WALL_CELLS..=OUTER_WALL_CELLS {
                for di in -OUTER_WALL_CELLS..=OUTER_WALL_CELLS {
                    let (a, b) = (i + di, j + dj);
                    if a < 0 || b < 0 || a >= nx || b >= nz {
                        continue;
                    }
                    let n = (b * nx + a) as usize;
                    if !free[n] && scene.grid(0).cells[n].region == 0 {
                        scene.grid_mut(0).cells[n].region = region;
                        scene.set_wall(0, a as usize, b as usize, 0.0);
                    }
                }
            }
        }
    }
}

/// Walls between rooms: a free cell outside the corridor next to a free cell of another room
/// becomes its room's wall (both sides do, so the wall is two cells thick).
fn build_region_walls(scene: &mut Scene, free: &[bool], corridor: &[bool]) {
    let g = scene.grid(0);
    let mut walls = Vec::new();
    for j in 0..g.nz {
        for i in 0..g.nx {
            let k = g.idx(i, j);
            if !free[k] || corridor[k] {
                continue;
            }
            let r = g.cells[k].region;
            let boundary = [(0isize, -1isize), (0, 1), (-1, 0), (1, 0)].iter().any(|&(di, dj)| {
                let (a, b) = (i as isize + di, j as isize + dj);
                a >= 0 && b >= 0 && (a as usize) < g.nx && (b as usize) < g.nz && {
                    let n = g.idx(a as usize, b as usize);
                    free[n] && g.cells[n].region != r
                }
            });
            if boundary {
                walls.push((i, j));
            }
        }
    }
    for (i, j) in walls {
        scene.set_wall(0, i, j, 0.0);
    }
}

/// Furnishes each room inside its rectangle, outside the corridor grown by one cell.
fn furnish(
    scene: &mut Scene,
    rooms: &[CellRect],
    region_ids: &[u16],
    corridor: &[bool],
    seed: u64,
    scan_key: u64,
    agent_height_m: f64,
) -> Result<(), IdsExhausted> {
    let g = scene.grid(0).clone();
    let mut keep_out = corridor.to_vec();
    for j in 0..g.nz {
        for i in 0..g.nx {
            if corridor[g.idx(i, j)] {
                for (a, b) in g.neighbours8(i, j) {
                    keep_out[g.idx(a, b)] = true;
                }
            }
        }
    }
    let allowed = |i: usize, j: usize| !keep_out[j * g.nx + i];
    for (k, (rect, &region)) in rooms.iter().zip(region_ids).enumerate() {
        let mut rng = KeyedRng::new(seed, scan_key, k as u64, Purpose::CarveFurniture);
        let cells: Vec<(usize, usize)> = rect.cells().filter(|&(i, j)| g.cell(i, j).region == region).collect();
        let category = scene.region(region).map(|r| r.category.clone()).unwrap_or_default();
        let area = RoomArea { level: 0, region, allowed: &allowed, free_anchors: &cells };
        // The corridor is kept out, so no item can block the path: accept every item.
        furnish::furnish_room(scene, &category, &cells, &area, &mut rng, &mut |_| true, agent_height_m)?;
    }
    Ok(())
}

/// A polyline smoothed by a moving average over `half_window` points each side (ends kept).
pub(crate) fn smooth_polyline(points: &[[f64; 2]], half_window: usize) -> Vec<[f64; 2]> {
    let n = points.len();
    (0..n)
        .map(|k| {
            if k == 0 || k + 1 == n {
                return points[k];
            }
            let (lo, hi) = (k.saturating_sub(half_window), (k + half_window).min(n - 1));
            let m = (hi - lo + 1) as f64;
            let sum = points[lo..=hi].iter().fold([0.0, 0.0], |a, p| [a[0] + p[0], a[1] + p[1]]);
            [sum[0] / m, sum[1] / m]
        })
        .collect()
}

/// Distance from a point to the nearest polyline of the input (for tests and checks).
#[cfg(test)]
pub(crate) fn distance_to_paths(input: &CarveInput, p: [f64; 2]) -> f64 {
    input
        .polylines
        .iter()
        .flat_map(|l| if l.len() == 1 { vec![(l[0], l[0])] } else { l.windows(2).map(|w| (w[0], w[1])).collect() })
        .map(|(a, b)| crate::grid::point_segment_distance(p, a, b))
        .fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::walk::Walk;

    #[test]
    fn carved_paths_stay_walkable_and_rooms_are_furnished() {
        let line: Vec<[f64; 2]> = (0..30).map(|k| [10.0 + 0.25 * k as f64, -3.0 + 0.1 * k as f64]).collect();
        let refs = vec![line[0], line[10], line[20], line[29]];
        let input = CarveInput { polylines: vec![line.clone(), refs.clone()], points: line.clone(), ref_points: refs };
        let scene = carve("scanA", 0.17, &input, 3, 1.5).unwrap();
        let walk = Walk::new(&scene, 0.18, 1.5);
        for p in &line {
            let k = scene.grid(0).idx_at(p[0], p[1]).unwrap();
            assert!(walk.walkable[k], "{p:?}");
            assert_ne!(scene.grid(0).cells[k].region, 0);
        }
        assert!(scene.regions.len() >= 2);
        let furniture = scene.objects.iter().filter(|o| o.kind == crate::scene::ObjectKind::Furniture).count();
        assert!(furniture >= 3, "{furniture}");
        // No solid lies within the corridor.
        for j in 0..scene.grid(0).nz {
            for i in 0..scene.grid(0).nx {
                if scene.grid(0).cell(i, j).solid != 0 {
                    assert!(distance_to_paths(&input, scene.grid(0).centre(i, j)) > 0.55);
                }
            }
        }
        scene.semantics().validate().unwrap();
        let again = carve("scanA", 0.17, &input, 3, 1.5).unwrap();
        assert_eq!(again.grid(0).cells, scene.grid(0).cells);
    }
}
