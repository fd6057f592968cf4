//! Furniture: what each kind of room contains (mpcat40 allow-list categories, plausible sizes)
//! and how items are placed: against a wall, hung on a wall, free-standing, or around a table.
//! Placement only ever uses cells the caller allows, so doorways, approach zones and (in
//! real-episode scenes) the corridor along the path stay clear.

use crate::grid::CellRect;
use crate::palette;
use crate::rng::KeyedRng;
use crate::scene::{IdsExhausted, Scene};

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Placement {
    /// Stands on the floor with its back against a wall.
    Wall,
    /// Hangs on a wall between a bottom and a top height (ranges in metres).
    Hung { bottom_m: (f64, f64), top_m: (f64, f64) },
    /// Stands on the floor away from the walls.
    Free,
    /// Stands next to the last table placed in the room (chairs).
    Around,
}

/// One kind of item a room may hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Spec {
    pub category: &'static str,
    /// Size along the wall (or the longer side), metres.
    pub along_m: (f64, f64),
    /// Size away from the wall, metres.
    pub across_m: (f64, f64),
    /// Height of floor-standing items, metres.
    pub height_m: (f64, f64),
    pub placement: Placement,
    /// How many, inclusive range.
    pub count: (usize, usize),
}

const fn spec(
    category: &'static str,
    along_m: (f64, f64),
    across_m: (f64, f64),
    height_m: (f64, f64),
    placement: Placement,
    count: (usize, usize),
) -> Spec {
    Spec { category, along_m, across_m, height_m, placement, count }
}

const PICTURE: Spec =
    spec("picture", (0.6, 1.0), (0.05, 0.05), (0.0, 0.0), Placement::Hung { bottom_m: (1.25, 1.4), top_m: (1.8, 2.0) }, (1, 2));
const MIRROR: Spec =
    spec("mirror", (0.5, 0.8), (0.05, 0.05), (0.0, 0.0), Placement::Hung { bottom_m: (1.0, 1.15), top_m: (1.8, 1.95) }, (1, 1));
const TV: Spec =
    spec("tv_monitor", (1.0, 1.4), (0.1, 0.1), (0.0, 0.0), Placement::Hung { bottom_m: (0.9, 1.0), top_m: (1.5, 1.7) }, (1, 1));
const TOWEL: Spec =
    spec("towel", (0.4, 0.6), (0.05, 0.1), (0.0, 0.0), Placement::Hung { bottom_m: (0.7, 0.8), top_m: (1.3, 1.45) }, (1, 2));
const CURTAIN: Spec =
    spec("curtain", (1.2, 1.8), (0.1, 0.1), (0.0, 0.0), Placement::Hung { bottom_m: (0.1, 0.15), top_m: (2.3, 2.45) }, (0, 1));
const PLANT: Spec = spec("plant", (0.4, 0.55), (0.4, 0.55), (0.8, 1.4), Placement::Wall, (0, 1));
const LAMP: Spec = spec("lighting", (0.4, 0.45), (0.4, 0.45), (1.4, 1.7), Placement::Wall, (0, 1));
const SHELVES: Spec = spec("shelving", (1.0, 1.6), (0.35, 0.45), (1.6, 2.0), Placement::Wall, (1, 1));
const CABINET: Spec = spec("cabinet", (0.8, 1.2), (0.45, 0.6), (0.9, 2.0), Placement::Wall, (1, 1));

