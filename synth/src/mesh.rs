//! The scene as a triangle mesh: floors, stair treads and risers, walls, ceilings, slab edges
//! around stairwells and furniture boxes, each triangle with its object id, region id, kind of
//! face and brightness.
//!
//! Built from the levels' grids through columns: the solids above one cell, bottom to top and
//! disjoint (each level's floor slab, reaching down to the ceiling of the level below, its
//! wall or furniture, and the ceiling of the top level there, up to infinity; a stairwell cell
//! has no slab, so the level below continues into the level above). Between two solids of a
//! column is free space: its bottom is a floor (or furniture top) face and its top a ceiling
//! (or hung item's bottom) face. Across each cell edge, the parts of one column's free space
//! that the neighbouring column fills are side faces of the neighbour's solids (walls, risers,
//! furniture sides, the slab's edge around a stairwell). Faces of equal attributes are merged
//! into rectangles (horizontal) and runs along a grid line (vertical), two triangles each.
//! Columns outside every level's regions get no faces (nothing can see them).

use std::collections::BTreeMap;

use crate::grid::Grid;
use crate::scene::Scene;

/// What a face is, for shading.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum FaceKind {
    /// A floor or stair tread (the renderer lays a checker on it).
    Floor,
    /// The top of furniture.
    Top,
    Ceiling,
    /// The underside of a hung item or lintel.
    Bottom,
    Side,
}

/// One triangle with its attributes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Triangle {
    pub v: [[f32; 3]; 3],
    pub object: u16,
    pub kind: FaceKind,
    /// Brightness of a side face (from its smoothed surface normal); 1 otherwise.
    pub light: f32,
    /// World Y of the floor of the level the face belongs to (side faces darken near it).
    pub base_y: f32,
}

/// The attributes shared by the triangles of one face.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Attr {
    object: u16,
    kind: FaceKind,
    light: f32,
    base_y: f32,
}

/// Attributes as a key that orders and compares them exactly (floats by their bits).
type AttrKey = (u16, FaceKind, u32, u32);

impl Attr {
    fn key(&self) -> AttrKey {
        (self.object, self.kind, self.light.to_bits(), self.base_y.to_bits())
    }
}

/// A solid of one column: [y0, y1] in world Y, with the objects of its faces.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Span {
    y0: f64,
    y1: f64,
    top: (u16, FaceKind),
    bottom: (u16, FaceKind),
    side: u16,
    /// The level whose grid shades this span's sides by their smoothed normal (walls and
    /// furniture); None: by the face's axis.
    side_level: Option<usize>,
    base_y: f64,
}

/// Free space shorter than this is no space (touching solids).
const EPS_M: f64 = 1e-6;

/// The solids of column (i, j), bottom to top, disjoint.
fn column(scene: &Scene, i: usize, j: usize, out: &mut Vec<Span>) {
    out.clear();
    let mut pending: Option<(f64, u16, u16, f64)> = None;
    for (l, level) in scene.levels.iter().enumerate() {
        let c = level.grid.cell(i, j);
        let Some(region) = scene.region(c.region) else { continue };
        let y0 = level.floor_y;
        // An open cell has no floor: the level below goes on into this one (its ceiling,
        // pending, is replaced by this level's below).
        if !c.open {
            let floor_top = y0 + f64::from(c.tread_m);
            let floor_obj = if c.floor_obj != 0 { c.floor_obj } else { region.floor_obj };
            let (start, below_obj) = match pending.take() {
                Some((y, obj, _, _)) => (y.min(floor_top), obj),
                None => (f64::NEG_INFINITY, 0),
            };
            out.push(Span {
                y0: start,
                y1: floor_top,
                top: (floor_obj, FaceKind::Floor),
                bottom: (below_obj, FaceKind::Ceiling),
                side: floor_obj,
                side_level: None,
                base_y: y0,
            });
        }
        if c.solid != 0 {
            let last_top = out.last().map_or(f64::NEG_INFINITY, |s| s.y1);
            let (b, t) = ((y0 + f64::from(c.bottom_m)).max(last_top), y0 + f64::from(c.top_m));
            if t > b {
                out.push(Span {
                    y0: b,
                    y1: t,
                    top: (c.solid, FaceKind::Top),
                    bottom: (c.solid, FaceKind::Bottom),
                    side: c.solid,
                    side_level: Some(l),
                    base_y: y0,
                });
            }
        }
        let last_top = out.last().map_or(f64::NEG_INFINITY, |s| s.y1);
        let ceiling = (y0 + scene.ceiling_m + f64::from(c.raise_m)).max(last_top);
        pending = Some((ceiling, region.ceiling_obj, region.wall_obj, y0));
    }
    if let Some((y, ceiling_obj, wall_obj, base_y)) = pending {
        out.push(Span {
            y0: y,
            y1: f64::INFINITY,
            top: (0, FaceKind::Top),
            bottom: (ceiling_obj, FaceKind::Ceiling),
            side: wall_obj,
            side_level: None,
            base_y,
        });
    }
}

