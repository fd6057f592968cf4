//! Where the agent may stand, on every level: walking nodes, the walkable mask, clearance,
//! line of sight along the walking surfaces, and the navmesh.
//!
//! A node is a (level, cell) pair, numbered `level * cells + cell`; its height is the level's
//! floor plus the cell's `floor_m` (smooth over stairs). A node is clear when the cell has a
//! floor and the space above it (up to the first solid or ceiling, through stairwell openings)
//! holds the agent's height. Walking surfaces continue from a node to a neighbouring cell's node
//! whose height differs by at most `STEP_M`, on the same level or another (a stair's top on the
//! lower level meets the landing of the upper one). Seen from level l, a cell is an edge when
//! no surface continues there (no clear node of level l, nor of another level joined to level
//! l's surface within `REACH_CELLS`), or when its surface has a step of more than `STEP_M` to a
//! neighbour (a stair's side). A node is walkable when it is clear, away from the grid border,
//! and the distance from its centre to every edge cell's square exceeds the agent radius. The
//! navmesh is exactly the union of the walkable nodes' squares, each at its corner heights, so
//! a point is on the navmesh at a height iff its node is walkable.

use cofls_bundle::navmesh::NavMesh;

use crate::grid::Grid;
use crate::scene::Scene;

/// Largest height difference between neighbouring cells of one walking surface: the steps of a
/// stair's smooth surface and the slope across the agent's footprint stay well below it.
pub(crate) const STEP_M: f64 = 0.25;
/// How far (in cells) a level's surface is followed onto another level's nodes.
const REACH_CELLS: usize = 8;

/// The walking nodes of a scene.
#[derive(Debug, Clone)]
pub(crate) struct Walk {
    pub grid: Grid,
    pub levels: usize,
    /// World Y of every node's surface at its cell centre (NaN: no floor).
    pub height: Vec<f64>,
    pub clear: Vec<bool>,
    pub walkable: Vec<bool>,
    /// Distance in metres from each node's centre to the nearest edge cell's square (seen from
    /// its level), 0 on edge cells.
    pub clearance_m: Vec<f32>,
    /// Level floor heights.
    floor_y: Vec<f64>,
}

/// Height of the lowest solid or ceiling above the floor of `level` at cell `k` (world Y),
/// through stairwell openings above.
fn headroom_y(scene: &Scene, level: usize, k: usize) -> f64 {
    let mut top = f64::INFINITY;
    let mut l = level;
    loop {
        let lv = &scene.levels[l];
        let c = &lv.grid.cells[k];
        if c.solid != 0 {
            top = top.min(lv.floor_y + f64::from(c.bottom_m));
        }
        let open_above = scene.levels.get(l + 1).is_some_and(|up| up.grid.cells[k].region != 0 && up.grid.cells[k].open);
        if !open_above {
            return top.min(lv.floor_y + scene.ceiling_m + f64::from(c.raise_m));
        }
        l += 1;
    }
}

/// 4-neighbour cell indices of `k`.
fn neighbours4(g: &Grid, k: usize) -> impl Iterator<Item = usize> + '_ {
    let (i, j) = g.ij(k);
    [(0isize, -1isize), (-1, 0), (1, 0), (0, 1)].into_iter().filter_map(move |(di, dj)| {
        let (a, b) = (i as isize + di, j as isize + dj);
        (a >= 0 && b >= 0 && (a as usize) < g.nx && (b as usize) < g.nz).then(|| g.idx(a as usize, b as usize))
    })
}

impl Walk {
    pub(crate) fn new(scene: &Scene, radius_m: f64, agent_height_m: f64) -> Self {
        Self::build(scene, radius_m, agent_height_m, true)
    }

    /// Without the clearance (left 0), which costs a distance transform per level.
    pub(crate) fn walkable_only(scene: &Scene, radius_m: f64, agent_height_m: f64) -> Self {
        Self::build(scene, radius_m, agent_height_m, false)
    }