const BEDROOM: [Spec; 8] = [
    spec("bed", (1.9, 2.1), (1.4, 1.8), (0.55, 0.65), Placement::Wall, (1, 1)),
    spec("chest_of_drawers", (0.8, 1.2), (0.45, 0.55), (0.8, 1.1), Placement::Wall, (1, 1)),
    LAMP,
    PICTURE,
    CURTAIN,
    PLANT,
    spec("cushion", (0.5, 0.6), (0.5, 0.6), (0.3, 0.4), Placement::Free, (0, 1)),
    CABINET,
];
const BATHROOM: [Spec; 6] = [
    spec("toilet", (0.4, 0.45), (0.65, 0.7), (0.75, 0.8), Placement::Wall, (1, 1)),
    spec("sink", (0.55, 0.7), (0.45, 0.55), (0.85, 0.9), Placement::Wall, (1, 1)),
    spec("bathtub", (1.6, 1.8), (0.75, 0.85), (0.55, 0.6), Placement::Wall, (0, 1)),
    spec("shower", (0.9, 1.0), (0.9, 1.0), (2.0, 2.1), Placement::Wall, (0, 1)),
    MIRROR,
    TOWEL,
];
const KITCHEN: [Spec; 7] = [
    spec("counter", (1.6, 2.4), (0.6, 0.65), (0.9, 0.92), Placement::Wall, (1, 2)),
    spec("appliances", (0.7, 0.8), (0.65, 0.7), (1.7, 1.85), Placement::Wall, (1, 1)),
    spec("sink", (0.6, 0.8), (0.55, 0.6), (0.88, 0.9), Placement::Wall, (1, 1)),
    CABINET,
    spec("table", (1.0, 1.4), (0.7, 0.9), (0.74, 0.76), Placement::Free, (0, 1)),
    spec("stool", (0.35, 0.4), (0.35, 0.4), (0.65, 0.75), Placement::Around, (0, 2)),
    PLANT,
];
const LIVING: [Spec; 10] = [
    spec("sofa", (1.8, 2.3), (0.85, 0.95), (0.8, 0.9), Placement::Wall, (1, 1)),
    spec("table", (0.9, 1.2), (0.5, 0.7), (0.4, 0.5), Placement::Free, (1, 1)),
    TV,
    spec("fireplace", (1.2, 1.6), (0.45, 0.6), (1.0, 1.2), Placement::Wall, (0, 1)),
    SHELVES,
    spec("seating", (0.8, 0.9), (0.8, 0.9), (0.8, 0.9), Placement::Wall, (0, 1)),
    spec("cushion", (0.45, 0.55), (0.45, 0.55), (0.3, 0.4), Placement::Free, (0, 1)),
    PLANT,
    LAMP,
    CURTAIN,
];
const DINING: [Spec; 6] = [
    spec("table", (1.6, 2.0), (0.9, 1.1), (0.74, 0.76), Placement::Free, (1, 1)),
    spec("chair", (0.45, 0.5), (0.45, 0.5), (0.85, 0.95), Placement::Around, (3, 6)),
    CABINET,
    PICTURE,
    PLANT,
    LAMP,
];
const OFFICE: [Spec; 7] = [
    spec("table", (1.2, 1.6), (0.6, 0.8), (0.74, 0.76), Placement::Wall, (1, 1)),
    spec("chair", (0.5, 0.55), (0.5, 0.55), (0.9, 1.0), Placement::Around, (1, 1)),
    SHELVES,
    CABINET,
    TV,
    LAMP,
    PLANT,
];
const HALLWAY: [Spec; 6] = [
    spec("plant", (0.4, 0.5), (0.4, 0.5), (0.9, 1.3), Placement::Wall, (1, 1)),
    PICTURE,
    MIRROR,
    spec("seating", (1.0, 1.3), (0.35, 0.4), (0.45, 0.5), Placement::Wall, (0, 1)),
    spec("railing", (1.2, 2.0), (0.06, 0.08), (0.9, 1.0), Placement::Wall, (0, 1)),
    spec("cabinet", (0.8, 1.0), (0.35, 0.4), (0.85, 0.95), Placement::Wall, (0, 1)),
];
const UTILITY: [Spec; 6] = [
    spec("appliances", (0.6, 0.65), (0.6, 0.65), (0.85, 0.9), Placement::Wall, (1, 2)),
    SHELVES,
    CABINET,
    spec("sink", (0.5, 0.6), (0.45, 0.5), (0.85, 0.9), Placement::Wall, (0, 1)),
    TOWEL,
    spec("stool", (0.35, 0.4), (0.35, 0.4), (0.6, 0.7), Placement::Free, (0, 1)),
];

/// The items a room of an MP3D region category holds, in placement order (big items first).
pub(crate) fn catalogue(region_category: &str) -> &'static [Spec] {
    match palette::region_words(region_category) {
        "bedroom" => &BEDROOM,
        "bathroom" => &BATHROOM,
        "kitchen" => &KITCHEN,
        "living room" | "family room" => &LIVING,
        "dining room" => &DINING,
        "office" => &OFFICE,
        "utility room" => &UTILITY,
        _ => &HALLWAY,
    }
}