/// The free intervals of a column: (bottom, top, index of the span below).
fn free_intervals(spans: &[Span]) -> impl Iterator<Item = (f64, f64, usize)> + '_ {
    spans.windows(2).enumerate().filter(|(_, w)| w[1].y0 - w[0].y1 > EPS_M).map(|(k, w)| (w[0].y1, w[1].y0, k))
}

/// Direction of the light in world XZ for side faces: X-facing and Z-facing walls differ in
/// brightness, so corners read clearly.
const LIGHT_XZ: [f64; 2] = [0.28, 0.96];

/// Which axis a side face's normal lies on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Axis {
    X,
    Z,
}

fn axis_light(axis: Axis) -> f64 {
    let normal = if axis == Axis::X { [1.0, 0.0] } else { [0.0, 1.0] };
    0.7 + 0.3 * (normal[0] * LIGHT_XZ[0] + normal[1] * LIGHT_XZ[1]).abs()
}

/// Brightness of the side face of the solid in cell (i, j): Lambert-like on the surface normal
/// of the object around it. The normal is perpendicular to the principal direction of the
/// object's cells in the 7x7 neighbourhood, so walls that follow a diagonal in cell steps
/// (carved scenes) shade evenly instead of in stripes; where the cells have no clear direction
/// (box corners) the face's own normal is used, which is exact for axis-aligned boxes.
fn side_light(grid: &Grid, i: usize, j: usize, axis: Axis) -> f64 {
    const R: isize = 3;
    let id = grid.cell(i, j).solid;
    let (mut n, mut sx, mut sz, mut sxx, mut szz, mut sxz) = (0.0f64, 0.0, 0.0, 0.0, 0.0, 0.0);
    for dj in -R..=R {
        for di in -R..=R {
            let (a, b) = (i as isize + di, j as isize + dj);
            if a >= 0 && b >= 0 && (a as usize) < grid.nx && (b as usize) < grid.nz && grid.cell(a as usize, b as usize).solid == id {
                let (x, z) = (di as f64, dj as f64);
                n += 1.0;
                sx += x;
                sz += z;
                sxx += x * x;
                szz += z * z;
                sxz += x * z;
            }
        }
    }
    let (mx, mz) = (sx / n, sz / n);
    let (cxx, czz, cxz) = (sxx / n - mx * mx, szz / n - mz * mz, sxz / n - mx * mz);
    let half_diff = 0.5 * (cxx - czz);
    let root = (half_diff * half_diff + cxz * cxz).sqrt();
    let (major, minor) = (0.5 * (cxx + czz) + root, 0.5 * (cxx + czz) - root);
    if major > 2.0 * minor.max(1e-9) {
        let tangent = 0.5 * (2.0 * cxz).atan2(cxx - czz);
        let normal = [-tangent.sin(), tangent.cos()];
        0.7 + 0.3 * (normal[0] * LIGHT_XZ[0] + normal[1] * LIGHT_XZ[1]).abs()
    } else {
        axis_light(axis)
    }
}

/// A side face on a cell edge, before merging: its height range and attributes.
type SideKey = (u64, u64, AttrKey, bool);