    fn build(scene: &Scene, radius_m: f64, agent_height_m: f64, with_clearance: bool) -> Self {
        let grid = scene.geometry().clone();
        let n = grid.len();
        let levels = scene.levels.len();
        let mut height = vec![f64::NAN; n * levels];
        let mut clear = vec![false; n * levels];
        for (l, lv) in scene.levels.iter().enumerate() {
            for (k, c) in lv.grid.cells.iter().enumerate() {
                if c.has_floor() {
                    let h = lv.floor_y + f64::from(c.floor_m);
                    height[l * n + k] = h;
                    clear[l * n + k] = headroom_y(scene, l, k) >= h + agent_height_m;
                }
            }
        }
        let mut walk = Self {
            grid,
            levels,
            height,
            clear,
            walkable: vec![false; n * levels],
            clearance_m: vec![0.0; n * levels],
            floor_y: scene.levels.iter().map(|l| l.floor_y).collect(),
        };
        for l in 0..levels {
            let edge = walk.edges(l);
            let w = walkable_from_edges(&walk.grid, &edge, radius_m);
            for (k, &away) in w.iter().enumerate() {
                walk.walkable[l * n + k] = away && walk.clear[l * n + k];
            }
            if with_clearance {
                let c = clearance_from_edges(&walk.grid, &edge);
                walk.clearance_m[l * n..(l + 1) * n].copy_from_slice(&c);
            }
        }
        walk
    }

    pub(crate) fn cells(&self) -> usize {
        self.grid.len()
    }

    pub(crate) fn level_of(&self, node: usize) -> usize {
        node / self.cells()
    }

    pub(crate) fn cell_of(&self, node: usize) -> usize {
        node % self.cells()
    }

    /// The surface seen from level `l`: its clear nodes' heights, extended onto other levels'
    /// clear nodes that continue it (within `REACH_CELLS`); NaN where no surface continues.
    fn extended_surface(&self, l: usize) -> Vec<f64> {
        let n = self.cells();
        let mut x: Vec<f64> = (0..n).map(|k| if self.clear[l * n + k] { self.height[l * n + k] } else { f64::NAN }).collect();
        if self.levels == 1 {
            return x;
        }
        for _ in 0..REACH_CELLS {
            let prev = x.clone();
            let mut grew = false;
            for k in 0..n {
                if !prev[k].is_nan() {
                    continue;
                }
                for other in (0..self.levels).filter(|&o| o != l) {
                    let node = other * n + k;
                    if !self.clear[node] {
                        continue;
                    }
                    let h = self.height[node];
                    if neighbours4(&self.grid, k).any(|m| !prev[m].is_nan() && (prev[m] - h).abs() <= STEP_M) {
                        x[k] = h;
                        grew = true;
                        break;
                    }
                }
            }
            if !grew {
                break;
            }
        }
        x
    }

    /// Edge cells seen from level `l` (see the module doc).
    fn edges(&self, l: usize) -> Vec<bool> {
        let x = self.extended_surface(l);
        (0..self.cells())
            .map(|k| x[k].is_nan() || neighbours4(&self.grid, k).any(|m| !x[m].is_nan() && (x[m] - x[k]).abs() > STEP_M))
            .collect()
    }

    /// The walkable node of cell `cell` that continues the surface of `from` (same level
    /// first), if any.
    pub(crate) fn continue_to(&self, from: usize, cell: usize) -> Option<usize> {
        let n = self.cells();
        let h = self.height[from];
        let l = self.level_of(from);
        std::iter::once(l)
            .chain((0..self.levels).filter(|&o| o != l))
            .map(|o| o * n + cell)
            .find(|&node| self.walkable[node] && (self.height[node] - h).abs() <= STEP_M)
    }

    /// The node reached from `from` by walking to world (x, z), if that point is walkable on a
    /// surface continuing `from`'s.
    pub(crate) fn step_to(&self, from: usize, x: f64, z: f64) -> Option<usize> {
        let cell = self.grid.idx_at(x, z)?;
        if cell == self.cell_of(from) {
            return self.walkable[from].then_some(from);
        }
        self.continue_to(from, cell)
    }

    /// The walkable node at world (x, z) whose height is nearest `y` and within `tolerance_m`.
    pub(crate) fn locate(&self, x: f64, y: f64, z: f64, tolerance_m: f64) -> Option<usize> {
        let cell = self.grid.idx_at(x, z)?;
        (0..self.levels)
            .map(|l| l * self.cells() + cell)
            .filter(|&node| self.walkable[node] && (self.height[node] - y).abs() <= tolerance_m)
            .min_by(|&a, &b| (self.height[a] - y).abs().total_cmp(&(self.height[b] - y).abs()))
    }

    /// World (x, z) of a node's cell centre.
    pub(crate) fn centre(&self, node: usize) -> [f64; 2] {
        let (i, j) = self.grid.ij(self.cell_of(node));
        self.grid.centre(i, j)
    }

