//! Procedural floor plans: a hallway (or foyer) across the building with one or two rows of
//! rooms on either side, every room opening onto it through a doorway (some open-plan rooms
//! through a wide opening), some neighbouring rooms joined by a door too. Each room owns a
//! one-cell wall ring (so walls between rooms are 0.1 m thick and each side carries its own
//! room's wall id); the building has an extra outer ring. Doorways keep a lintel above 2.1 m.
//! Furniture never enters a doorway's approach zone and is taken out again if it would cut the
//! walkable network.
//!
//! A two-floor building has the same room rectangles on both floors (own names, doors and
//! furniture), its upper floor `FLOOR_TO_FLOOR_M` above the lower. The first room of the top
//! row is a stair room: a straight stair of `STEPS` risers (each within the agent's climb)
//! along its back wall climbs towards +X from a bottom landing to the floor above, where its
//! footprint is an open stairwell fenced by a railing except at the top, which opens onto the
//! upper room. Under the upper landing the lower floor is walled off, so the stair's top meets
//! only the floor above.

use crate::furnish::{self, RoomArea};
use crate::grid::{CellRect, Grid};
use crate::palette::{CONNECTOR_NAMES, ROOM_NAMES, STAIRS_REGION};
use crate::rng::{KeyedRng, Purpose};
use crate::scene::{IdsExhausted, Scene};
use crate::walk::Walk;

/// Grid resolution of procedural scenes.
pub(crate) const CELL_M: f64 = 0.05;
/// Empty cells around the building, so that rays and the walkable border stay simple.
const MARGIN_CELLS: usize = 6;
const LINTEL_M: f64 = 2.1;
const WIDE_LINTEL_M: f64 = 2.3;
/// Depth of the zone in front of a doorway that furniture must leave free.
const APPROACH_M: f64 = 1.0;
/// Height of the upper floor of a two-floor building above the lower.
pub(crate) const FLOOR_TO_FLOOR_M: f64 = crate::scene::CEILING_M + crate::scene::SLAB_M;
/// Risers of a stair (0.187 m each) and the going of a tread.
const STEPS: usize = 15;
const TREAD_M: f64 = 0.25;
/// Width of a stair, and of the free floor kept at its bottom and top.
const STAIR_WIDTH_M: f64 = 1.1;
const STAIR_LANDING_M: f64 = 1.0;
/// Width of the stair room (room widths are otherwise 3-4.8 m): a bottom landing, the stair's
/// run and the upper landing fit along it.
const STAIR_ROOM_M: f64 = 6.2;
const RAILING_M: f64 = 1.0;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Room {
    pub level: usize,
    pub region: u16,
    /// The room's cells including its wall ring.
    pub rect: CellRect,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Door {
    pub level: usize,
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
fn layout(rng: &mut KeyedRng, room_scale: f64, stair_room: bool) -> (Vec<CellRect>, CellRect, Vec<CellRect>, usize, usize) {
    let (n_top, n_bottom) = row_counts(rng);
    let widths_m = |rng: &mut KeyedRng, n: usize| (0..n).map(|_| room_scale * rng.range_f64(3.0, 4.8)).collect::<Vec<f64>>();
    let mut top_w = widths_m(rng, n_top);
    if stair_room {
        top_w[0] = top_w[0].max(STAIR_ROOM_M);
    }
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

/// Fills a room's cells of `level` with its region and makes its boundary ring a wall.
fn build_room(scene: &mut Scene, level: usize, rect: CellRect, region: u16) {
    for (i, j) in rect.cells() {
        scene.grid_mut(level).cell_mut(i, j).region = region;
    }
    for (i, j) in rect.cells() {
        if i == rect.i0 || j == rect.j0 || i + 1 == rect.i1 || j + 1 == rect.j1 {
            scene.set_wall(level, i, j, 0.0);
        }
    }
}

/// The building's outer ring: one more wall cell outside every exterior wall, owned by the
/// room it backs.
fn build_outer_ring(scene: &mut Scene, level: usize, building: CellRect) {
    let (i0, j0, i1, j1) = (building.i0 - 1, building.j0 - 1, building.i1 + 1, building.j1 + 1);
    for j in j0..j1 {
        for i in i0..i1 {
            if building.contains(i, j) {
                continue;
            }
            let inner = (i.clamp(building.i0, building.i1 - 1), j.clamp(building.j0, building.j1 - 1));
            let region = scene.grid(level).cell(inner.0, inner.1).region;
            scene.grid_mut(level).cell_mut(i, j).region = region;
            scene.set_wall(level, i, j, 0.0);
        }
    }
}

/// Opens a doorway of `width_m` in the wall between two rooms that share the edge at
/// `edge` (a z index when `along_x`, else an x index), somewhere within `span` (cell range
/// along the wall), and leaves a lintel above it.
#[allow(clippy::too_many_arguments)]
fn open_door(
    scene: &mut Scene,
    level: usize,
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
        scene.set_wall(level, i, j, lintel_m);
    }
    Some(Door { level, rect, along_x })
}

fn is_open_plan(category: &str) -> bool {
    matches!(category, "living room" | "dining room" | "kitchen" | "family room/lounge")
}

/// Doorways: every room onto the hallway, some row neighbours to each other.
fn open_doors(scene: &mut Scene, level: usize, rng: &mut KeyedRng, rooms: &[Room], hall: CellRect, top_count: usize) -> Vec<Door> {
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
        if let Some(d) = open_door(scene, level, rng, true, edge, (r.i0, r.i1), width_m, lintel) {
            doors.push(d);
        }
    }
    for pair in rooms.windows(2) {
        let (a, b) = (pair[0].rect, pair[1].rect);
        // Neighbours in one row share a vertical edge.
        if a.i1 == b.i0 && a.j0 == b.j0 && rng.chance(0.35) {
            let width_m = rng.range_f64(0.9, 1.1);
            if let Some(d) = open_door(scene, level, rng, false, a.i1, (a.j0, a.j1), width_m, LINTEL_M) {
                doors.push(d);
            }
        }
    }
    doors
}

/// A stair of a stair room: its cells (on the lower level) and where it meets each floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Stair {
    /// The treads: x from the bottom (i0) to the top (i1), the width along z.
    pub rect: CellRect,
    /// A cell of free floor at the bottom (lower level) and at the top (upper level).
    pub bottom: (usize, usize),
    pub top: (usize, usize),
}