/// Builds the mesh of a scene.
pub(crate) fn build(scene: &Scene) -> Vec<Triangle> {
    let g = scene.geometry();
    let (nx, nz) = (g.nx, g.nz);
    let mut columns: Vec<Vec<Span>> = Vec::with_capacity(nx * nz);
    let mut scratch = Vec::new();
    for j in 0..nz {
        for i in 0..nx {
            column(scene, i, j, &mut scratch);
            columns.push(scratch.clone());
        }
    }
    let inside: Vec<bool> = (0..nx * nz).map(|k| scene.levels.iter().any(|l| l.grid.cells[k].region != 0)).collect();
    let mut tris = Vec::new();
    horizontal_faces(g, &columns, &inside, &mut tris);
    side_faces(scene, &columns, &inside, Axis::X, &mut tris);
    side_faces(scene, &columns, &inside, Axis::Z, &mut tris);
    tris
}

fn horizontal_faces(g: &Grid, columns: &[Vec<Span>], inside: &[bool], tris: &mut Vec<Triangle>) {
    // (height bits, attribute key) -> (height, attributes, cells in row-major order).
    let mut faces: BTreeMap<(u64, AttrKey), HorizontalFaces> = BTreeMap::new();
    for j in 0..g.nz {
        for i in 0..g.nx {
            let k = g.idx(i, j);
            if !inside[k] {
                continue;
            }
            let spans = &columns[k];
            for (lo, hi, below) in free_intervals(spans) {
                let (s0, s1) = (&spans[below], &spans[below + 1]);
                for (y, (object, kind), base_y) in [(lo, s0.top, s0.base_y), (hi, s1.bottom, s1.base_y)] {
                    if object == 0 {
                        continue;
                    }
                    let attr = Attr { object, kind, light: 1.0, base_y: base_y as f32 };
                    faces.entry(((y as f32).to_bits().into(), attr.key())).or_insert_with(|| (y, attr, Vec::new())).2.push((i, j));
                }
            }
        }
    }
    for (y, attr, cells) in faces.values() {
        for (i0, j0, i1, j1) in rectangles(cells) {
            let (a, b) = (g.corner(i0, j0), g.corner(i1, j1));
            let y = *y as f32;
            let quad = [[a[0], a[1]], [b[0], a[1]], [b[0], b[1]], [a[0], b[1]]].map(|p| [p[0] as f32, y, p[1] as f32]);
            push_quad(tris, quad, *attr);
        }
    }
}

/// The cells of the horizontal faces at one height with one set of attributes.
type HorizontalFaces = (f64, Attr, Vec<(usize, usize)>);

/// Greedy rectangles covering a row-major sorted cell list: runs along i, then runs of equal
/// extent in consecutive rows joined.
fn rectangles(cells: &[(usize, usize)]) -> Vec<(usize, usize, usize, usize)> {
    let mut done = Vec::new();
    // (i0, i1) -> (j0, last row)
    let mut open: BTreeMap<(usize, usize), (usize, usize)> = BTreeMap::new();
    let mut k = 0;
    while k < cells.len() {
        let j = cells[k].1;
        let mut row_runs = Vec::new();
        while k < cells.len() && cells[k].1 == j {
            let i0 = cells[k].0;
            let mut i1 = i0 + 1;
            k += 1;
            while k < cells.len() && cells[k].1 == j && cells[k].0 == i1 {
                i1 += 1;
                k += 1;
            }
            row_runs.push((i0, i1));
        }
        let mut next = BTreeMap::new();
        for run in row_runs {
            match open.remove(&run) {
                Some((j0, last)) if last + 1 == j => next.insert(run, (j0, j)),
                Some((j0, last)) => {
                    done.push((run.0, j0, run.1, last + 1));
                    next.insert(run, (j, j))
                }
                None => next.insert(run, (j, j)),
            };
        }
        for ((i0, i1), (j0, last)) in std::mem::replace(&mut open, next) {
            done.push((i0, j0, i1, last + 1));
        }
    }
    for ((i0, i1), (j0, last)) in open {
        done.push((i0, j0, i1, last + 1));
    }
    done
}