    /// Heights of a node's cell corners (i, j), (i, j+1), (i+1, j+1), (i+1, j): the mean height
    /// of the nodes of its level around each corner that have a floor within `STEP_M` of it.
    fn corner_heights(&self, node: usize) -> [f64; 4] {
        let n = self.cells();
        let l = self.level_of(node);
        let (i, j) = self.grid.ij(self.cell_of(node));
        let h = self.height[node];
        let corner = |ci: usize, cj: usize| {
            let (mut sum, mut count) = (0.0, 0.0);
            for (a, b) in [(ci.wrapping_sub(1), cj.wrapping_sub(1)), (ci, cj.wrapping_sub(1)), (ci.wrapping_sub(1), cj), (ci, cj)] {
                if a < self.grid.nx && b < self.grid.nz {
                    let hn = self.height[l * n + self.grid.idx(a, b)];
                    if (hn - h).abs() <= STEP_M {
                        sum += hn;
                        count += 1.0;
                    }
                }
            }
            sum / count
        };
        [corner(i, j), corner(i, j + 1), corner(i + 1, j + 1), corner(i + 1, j)]
    }

    /// The navmesh height over a node's cell at world (x, z) (the cell's two triangles).
    pub(crate) fn surface_y(&self, node: usize, x: f64, z: f64) -> f64 {
        let (i, j) = self.grid.ij(self.cell_of(node));
        let o = self.grid.corner(i, j);
        let (u, w) = (((x - o[0]) / self.grid.cell_m).clamp(0.0, 1.0), ((z - o[1]) / self.grid.cell_m).clamp(0.0, 1.0));
        let [h00, h01, h11, h10] = self.corner_heights(node);
        if w >= u {
            h00 + w * (h01 - h00) + u * (h11 - h01)
        } else {
            h00 + u * (h10 - h00) + w * (h11 - h10)
        }
    }

    /// Whether a node's four corners lie at its level's floor (it can merge with its flat
    /// neighbours into one navmesh rectangle).
    fn is_flat(&self, node: usize) -> bool {
        let y = self.floor_y[self.level_of(node)];
        self.corner_heights(node).iter().all(|&h| h == y)
    }

    /// The navmesh: flat walkable nodes merged greedily into maximal rectangles per level (rows
    /// first), the others one square each at their corner heights; two upward-facing triangles
    /// per rectangle.
    pub(crate) fn navmesh(&self) -> NavMesh {
        let g = &self.grid;
        let n = self.cells();
        let mut positions: Vec<[f32; 3]> = Vec::new();
        let mut indices: Vec<[u32; 3]> = Vec::new();
        let mut quad = |corners: [[f64; 3]; 4]| {
            let base = positions.len() as u32;
            positions.extend(corners.map(|c| c.map(|v| v as f32)));
            // Counter-clockwise seen from +Y, so the normals point up.
            indices.push([base, base + 1, base + 2]);
            indices.push([base, base + 2, base + 3]);
        };
        for l in 0..self.levels {
            let flat: Vec<bool> = (0..n).map(|k| self.walkable[l * n + k] && self.is_flat(l * n + k)).collect();
            let mut used = vec![false; n];
            let free = |used: &[bool], i: usize, j: usize| flat[j * g.nx + i] && !used[j * g.nx + i];
            let y = self.floor_y[l];
            for j in 0..g.nz {
                for i in 0..g.nx {
                    let k = g.idx(i, j);
                    if self.walkable[l * n + k] && !flat[k] {
                        let [h00, h01, h11, h10] = self.corner_heights(l * n + k);
                        let c = |a: usize, b: usize, h: f64| {
                            let p = g.corner(a, b);
                            [p[0], h, p[1]]
                        };
                        quad([c(i, j, h00), c(i, j + 1, h01), c(i + 1, j + 1, h11), c(i + 1, j, h10)]);
                        continue;
                    }
                    if !free(&used, i, j) {
                        continue;
                    }
                    let mut i1 = i + 1;
                    while i1 < g.nx && free(&used, i1, j) {
                        i1 += 1;
                    }
                    let mut j1 = j + 1;
                    while j1 < g.nz && (i..i1).all(|a| free(&used, a, j1)) {
                        j1 += 1;
                    }
                    for b in j..j1 {
                        for a in i..i1 {
                            used[b * g.nx + a] = true;
                        }
                    }
                    let c = |a: usize, b: usize| {
                        let p = g.corner(a, b);
                        [p[0], y, p[1]]
                    };
                    quad([c(i, j), c(i, j1), c(i1, j1), c(i1, j)]);
                }
            }
        }
        NavMesh::from_soup(&positions, &indices)
    }