/// Lays a stair along the back wall of the stair room `room` (a room of the top row, its back
/// wall at j0) on `level`, climbing `FLOOR_TO_FLOOR_M` towards +X; walls off the space under the
/// upper landing.
fn build_stair(scene: &mut Scene, level: usize, room: &Room) -> Result<Stair, IdsExhausted> {
    let r = room.rect;
    let going = cells(TREAD_M);
    let (i0, j0) = (r.i0 + 1 + cells(STAIR_LANDING_M), r.j0 + 1);
    let (i1, j1) = (i0 + going * (STEPS - 1), j0 + cells(STAIR_WIDTH_M));
    let rise = FLOOR_TO_FLOOR_M / STEPS as f64;
    let stairs = scene.add_stairs(room.region, FLOOR_TO_FLOOR_M - rise)?;
    let run_m = (i1 - i0) as f64 * CELL_M;
    for j in j0..j1 {
        for i in i0..i1 {
            let step = (i - i0) / going;
            let c = scene.grid_mut(level).cell_mut(i, j);
            // The walking surface is the line through the nosings' mid-heights.
            c.floor_m = (FLOOR_TO_FLOOR_M * ((i - i0) as f64 + 0.5) * CELL_M / run_m) as f32;
            c.tread_m = (rise * (step + 1) as f64) as f32;
            c.floor_obj = stairs;
        }
        // Under the upper landing.
        for i in i1..r.i1 - 1 {
            scene.set_wall(level, i, j, 0.0);
        }
    }
    let rect = CellRect { i0, j0, i1, j1 };
    let mid = (j0 + j1) / 2;
    Ok(Stair { rect, bottom: (i0 - cells(0.5), mid), top: (i1 + cells(0.5), mid) })
}