/// The side faces on the grid lines across `axis` (x = const for Axis::X), merged along the
/// line where consecutive edges carry the same faces.
fn side_faces(scene: &Scene, columns: &[Vec<Span>], inside: &[bool], axis: Axis, tris: &mut Vec<Triangle>) {
    let g = scene.geometry();
    let (lines, along) = if axis == Axis::X { (g.nx, g.nz) } else { (g.nz, g.nx) };
    let cell = |line: usize, s: usize| if axis == Axis::X { (line, s) } else { (s, line) };
    let mut attrs: BTreeMap<AttrKey, Attr> = BTreeMap::new();
    for line in 1..lines {
        // key -> first edge index of the open run
        let mut open: BTreeMap<SideKey, usize> = BTreeMap::new();
        let mut here: Vec<(SideKey, f64, f64)> = Vec::new();
        let close = |key: &SideKey, start: usize, end: usize, attrs: &BTreeMap<AttrKey, Attr>, tris: &mut Vec<Triangle>| {
            let attr = attrs[&key.2];
            let (y0, y1) = (f64::from_bits(key.0), f64::from_bits(key.1));
            let (p0, p1) =
                if axis == Axis::X { (g.corner(line, start), g.corner(line, end)) } else { (g.corner(start, line), g.corner(end, line)) };
            let quad = [[p0[0], y0, p0[1]], [p1[0], y0, p1[1]], [p1[0], y1, p1[1]], [p0[0], y1, p0[1]]].map(|p| p.map(|c| c as f32));
            push_quad(tris, quad, attr);
        };
        for s in 0..along {
            here.clear();
            let (ia, ja) = cell(line - 1, s);
            let (ib, jb) = cell(line, s);
            let (ka, kb) = (g.idx(ia, ja), g.idx(ib, jb));
            // Faces seen from a (on b's solids, facing a) and from b.
            for (from, to, (ti, tj), towards_low) in [(ka, kb, (ib, jb), true), (kb, ka, (ia, ja), false)] {
                if !inside[from] {
                    continue;
                }
                for (lo, hi, _) in free_intervals(&columns[from]) {
                    for sp in &columns[to] {
                        let (y0, y1) = (lo.max(sp.y0), hi.min(sp.y1));
                        if y1 - y0 <= EPS_M {
                            continue;
                        }
                        let light = match sp.side_level {
                            Some(l) => side_light(&scene.levels[l].grid, ti, tj, axis),
                            None => axis_light(axis),
                        };
                        let attr = Attr { object: sp.side, kind: FaceKind::Side, light: light as f32, base_y: sp.base_y as f32 };
                        attrs.entry(attr.key()).or_insert(attr);
                        here.push(((y0.to_bits(), y1.to_bits(), attr.key(), towards_low), y0, y1));
                    }
                }
            }
            let ended: Vec<SideKey> = open.keys().filter(|k| !here.iter().any(|(h, _, _)| h == *k)).copied().collect();
            for key in ended {
                if let Some(start) = open.remove(&key) {
                    close(&key, start, s, &attrs, tris);
                }
            }
            for (key, _, _) in &here {
                open.entry(*key).or_insert(s);
            }
        }
        for (key, start) in std::mem::take(&mut open) {
            close(&key, start, along, &attrs, tris);
        }
    }
}

fn push_quad(tris: &mut Vec<Triangle>, q: [[f32; 3]; 4], attr: Attr) {
    let t = |v: [[f32; 3]; 3]| Triangle { v, object: attr.object, kind: attr.kind, light: attr.light, base_y: attr.base_y };
    tris.push(t([q[0], q[1], q[2]]));
    tris.push(t([q[0], q[2], q[3]]));
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn rectangles_cover_the_cells_exactly_once() {
        let mut cells: Vec<(usize, usize)> = Vec::new();
        for j in 0..6 {
            for i in 0..7 {
                if (i * 3 + j * 5) % 7 != 0 {
                    cells.push((i, j));
                }
            }
        }
        let rects = rectangles(&cells);
        let mut count = vec![0; 42];
        for (i0, j0, i1, j1) in rects {
            for j in j0..j1 {
                for i in i0..i1 {
                    count[j * 7 + i] += 1;
                }
            }
        }
        for j in 0..6 {
            for i in 0..7 {
                assert_eq!(count[j * 7 + i], usize::from(cells.contains(&(i, j))), "({i}, {j})");
            }
        }
    }
}