    /// Walks the straight segment a-b (world XZ) from node `from` on continuing surfaces,
    /// sampled finely enough (a quarter cell) that no cell the segment crosses is skipped by
    /// more than a corner, every node passed satisfying `ok`; the node at b, or None.
    pub(crate) fn walk_segment(&self, from: usize, a: [f64; 2], b: [f64; 2], ok: impl Fn(usize) -> bool) -> Option<usize> {
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let steps = ((len / (0.25 * self.grid.cell_m)).ceil() as usize).max(1);
        let mut node = from;
        if !ok(node) {
            return None;
        }
        for s in 1..=steps {
            let t = s as f64 / steps as f64;
            node = self.step_to(node, a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))?;
            if !ok(node) {
                return None;
            }
        }
        Some(node)
    }
}

/// Offsets (di, dj) of the cells whose centre lies within `radius_cells` of the square of cell
/// (0, 0) (the relation is symmetric: equally, whose square is that close to its centre).
fn disk_offsets(radius_cells: f64) -> Vec<(isize, isize)> {
    let reach = (radius_cells + 0.5).ceil() as isize;
    let mut out = Vec::new();
    for dj in -reach..=reach {
        for di in -reach..=reach {
            let dx = (di.abs() as f64 - 0.5).max(0.0);
            let dz = (dj.abs() as f64 - 0.5).max(0.0);
            if (dx * dx + dz * dz).sqrt() <= radius_cells {
                out.push((di, dj));
            }
        }
    }
    out
}

/// Cells farther than `radius_m` from every edge cell's square and from the grid border (as if
/// the world outside the grid were edge).
fn walkable_from_edges(grid: &Grid, edge: &[bool], radius_m: f64) -> Vec<bool> {
    let mut walk: Vec<bool> = edge.iter().map(|b| !b).collect();
    let radius_cells = radius_m / grid.cell_m;
    let offsets = disk_offsets(radius_cells);
    let (nx, nz) = (grid.nx as isize, grid.nz as isize);
    for j in 0..grid.nz {
        for i in 0..grid.nx {
            let k = grid.idx(i, j);
            // Only edge cells on a boundary can be the nearest edge cell of another.
            if !edge[k] || grid.neighbours8(i, j).all(|(a, b)| edge[grid.idx(a, b)]) {
                continue;
            }
            for &(di, dj) in &offsets {
                let (a, b) = (i as isize + di, j as isize + dj);
                if a >= 0 && b >= 0 && a < nx && b < nz {
                    walk[(b * nx + a) as usize] = false;
                }
            }
        }
    }
    let border = (radius_cells + 0.5).ceil() as usize;
    for j in 0..grid.nz {
        for i in 0..grid.nx {
            if i < border || j < border || i + border >= grid.nx || j + border >= grid.nz {
                walk[j * grid.nx + i] = false;
            }
        }
    }
    walk
}

/// Distance in metres from each cell centre to the nearest edge cell's square
/// (approximately: exact centre-to-centre distance minus half a cell), 0 on edge cells.
fn clearance_from_edges(grid: &Grid, edge: &[bool]) -> Vec<f32> {
    let d2 = squared_edt(edge, grid.nx, grid.nz);
    d2.iter().zip(edge).map(|(&d, &b)| if b { 0.0 } else { ((d.sqrt() - 0.5).max(0.0) * grid.cell_m) as f32 }).collect()
}

/// Exact squared Euclidean distance transform (in cells²) to the nearest `true` cell, by the
/// two-pass lower-envelope method of Felzenszwalb and Huttenlocher.
fn squared_edt(mask: &[bool], nx: usize, nz: usize) -> Vec<f64> {
    // Large but small enough that FAR + q² keeps q² exact-ish (f64 ulp at 1e12 is 1e-4).
    const FAR: f64 = 1e12;
    let mut d: Vec<f64> = mask.iter().map(|&m| if m { 0.0 } else { FAR }).collect();
    let n = nx.max(nz);
    let (mut f, mut out, mut v, mut z) = (vec![0.0; n], vec![0.0; n], vec![0usize; n], vec![0.0; n + 1]);
    for i in 0..nx {
        for j in 0..nz {
            f[j] = d[j * nx + i];
        }
        edt_1d(&f[..nz], &mut out[..nz], &mut v, &mut z);
        for j in 0..nz {
            d[j * nx + i] = out[j];
        }
    }
    for j in 0..nz {
        f[..nx].copy_from_slice(&d[j * nx..(j + 1) * nx]);
        edt_1d(&f[..nx], &mut out[..nx], &mut v, &mut z);
        d[j * nx..(j + 1) * nx].copy_from_slice(&out[..nx]);
    }
    d
}