/// Opens the stairwell above `stair` on `level` and fences it with a railing, except on the
/// top side.
fn build_stairwell(scene: &mut Scene, level: usize, stair: &Stair, region: u16) -> Result<(), IdsExhausted> {
    let r = stair.rect;
    for (i, j) in r.cells() {
        scene.grid_mut(level).cell_mut(i, j).open = true;
    }
    let front = CellRect { i0: r.i0 - 1, j0: r.j1, i1: r.i1, j1: r.j1 + 1 };
    let end = CellRect { i0: r.i0 - 1, j0: r.j0, i1: r.i0, j1: r.j1 };
    scene.add_furniture(level, "railing", region, front, [0.0, RAILING_M])?;
    scene.add_furniture(level, "railing", region, end, [0.0, RAILING_M])?;
    Ok(())
}

/// Whether the walkable network still joins every doorway and stair end and leaves each room
/// usable.
fn network_ok(scene: &Scene, rooms: &[Room], doors: &[Door], stairs: &[Stair], radius_m: f64, agent_height_m: f64) -> bool {
    let walk = Walk::walkable_only(scene, radius_m, agent_height_m);
    let g = scene.geometry();
    let n = g.len();
    let node = |level: usize, (i, j): (usize, usize)| level * n + g.idx(i, j);
    let mut ends: Vec<usize> = doors.iter().map(|d| node(d.level, d.centre())).collect();
    for s in stairs {
        ends.push(node(0, s.bottom));
        ends.push(node(1, s.top));
    }
    let Some(&seed) = ends.first() else {
        return true;
    };
    if !walk.walkable[seed] {
        return false;
    }
    let reached = flood(&walk, seed);
    if !ends.iter().all(|&e| reached[e]) {
        return false;
    }
    // Each room keeps at least a third of its floor reachable.
    rooms.iter().all(|room| {
        let total = room.rect.cells().count();
        let ok = room.rect.cells().filter(|&(i, j)| reached[node(room.level, (i, j))]).count();
        3 * ok >= total
    })
}

/// Nodes 8-connected to `seed` through walkable nodes on continuing surfaces.
pub(crate) fn flood(walk: &Walk, seed: usize) -> Vec<bool> {
    let g = &walk.grid;
    let mut seen = vec![false; walk.walkable.len()];
    if !walk.walkable[seed] {
        return seen;
    }
    let mut stack = vec![seed];
    seen[seed] = true;
    while let Some(k) = stack.pop() {
        let (i, j) = g.ij(walk.cell_of(k));
        for (a, b) in g.neighbours8(i, j) {
            if let Some(m) = walk.continue_to(k, g.idx(a, b)) {
                if !seen[m] {
                    seen[m] = true;
                    stack.push(m);
                }
            }
        }
    }
    seen
}

/// Generates scene `scene_index` of a synthetic bundle with one or two floors.
pub(crate) fn generate(
    name: &str,
    seed: u64,
    scene_index: u64,
    radius_m: f64,
    agent_height_m: f64,
    room_scale: f64,
    floors: usize,
) -> Result<Scene, IdsExhausted> {
    build(name, seed, scene_index, radius_m, agent_height_m, room_scale, floors).map(|b| b.scene)
}

/// A generated scene with its rooms, doorways and stairs (the tests check the last three).
#[cfg_attr(not(test), allow(dead_code))]
struct Building {
    scene: Scene,
    rooms: Vec<Room>,
    doors: Vec<Door>,
    stairs: Vec<Stair>,
}