/// Which way a wall lies from a cell: 0 = -Z, 1 = +Z, 2 = -X, 3 = +X.
const SIDES: [(isize, isize); 4] = [(0, -1), (0, 1), (-1, 0), (1, 0)];

/// Where one room may receive furniture.
pub(crate) struct RoomArea<'a> {
    pub level: usize,
    pub region: u16,
    /// Whether a cell of this room's free floor may hold an item (false in keep-out zones);
    /// the floor's region and emptiness are checked separately.
    pub allowed: &'a dyn Fn(usize, usize) -> bool,
    /// Candidate cells for free-standing items (e.g. the room's interior away from walls).
    pub free_anchors: &'a [(usize, usize)],
}

fn cells_m(scene: &Scene, m: f64) -> usize {
    ((m / scene.geometry().cell_m).round() as usize).max(1)
}

/// Whether cell (i, j) + (di, dj) of `level` is a full-height wall (so something can stand or
/// hang there).
fn wall_at(scene: &Scene, level: usize, i: usize, j: usize, (di, dj): (isize, isize)) -> bool {
    let g = scene.grid(level);
    let (a, b) = (i as isize + di, j as isize + dj);
    if a < 0 || b < 0 || a as usize >= g.nx || b as usize >= g.nz {
        return false;
    }
    let c = g.cell(a as usize, b as usize);
    c.is_full_height(scene.ceiling_m) && scene.object(c.solid).is_some_and(|o| o.category == "wall")
}

/// The footprint of an item of `along` x `across` cells with its back on the wall at `side` of
/// anchor cell (i, j), extending from the anchor along the wall in the positive direction.
fn wall_rect(i: usize, j: usize, side: usize, along: usize, across: usize) -> Option<CellRect> {
    match side {
        0 => Some(CellRect { i0: i, j0: j, i1: i + along, j1: j + across }),
        1 => Some(CellRect { i0: i, j0: (j + 1).checked_sub(across)?, i1: i + along, j1: j + 1 }),
        2 => Some(CellRect { i0: i, j0: j, i1: i + across, j1: j + along }),
        _ => Some(CellRect { i0: (i + 1).checked_sub(across)?, j0: j, i1: i + 1, j1: j + along }),
    }
}

/// Whether the whole back of `rect` (the row or column beyond it on `side`) is wall.
fn backed_by_wall(scene: &Scene, level: usize, rect: &CellRect, side: usize) -> bool {
    let d = SIDES[side];
    match side {
        0 => (rect.i0..rect.i1).all(|i| wall_at(scene, level, i, rect.j0, d)),
        1 => (rect.i0..rect.i1).all(|i| wall_at(scene, level, i, rect.j1 - 1, d)),
        2 => (rect.j0..rect.j1).all(|j| wall_at(scene, level, rect.i0, j, d)),
        _ => (rect.j0..rect.j1).all(|j| wall_at(scene, level, rect.i1 - 1, j, d)),
    }
}

/// Whether cell (i, j) is empty floor of the area's room outside its keep-out zones.
fn open_floor(scene: &Scene, i: usize, j: usize, area: &RoomArea) -> bool {
    let c = scene.grid(area.level).cell(i, j);
    c.region == area.region && c.solid == 0 && c.has_floor() && c.floor_obj == 0 && (area.allowed)(i, j)
}

fn fits(scene: &Scene, rect: &CellRect, area: &RoomArea) -> bool {
    rect.i1 <= scene.geometry().nx
        && rect.j1 <= scene.geometry().nz
        && rect.width() > 0
        && rect.depth() > 0
        && rect.cells().all(|(i, j)| open_floor(scene, i, j, area))
}

/// Wall-adjacent anchors of a room: (cell, side) where the cell is allowed and the neighbour
/// on that side is a full wall.
pub(crate) fn wall_anchors(scene: &Scene, cells: &[(usize, usize)], area: &RoomArea) -> Vec<(usize, usize, usize)> {
    let mut out = Vec::new();
    for &(i, j) in cells {
        if !open_floor(scene, i, j, area) {
            continue;
        }
        for (side, &d) in SIDES.iter().enumerate() {
            if wall_at(scene, area.level, i, j, d) {
                out.push((i, j, side));
            }
        }
    }
    out
}