fn edt_1d(f: &[f64], out: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    if n == 0 {
        return;
    }
    // Intersection abscissa of the parabolas rooted at q and p.
    let meet = |q: usize, p: usize| ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64));
    let mut k = 0usize;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        let mut s = meet(q, v[k]);
        // z[0] is -inf, so k never goes below 0.
        while s <= z[k] {
            k -= 1;
            s = meet(q, v[k]);
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    let mut k = 0usize;
    for (q, o) in out.iter_mut().enumerate() {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        let dq = q as f64 - p as f64;
        *o = dq * dq + f[p];
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// A 2 m x 1.5 m room with 0.1 m walls at floor height `y`.
    fn room(y: f64) -> Scene {
        let mut s = Scene::new("t", Grid::new(40, 30, 0.0, 0.0, 0.05), y);
        let r = s.add_region("office", 0).unwrap();
        for j in 0..30 {
            for i in 0..40 {
                s.grid_mut(0).cell_mut(i, j).region = r;
                if i < 2 || j < 2 || i >= 38 || j >= 28 {
                    s.set_wall(0, i, j, 0.0);
                }
            }
        }
        s
    }

    #[test]
    fn walkable_keeps_the_radius_from_walls() {
        let s = room(0.0);
        let w = Walk::new(&s, 0.18, 1.5);
        let g = s.grid(0);
        // Wall square ends at x = 0.10; cell 5 has its centre at 0.275 (0.175 away), cell 6 at 0.325.
        assert!(!w.walkable[g.idx(5, 15)] && w.walkable[g.idx(6, 15)]);
        assert!(!w.walkable[g.idx(34, 15)] && w.walkable[g.idx(33, 15)]);
        assert!((w.clearance_m[g.idx(6, 15)] - 0.225).abs() < 1e-6, "{}", w.clearance_m[g.idx(6, 15)]);
        assert_eq!(w.clearance_m[g.idx(0, 0)], 0.0);
        assert_eq!(Walk::walkable_only(&s, 0.18, 1.5).walkable, w.walkable);
    }

    #[test]
    fn edt_matches_brute_force() {
        let (nx, nz) = (13, 9);
        let mask: Vec<bool> = (0..nx * nz).map(|k| (k * 7919) % 11 == 0).collect();
        let d = squared_edt(&mask, nx, nz);
        for (k, &got) in d.iter().enumerate() {
            let (i, j) = ((k % nx) as f64, (k / nx) as f64);
            let best = (0..nx * nz)
                .filter(|&m| mask[m])
                .map(|m| ((m % nx) as f64 - i).powi(2) + ((m / nx) as f64 - j).powi(2))
                .fold(f64::INFINITY, f64::min);
            assert_eq!(got, best, "cell {k}");
        }
    }

    fn area_and_check_up(mesh: &NavMesh) -> f64 {
        mesh.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|k| mesh.vertices[k as usize]);
                let cross_y = (b[2] - a[2]) * (c[0] - a[0]) - (b[0] - a[0]) * (c[2] - a[2]);
                assert!(cross_y > 0.0, "triangle faces down");
                0.5 * f64::from(cross_y)
            })
            .sum()
    }

    #[test]
    fn navmesh_is_exactly_the_walkable_area() {
        let s = room(0.25);
        let w = Walk::new(&s, 0.18, 1.5);
        let mesh = w.navmesh();
        let cells = w.walkable.iter().filter(|&&x| x).count() as f64 * 0.05 * 0.05;
        assert!((area_and_check_up(&mesh) - cells).abs() < 1e-6);
        assert!(mesh.vertices.iter().all(|v| v[1] == 0.25));
        let g = s.grid(0);
        let at = |x: f64, z: f64| g.idx_at(x, z).unwrap();
        assert_eq!(w.walk_segment(at(0.5, 0.5), [0.5, 0.5], [1.5, 1.0], |k| w.walkable[k]), Some(at(1.5, 1.0)));
        assert_eq!(w.walk_segment(at(0.5, 0.5), [0.5, 0.5], [0.05, 0.5], |k| w.walkable[k]), None);
    }

    /// Level 0: a room (x in [0, 4]) whose band z in [0.5, 1.5] ramps from x = 1 up to 1 m at
    /// x = 3, walled beyond; level 1 (1 m up) has floor over x in [3, 4] of that band only, and
    /// walls elsewhere.
    fn ramp() -> Scene {
        let mut s = Scene::new("t", Grid::new(80, 40, 0.0, 0.0, 0.05), 0.0);
        let r0 = s.add_region("hallway", 0).unwrap();
        let up = s.add_level(1.0);
        let r1 = s.add_region("hallway", up).unwrap();
        for j in 0..40 {
            for i in 0..80 {
                s.grid_mut(0).cell_mut(i, j).region = r0;
                let border = i < 2 || j < 2 || i >= 78 || j >= 38;
                let band = (10..30).contains(&j);
                if border || (band && i >= 60) {
                    s.set_wall(0, i, j, 0.0);
                } else if band && i >= 20 {
                    let c = s.grid_mut(0).cell_mut(i, j);
                    c.floor_m = ((i - 20) as f64 * 0.05 + 0.025) as f32 / 2.0;
                    c.tread_m = c.floor_m;
                    c.raise_m = c.floor_m;
                }
                s.grid_mut(up).cell_mut(i, j).region = r1;
                if !(band && (60..78).contains(&i)) {
                    let open = band && i >= 20;
                    s.grid_mut(up).cell_mut(i, j).open = open;
                    if !open {
                        s.set_wall(up, i, j, 0.0);
                    }
                }
            }
        }
        s
    }

    #[test]
    fn a_ramp_joins_two_levels_and_its_sides_keep_the_radius() {
        let s = ramp();
        let w = Walk::new(&s, 0.18, 1.5);
        let g = s.grid(0).clone();
        let n = g.len();
        let node = |l: usize, x: f64, z: f64| l * n + g.idx_at(x, z).unwrap();
        // On the ramp's centre line every cell is walkable at the ramp's height.
        for k in 0..40 {
            let x = 1.025 + 0.05 * k as f64;
            let a = node(0, x, 1.025);
            assert!(w.walkable[a], "x = {x}");
            assert!((w.height[a] - (x - 1.0) / 2.0).abs() < 1e-6);
        }
        // Its top continues onto level 1.
        let top = node(0, 2.975, 1.025);
        let landing = w.continue_to(top, g.idx_at(3.025, 1.025).unwrap()).unwrap();
        assert_eq!(landing, node(1, 3.025, 1.025));
        // Beside the ramp, high up, the drop is an edge: the radius is kept from it.
        assert!(!w.walkable[node(0, 2.5, 0.725)] && w.walkable[node(0, 2.5, 0.775)]);
        // Walking the centre line climbs from level 0 to level 1.
        assert_eq!(w.walk_segment(node(0, 0.5, 1.025), [0.5, 1.025], [3.5, 1.025], |k| w.walkable[k]), Some(node(1, 3.5, 1.025)));
        // The navmesh follows the ramp: every vertex lies on the surface of a node it bounds.
        let mesh = w.navmesh();
        let cells = w.walkable.iter().filter(|&&x| x).count() as f64 * 0.05 * 0.05;
        assert!((area_and_check_up(&mesh) - cells).abs() < 1e-6);
        // (Between ramp cells; the first and last cells' outer corners are means with their
        // flat or missing neighbours.)
        for k in 1..39 {
            let x = 1.025 + 0.05 * k as f64;
            let a = node(0, x, 1.025);
            assert!((w.surface_y(a, x, 1.025) - (x - 1.0) / 2.0).abs() < 1e-6, "x = {x}");
            assert!((w.surface_y(a, x + 0.02, 1.025) - (x + 0.02 - 1.0) / 2.0).abs() < 1e-6, "x = {x}");
        }
        let heights: Vec<f32> = mesh.vertices.iter().map(|v| v[1]).collect();
        assert!(heights.contains(&1.0) && heights.contains(&0.0) && heights.iter().any(|&h| h > 0.4 && h < 0.6));
    }
}
