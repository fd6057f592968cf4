//! Procedural floor plans: a hallway (or foyer) across the building with one or two rows of
//! rooms on either side, every room opening onto it through a doorway (some open-plan rooms
//! through a wide opening), some neighbouring rooms joined by a door too. Each room owns a
//! one-cell wall ring (so walls between rooms are 0.1 m thick and each side carries its own
//! room's wall id); the building has an extra outer ring. Doorways keep a lintel above 2.1 m.
//! Furniture never enters a doorway's approach zone and is taken out again if it would cut the
//! walkable network.

use crate::furnish::{self, RoomArea};
use crate::grid::{CellRect, Grid};
use crate::palette::{CONNECTOR_NAMES, ROOM_NAMES};
use crate::rng::{KeyedRng, Purpose};
use crate::scene::{IdsExhausted, Scene};
use crate::walk;

/// Grid resolution of procedural scenes.
pub(crate) const CELL_M: f64 = 0.05;
/// Empty cells around the building, so that rays and the walkable border stay simple.
const MARGIN_CELLS: usize = 6;
const LINTEL_M: f64 = 2.1;
const WIDE_LINTEL_M: f64 = 2.3;
/// Depth of the zone in front of a doorway that furniture must leave free.
const APPROACH_M: f64 = 1.0;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Room {
    pub region: u16,
    /// The room's cells including its wall ring.
    pub rect: CellRect,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Door {
    /// The opening: the cells of both wall rings it cuts.
    pub rect: CellRect,
    /// Whether the wall it cuts runs along X (the doorway is crossed along Z).
    pub along_x: bool,
}

impl Door {
    pub(crate) fn centre(&self) -> (usize, usize) {
        ((self.rect.i0 + self.rect.i1) / 2, (self.rect.j0 + self.rect.j1) / 2)
    }

    fn approach(&self, reach: usize, side: usize, grid: &Grid) -> CellRect {
        let r = self.rect;
        let (i0, j0, i1, j1) = if self.along_x {
            (r.i0.saturating_sub(side), r.j0.saturating_sub(reach), r.i1 + side, r.j1 + reach)
        } else {
            (r.i0.saturating_sub(reach), r.j0.saturating_sub(side), r.i1 + reach, r.j1 + side)
        };
        CellRect { i0, j0, i1: i1.min(grid.nx), j1: j1.min(grid.nz) }
    }
}

fn cells(m: f64) -> usize {
    (m / CELL_M).round() as usize
}

/// Splits `total` cells into parts proportional to `weights` (exact sum).
fn partition(total: usize, weights: &[f64]) -> Vec<usize> {
    let sum: f64 = weights.iter().sum();
    let mut acc = 0.0;
    let mut prev = 0usize;
    weights
        .iter()
        .map(|w| {
            acc += w;
            let edge = ((acc / sum) * total as f64).round() as usize;
            let part = edge - prev;
            prev = edge;
            part
        })
        .collect()
}

/// Room counts of the two rows: never more than one apart, 2 to 5 rooms in all.
fn row_counts(rng: &mut KeyedRng) -> (usize, usize) {
    const OPTIONS: [(usize, usize); 6] = [(1, 1), (1, 2), (2, 1), (2, 2), (2, 3), (3, 2)];
    OPTIONS[rng.below(OPTIONS.len())]
}

/// Lays out the room rectangles: (top row, hallway, bottom row) in cells, and the grid size.
fn layout(rng: &mut KeyedRng, room_scale: f64) -> (Vec<CellRect>, CellRect, Vec<CellRect>, usize, usize) {
    let (n_top, n_bottom) = row_counts(rng);
    let widths_m = |rng: &mut KeyedRng, n: usize| (0..n).map(|_| room_scale * rng.range_f64(3.0, 4.8)).collect::<Vec<f64>>();
    let top_w = widths_m(rng, n_top);
    let bottom_w = widths_m(rng, n_bottom);
    let width = cells(top_w.iter().sum::<f64>().max(bottom_w.iter().sum::<f64>()));
    let (d_top, d_hall, d_bottom) =
        (cells(room_scale * rng.range_f64(3.2, 4.6)), cells(rng.range_f64(1.5, 2.1)), cells(room_scale * rng.range_f64(3.2, 4.6)));
    let (x0, z0) = (MARGIN_CELLS, MARGIN_CELLS);
    let row = |parts: Vec<usize>, j0: usize, j1: usize| {
        let mut i = x0;
        parts
            .into_iter()
            .map(|w| {
                let r = CellRect { i0: i, j0, i1: i + w, j1 };
                i += w;
                r
            })
            .collect::<Vec<_>>()
    };
    let top = row(partition(width, &top_w), z0, z0 + d_top);
    let hall = CellRect { i0: x0, j0: z0 + d_top, i1: x0 + width, j1: z0 + d_top + d_hall };
    let bottom = row(partition(width, &bottom_w), hall.j1, hall.j1 + d_bottom);
    (top, hall, bottom, width + 2 * MARGIN_CELLS, d_top + d_hall + d_bottom + 2 * MARGIN_CELLS)
}

/// Fills a room's cells with its region and makes its boundary ring a wall.
fn build_room(scene: &mut Scene, rect: CellRect, region: u16) {
    for (i, j) in rect.cells() {
        scene.grid.cell_mut(i, j).region = region;
    }
    for (i, j) in rect.cells() {
        if i == rect.i0 || j == rect.j0 || i + 1 == rect.i1 || j + 1 == rect.j1 {
            scene.set_wall(i, j, 0.0);
        }
    }
}

/// The building's outer ring: one more wall cell outside every exterior wall, owned by the
/// room it backs.
fn build_outer_ring(scene: &mut Scene, building: CellRect) {
    let (i0, j0, i1, j1) = (building.i0 - 1, building.j0 - 1, building.i1 + 1, building.j1 + 1);
    for j in j0..j1 {
        for i in i0..i1 {
            if building.contains(i, j) {
                continue;
            }
            let inner = (i.clamp(building.i0, building.i1 - 1), j.clamp(building.j0, building.j1 - 1));
            let region = scene.grid.cell(inner.0, inner.1).region;
            scene.grid.cell_mut(i, j).region = region;
            scene.set_wall(i, j, 0.0);
        }
    }
}

/// Opens a doorway of `width_m` in the wall between two rooms that share the edge at
/// `edge` (a z index when `along_x`, else an x index), somewhere within `span` (cell range
/// along the wall), and leaves a lintel above it.
fn open_door(
    scene: &mut Scene,
    rng: &mut KeyedRng,
    along_x: bool,
    edge: usize,
    span: (usize, usize),
    width_m: f64,
    lintel_m: f64,
) -> Option<Door> {
    // Keep 0.3 m of wall beside the doorway so it reads as a door, not a missing corner.
    let keep = 1 + cells(0.3);
    let width = cells(width_m);
    let lo = span.0 + keep;
    let hi = span.1.checked_sub(keep + width)?;
    if hi < lo {
        return None;
    }
    let start = rng.range_usize(lo, hi);
    let rect = if along_x {
        CellRect { i0: start, j0: edge - 1, i1: start + width, j1: edge + 1 }
    } else {
        CellRect { i0: edge - 1, j0: start, i1: edge + 1, j1: start + width }
    };
    for (i, j) in rect.cells() {
        scene.set_wall(i, j, lintel_m);
    }
    Some(Door { rect, along_x })
}

fn is_open_plan(category: &str) -> bool {
    matches!(category, "living room" | "dining room" | "kitchen" | "family room/lounge")
}

/// Doorways: every room onto the hallway, some row neighbours to each other.
fn open_doors(scene: &mut Scene, rng: &mut KeyedRng, rooms: &[Room], hall: CellRect, top_count: usize) -> Vec<Door> {
    let mut doors = Vec::new();
    for (k, room) in rooms.iter().enumerate() {
        let r = room.rect;
        let category = scene.region(room.region).map(|x| x.category.clone()).unwrap_or_default();
        let wide = is_open_plan(&category) && rng.chance(0.5);
        let (width_m, lintel) = if wide {
            (rng.range_f64(1.8, 2.4).min(r.width() as f64 * CELL_M - 1.0), WIDE_LINTEL_M)
        } else {
            (rng.range_f64(0.9, 1.2), LINTEL_M)
        };
        let edge = if k < top_count { hall.j0 } else { hall.j1 };
        if let Some(d) = open_door(scene, rng, true, edge, (r.i0, r.i1), width_m, lintel) {
            doors.push(d);
        }
    }
    for pair in rooms.windows(2) {
        let (a, b) = (pair[0].rect, pair[1].rect);
        // Neighbours in one row share a vertical edge.
        if a.i1 == b.i0 && a.j0 == b.j0 && rng.chance(0.35) {
            let width_m = rng.range_f64(0.9, 1.1);
            if let Some(d) = open_door(scene, rng, false, a.i1, (a.j0, a.j1), width_m, LINTEL_M) {
                doors.push(d);
            }
        }
    }
    doors
}

/// Whether the walkable network still joins every doorway and leaves each room usable.
fn network_ok(scene: &Scene, rooms: &[Room], doors: &[Door], radius_m: f64, agent_height_m: f64) -> bool {
    let walkable = walk::walkable_mask(&scene.grid, radius_m, agent_height_m);
    let g = &scene.grid;
    let Some(first) = doors.first() else {
        return true;
    };
    let seed = {
        let (i, j) = first.centre();
        g.idx(i, j)
    };
    if !walkable[seed] {
        return false;
    }
    let reached = flood(g, &walkable, seed);
    if !doors.iter().all(|d| {
        let (i, j) = d.centre();
        reached[g.idx(i, j)]
    }) {
        return false;
    }
    // Each room keeps at least a third of its floor reachable.
    rooms.iter().all(|room| {
        let total = room.rect.cells().count();
        let ok = room.rect.cells().filter(|&(i, j)| reached[g.idx(i, j)]).count();
        3 * ok >= total
    })
}

/// Cells 8-connected to `seed` through `mask`.
pub(crate) fn flood(grid: &Grid, mask: &[bool], seed: usize) -> Vec<bool> {
    let mut seen = vec![false; mask.len()];
    if !mask[seed] {
        return seen;
    }
    let mut stack = vec![seed];
    seen[seed] = true;
    while let Some(k) = stack.pop() {
        let (i, j) = grid.ij(k);
        for (a, b) in grid.neighbours8(i, j) {
            let n = grid.idx(a, b);
            if mask[n] && !seen[n] {
                seen[n] = true;
                stack.push(n);
            }
        }
    }
    seen
}

/// Generates scene `scene_index` of a synthetic bundle.
pub(crate) fn generate(
    name: &str,
    seed: u64,
    scene_index: u64,
    radius_m: f64,
    agent_height_m: f64,
    room_scale: f64,
) -> Result<Scene, IdsExhausted> {
    build(name, seed, scene_index, radius_m, agent_height_m, room_scale).map(|(scene, _, _)| scene)
}

/// A generated scene with its rooms and doorways.
fn build(
    name: &str,
    seed: u64,
    scene_index: u64,
    radius_m: f64,
    agent_height_m: f64,
    room_scale: f64,
) -> Result<(Scene, Vec<Room>, Vec<Door>), IdsExhausted> {
    let mut rng = KeyedRng::new(seed, scene_index, 0, Purpose::FloorPlan);
    let (top, hall, bottom, nx, nz) = layout(&mut rng, room_scale);
    // Whole-cell offsets keep grid corners identical however the scene is placed.
    let origin_x = -((nx / 2 + rng.below(40)) as f64) * CELL_M;
    let origin_z = -((nz / 2 + rng.below(40)) as f64) * CELL_M;
    let mut scene = Scene::new(name, Grid::new(nx, nz, origin_x, origin_z, CELL_M), 0.0);

    let mut names: Vec<&str> = ROOM_NAMES.to_vec();
    rng.shuffle(&mut names);
    let hall_name = if rng.chance(0.7) { CONNECTOR_NAMES[0] } else { CONNECTOR_NAMES[1] };
    let mut rooms = Vec::new();
    for (k, rect) in top.iter().chain(&bottom).enumerate() {
        let region = scene.add_region(names[k % names.len()])?;
        build_room(&mut scene, *rect, region);
        rooms.push(Room { region, rect: *rect });
    }
    let hall_region = scene.add_region(hall_name)?;
    build_room(&mut scene, hall, hall_region);
    let building = CellRect { i0: hall.i0, j0: top[0].j0, i1: hall.i1, j1: bottom[0].j1 };
    build_outer_ring(&mut scene, building);
    let doors = open_doors(&mut scene, &mut rng, &rooms, hall, top.len());
    rooms.push(Room { region: hall_region, rect: hall });

    furnish_all(&mut scene, &rooms, &doors, seed, scene_index, radius_m, agent_height_m)?;
    Ok((scene, rooms, doors))
}

/// Furnishes every room, keeping doorway approaches clear and the network connected.
fn furnish_all(
    scene: &mut Scene,
    rooms: &[Room],
    doors: &[Door],
    seed: u64,
    scene_index: u64,
    radius_m: f64,
    agent_height_m: f64,
) -> Result<(), IdsExhausted> {
    let g = scene.grid.clone();
    let mut keep_out = vec![false; g.len()];
    for d in doors {
        for (i, j) in d.approach(cells(APPROACH_M), 2, &g).cells() {
            keep_out[g.idx(i, j)] = true;
        }
    }
    let allowed = |i: usize, j: usize| !keep_out[j * g.nx + i];
    for (k, room) in rooms.iter().enumerate() {
        let mut rng = KeyedRng::new(seed, scene_index, k as u64, Purpose::Furniture);
        let r = room.rect;
        let interior: Vec<(usize, usize)> = CellRect { i0: r.i0 + 1, j0: r.j0 + 1, i1: r.i1 - 1, j1: r.j1 - 1 }.cells().collect();
        // Free-standing items keep 0.7 m from the walls.
        let m = cells(0.7);
        let free_anchors: Vec<(usize, usize)> =
            interior.iter().copied().filter(|&(i, j)| i >= r.i0 + m && i + m < r.i1 && j >= r.j0 + m && j + m < r.j1).collect();
        let category = scene.region(room.region).map(|x| x.category.clone()).unwrap_or_default();
        let area = RoomArea { region: room.region, allowed: &allowed, free_anchors: &free_anchors };
        let mut accept = |s: &Scene| network_ok(s, rooms, doors, radius_m, agent_height_m);
        furnish::furnish_room(scene, &category, &interior, &area, &mut rng, &mut accept, agent_height_m)?;
    }
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::scene::ObjectKind;

    #[test]
    fn floor_plans_are_connected_furnished_and_deterministic() {
        for scene_index in 0..4 {
            let (scene, rooms, doors) = build("s", 11, scene_index, 0.18, 1.5, 1.0).unwrap();
            let again = generate("s", 11, scene_index, 0.18, 1.5, 1.0).unwrap();
            assert_eq!(scene.grid.cells, again.grid.cells);
            assert!((3..=6).contains(&scene.regions.len()));
            assert!(network_ok(&scene, &rooms, &doors, 0.18, 1.5));
            assert!(doors.len() + 1 >= rooms.len(), "every room has a door");
            let furniture: Vec<_> = scene.objects.iter().filter(|o| o.kind == ObjectKind::Furniture).collect();
            assert!(furniture.len() >= 2 * rooms.len(), "{} items", furniture.len());
            assert!(furniture.iter().all(|o| crate::palette::ALLOWED_OBJECT_CATEGORIES.contains(&o.category.as_str())));
            scene.semantics().validate().unwrap();
        }
        let a = generate("s", 11, 0, 0.18, 1.5, 1.0).unwrap();
        let b = generate("s", 12, 0, 0.18, 1.5, 1.0).unwrap();
        assert_ne!(a.grid.cells, b.grid.cells);
    }
}