/// One candidate footprint and vertical extent for an item, or None if the draw does not fit.
fn candidate(
    scene: &Scene,
    spec: &Spec,
    rng: &mut KeyedRng,
    area: &RoomArea,
    walls: &[(usize, usize, usize)],
    table: Option<CellRect>,
) -> Option<(CellRect, [f64; 2])> {
    let along = cells_m(scene, rng.range_f64(spec.along_m.0, spec.along_m.1));
    let across = cells_m(scene, rng.range_f64(spec.across_m.0, spec.across_m.1));
    let height = rng.range_f64(spec.height_m.0, spec.height_m.1);
    match spec.placement {
        Placement::Wall | Placement::Hung { .. } => {
            let &(i, j, side) = rng.pick(walls)?;
            let rect = wall_rect(i, j, side, along, across)?;
            if !fits(scene, &rect, area) || !backed_by_wall(scene, area.level, &rect, side) {
                return None;
            }
            let extent = match spec.placement {
                Placement::Hung { bottom_m, top_m } => [rng.range_f64(bottom_m.0, bottom_m.1), rng.range_f64(top_m.0, top_m.1)],
                _ => [0.0, height],
            };
            Some((rect, extent))
        }
        Placement::Free => {
            let &(ci, cj) = rng.pick(area.free_anchors)?;
            let (w, d) = if rng.chance(0.5) { (along, across) } else { (across, along) };
            let rect = CellRect { i0: ci.checked_sub(w / 2)?, j0: cj.checked_sub(d / 2)?, i1: ci - w / 2 + w, j1: cj - d / 2 + d };
            fits(scene, &rect, area).then_some((rect, [0.0, height]))
        }
        Placement::Around => {
            let t = table?;
            let gap = 1 + rng.below(2);
            let rect = match rng.below(4) {
                0 => {
                    let i0 = t.i0 + rng.below((t.width() + 1).saturating_sub(along).max(1));
                    CellRect { i0, j0: t.j0.checked_sub(gap + across)?, i1: i0 + along, j1: t.j0 - gap }
                }
                1 => {
                    let i0 = t.i0 + rng.below((t.width() + 1).saturating_sub(along).max(1));
                    CellRect { i0, j0: t.j1 + gap, i1: i0 + along, j1: t.j1 + gap + across }
                }
                2 => {
                    let j0 = t.j0 + rng.below((t.depth() + 1).saturating_sub(along).max(1));
                    CellRect { i0: t.i0.checked_sub(gap + across)?, j0, i1: t.i0 - gap, j1: j0 + along }
                }
                _ => {
                    let j0 = t.j0 + rng.below((t.depth() + 1).saturating_sub(along).max(1));
                    CellRect { i0: t.i1 + gap, j0, i1: t.i1 + gap + across, j1: j0 + along }
                }
            };
            fits(scene, &rect, area).then_some((rect, [0.0, height]))
        }
    }
}

/// Furnishes one room from its catalogue. `accept` is asked after each floor-standing
/// (blocking) item is placed and may veto it (e.g. when it cuts the walkable network), in
/// which case the item is taken out again and another spot is tried.
pub(crate) fn furnish_room(
    scene: &mut Scene,
    category: &str,
    room_cells: &[(usize, usize)],
    area: &RoomArea,
    rng: &mut KeyedRng,
    accept: &mut dyn FnMut(&Scene) -> bool,
    agent_height_m: f64,
) -> Result<(), IdsExhausted> {
    const ATTEMPTS: usize = 40;
    let mut table: Option<CellRect> = None;
    for spec in catalogue(category) {
        let count = rng.range_usize(spec.count.0, spec.count.1);
        for _ in 0..count {
            let walls = wall_anchors(scene, room_cells, area);
            for _ in 0..ATTEMPTS {
                let Some((rect, extent)) = candidate(scene, spec, rng, area, &walls, table) else {
                    continue;
                };
                scene.add_furniture(area.level, spec.category, area.region, rect, extent)?;
                let blocking = extent[0] < agent_height_m;
                if blocking && !accept(scene) {
                    scene.remove_last_furniture(area.level, rect);
                    continue;
                }
                if spec.category == "table" {
                    table = Some(rect);
                }
                break;
            }
        }
    }
    Ok(())
}