/// One floor's rooms (level `level`, the hallway last) and doors, from its own stream of draws.
#[allow(clippy::too_many_arguments)]
fn build_floor(
    scene: &mut Scene,
    level: usize,
    rng: &mut KeyedRng,
    top: &[CellRect],
    hall: CellRect,
    bottom: &[CellRect],
    stair_room: bool,
) -> Result<(Vec<Room>, Vec<Door>), IdsExhausted> {
    let mut names: Vec<&str> = ROOM_NAMES.to_vec();
    rng.shuffle(&mut names);
    let hall_name = if rng.chance(0.7) { CONNECTOR_NAMES[0] } else { CONNECTOR_NAMES[1] };
    let mut rooms = Vec::new();
    for (k, rect) in top.iter().chain(bottom).enumerate() {
        let category = if stair_room && k == 0 { STAIRS_REGION } else { names[k % names.len()] };
        let region = scene.add_region(category, level)?;
        build_room(scene, level, *rect, region);
        rooms.push(Room { level, region, rect: *rect });
    }
    let hall_region = scene.add_region(hall_name, level)?;
    build_room(scene, level, hall, hall_region);
    let building = CellRect { i0: hall.i0, j0: top[0].j0, i1: hall.i1, j1: bottom[0].j1 };
    build_outer_ring(scene, level, building);
    let doors = open_doors(scene, level, rng, &rooms, hall, top.len());
    rooms.push(Room { level, region: hall_region, rect: hall });
    Ok((rooms, doors))
}

fn build(
    name: &str,
    seed: u64,
    scene_index: u64,
    radius_m: f64,
    agent_height_m: f64,
    room_scale: f64,
    floors: usize,
) -> Result<Building, IdsExhausted> {
    let two_floors = floors > 1;
    let mut rng = KeyedRng::new(seed, scene_index, 0, Purpose::FloorPlan);
    let (top, hall, bottom, nx, nz) = layout(&mut rng, room_scale, two_floors);
    // Whole-cell offsets keep grid corners identical however the scene is placed.
    let origin_x = -((nx / 2 + rng.below(40)) as f64) * CELL_M;
    let origin_z = -((nz / 2 + rng.below(40)) as f64) * CELL_M;
    let mut scene = Scene::new(name, Grid::new(nx, nz, origin_x, origin_z, CELL_M), 0.0);
    let (mut rooms, mut doors) = build_floor(&mut scene, 0, &mut rng, &top, hall, &bottom, two_floors)?;
    let mut stairs = Vec::new();
    if two_floors {
        let stair = build_stair(&mut scene, 0, &rooms[0])?;
        let upper = scene.add_level(FLOOR_TO_FLOOR_M);
        let mut upper_rng = KeyedRng::new(seed, scene_index, upper as u64, Purpose::FloorPlan);
        let (upper_rooms, upper_doors) = build_floor(&mut scene, upper, &mut upper_rng, &top, hall, &bottom, false)?;
        build_stairwell(&mut scene, upper, &stair, upper_rooms[0].region)?;
        rooms.extend(upper_rooms);
        doors.extend(upper_doors);
        stairs.push(stair);
    }
    furnish_all(&mut scene, &rooms, &doors, &stairs, seed, scene_index, radius_m, agent_height_m)?;
    Ok(Building { scene, rooms, doors, stairs })
}

/// Cells furniture must leave free on each level: doorway approaches, and the stairs with a
/// landing's depth before the bottom and after the top.
fn keep_out_zones(g: &Grid, levels: usize, doors: &[Door], stairs: &[Stair]) -> Vec<Vec<bool>> {
    let mut keep_out = vec![vec![false; g.len()]; levels];
    for d in doors {
        for (i, j) in d.approach(cells(APPROACH_M), 2, g).cells() {
            keep_out[d.level][g.idx(i, j)] = true;
        }
    }
    let reach = cells(STAIR_LANDING_M);
    for s in stairs {
        let r = s.rect;
        let zone = CellRect { i0: r.i0.saturating_sub(reach), j0: r.j0, i1: (r.i1 + reach).min(g.nx), j1: (r.j1 + reach).min(g.nz) };
        for zone_cells in keep_out.iter_mut().take(2) {
            for (i, j) in zone.cells() {
                zone_cells[g.idx(i, j)] = true;
            }
        }
    }
    keep_out
}

/// Furnishes every room, keeping doorway approaches and stairs clear and the network
/// connected.
#[allow(clippy::too_many_arguments)]
fn furnish_all(
    scene: &mut Scene,
    rooms: &[Room],
    doors: &[Door],
    stairs: &[Stair],
    seed: u64,
    scene_index: u64,
    radius_m: f64,
    agent_height_m: f64,
) -> Result<(), IdsExhausted> {
    let g = scene.geometry().clone();
    let keep_out = keep_out_zones(&g, scene.levels.len(), doors, stairs);
    for (k, room) in rooms.iter().enumerate() {
        let mut rng = KeyedRng::new(seed, scene_index, k as u64, Purpose::Furniture);
        let r = room.rect;
        let interior: Vec<(usize, usize)> = CellRect { i0: r.i0 + 1, j0: r.j0 + 1, i1: r.i1 - 1, j1: r.j1 - 1 }.cells().collect();
        // Free-standing items keep 0.7 m from the walls.
        let m = cells(0.7);
        let free_anchors: Vec<(usize, usize)> =
            interior.iter().copied().filter(|&(i, j)| i >= r.i0 + m && i + m < r.i1 && j >= r.j0 + m && j + m < r.j1).collect();
        let category = scene.region(room.region).map(|x| x.category.clone()).unwrap_or_default();
        let zone = &keep_out[room.level];
        let allowed = |i: usize, j: usize| !zone[j * g.nx + i];
        let area = RoomArea { level: room.level, region: room.region, allowed: &allowed, free_anchors: &free_anchors };
        let mut accept = |s: &Scene| network_ok(s, rooms, doors, stairs, radius_m, agent_height_m);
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
            let b = build("s", 11, scene_index, 0.18, 1.5, 1.0, 1).unwrap();
            let again = generate("s", 11, scene_index, 0.18, 1.5, 1.0, 1).unwrap();
            assert_eq!(b.scene.grid(0).cells, again.grid(0).cells);
            assert!((3..=6).contains(&b.scene.regions.len()));
            assert!(network_ok(&b.scene, &b.rooms, &b.doors, &[], 0.18, 1.5));
            assert!(b.doors.len() + 1 >= b.rooms.len(), "every room has a door");
            let furniture: Vec<_> = b.scene.objects.iter().filter(|o| o.kind == ObjectKind::Furniture).collect();
            assert!(furniture.len() >= 2 * b.rooms.len(), "{} items", furniture.len());
            assert!(furniture.iter().all(|o| crate::palette::ALLOWED_OBJECT_CATEGORIES.contains(&o.category.as_str())));
            b.scene.semantics().validate().unwrap();
        }
        let a = generate("s", 11, 0, 0.18, 1.5, 1.0, 1).unwrap();
        let b = generate("s", 12, 0, 0.18, 1.5, 1.0, 1).unwrap();
        assert_ne!(a.grid(0).cells, b.grid(0).cells);
    }

    #[test]
    fn two_floors_are_joined_by_a_walkable_stair_within_the_agents_climb() {
        for scene_index in 0..3 {
            let b = build("s", 5, scene_index, 0.18, 1.5, 1.0, 2).unwrap();
            let s = &b.scene;
            assert_eq!(s.levels.len(), 2);
            assert_eq!(s.levels[1].floor_y, FLOOR_TO_FLOOR_M);
            let stair = b.stairs[0];
            let g = s.grid(0);
            // Risers within the climb; the treads climb to one riser below the upper floor.
            for j in stair.rect.j0..stair.rect.j1 {
                let mut prev = 0.0f32;
                for i in stair.rect.i0..stair.rect.i1 {
                    let t = g.cell(i, j).tread_m;
                    assert!(t >= prev && t - prev <= 0.2, "riser {} at ({i}, {j})", t - prev);
                    prev = t;
                }
                assert!((FLOOR_TO_FLOOR_M as f32 - prev) <= 0.2);
            }
            // The stairwell is open above the treads.
            assert!(stair.rect.cells().all(|(i, j)| s.grid(1).cell(i, j).open));
            assert!(network_ok(s, &b.rooms, &b.doors, &b.stairs, 0.18, 1.5));
            // Walking from the bottom landing reaches the upper landing over the stair.
            let walk = Walk::new(s, 0.18, 1.5);
            let n = g.len();
            let from = g.idx(stair.bottom.0, stair.bottom.1);
            let to = n + g.idx(stair.top.0, stair.top.1);
            let reached = flood(&walk, from);
            assert!(reached[to]);
            assert!(stair.rect.cells().any(|(i, j)| walk.walkable[g.idx(i, j)]));
            s.semantics().validate().unwrap();
        }
    }
}
