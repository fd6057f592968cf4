//! The labelled grid of one level (storey) of a synthetic scene.
//!
//! Cell (i, j) covers world X in [origin_x + i·cell_m, origin_x + (i+1)·cell_m) and world Z in
//! [origin_z + j·cell_m, origin_z + (j+1)·cell_m); every level of a scene has the same grid
//! geometry. Each cell has a floor region (0 = outside the building), a floor (unless it is
//! `open`: a stairwell opening onto the level below), the heights of its walking surface
//! (`floor_m`, smooth over stairs) and of its visible floor (`tread_m`, the stair treads), its
//! ceiling (the level's, raised by `raise_m` over carved ramps) and at most one solid: an object
//! id with a vertical extent [bottom_m, top_m]. All heights are metres above the level's floor.
//! Walls span floor to ceiling, furniture stands on the floor, wall-hung things (pictures,
//! mirrors, a door lintel) float at a height.

/// One grid cell.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Cell {
    /// Region id (1-based, as in `semantic.json`); 0 = no floor (outside).
    pub region: u16,
    /// Object id of the solid occupying the cell; 0 = none.
    pub solid: u16,
    pub bottom_m: f32,
    pub top_m: f32,
    /// No floor: the cell opens onto the level below (a stairwell).
    pub open: bool,
    /// Height of the walking surface (the navmesh) at the cell centre.
    pub floor_m: f32,
    /// Height of the visible floor (a stair tread; equal to `floor_m` on flat floor).
    pub tread_m: f32,
    /// How much higher than the level's ceiling this cell's ceiling is.
    pub raise_m: f32,
    /// The object whose top the floor is (a staircase); 0 = the region's floor object.
    pub floor_obj: u16,
}

impl Cell {
    /// Whether the cell's solid spans floor to ceiling (compared in f32, the cells' precision).
    pub(crate) fn is_full_height(&self, ceiling_m: f64) -> bool {
        self.solid != 0 && self.bottom_m <= 0.0 && self.top_m >= ceiling_m as f32
    }

    /// Whether the cell has a floor to stand on.
    pub(crate) fn has_floor(&self) -> bool {
        self.region != 0 && !self.open
    }
}

/// An inclusive-exclusive rectangle of cells [i0, i1) x [j0, j1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct CellRect {
    pub i0: usize,
    pub j0: usize,
    pub i1: usize,
    pub j1: usize,
}

impl CellRect {
    pub(crate) fn cells(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        (self.j0..self.j1).flat_map(move |j| (self.i0..self.i1).map(move |i| (i, j)))
    }
    pub(crate) fn width(&self) -> usize {
        self.i1.saturating_sub(self.i0)
    }
    pub(crate) fn depth(&self) -> usize {
        self.j1.saturating_sub(self.j0)
    }
    pub(crate) fn contains(&self, i: usize, j: usize) -> bool {
        i >= self.i0 && i < self.i1 && j >= self.j0 && j < self.j1
    }
}

#[derive(Debug, Clone)]
pub(crate) struct Grid {
    pub nx: usize,
    pub nz: usize,
    pub origin_x: f64,
    pub origin_z: f64,
    pub cell_m: f64,
    pub cells: Vec<Cell>,
}

impl Grid {
    pub(crate) fn new(nx: usize, nz: usize, origin_x: f64, origin_z: f64, cell_m: f64) -> Self {
        Self { nx, nz, origin_x, origin_z, cell_m, cells: vec![Cell::default(); nx * nz] }
    }

    pub(crate) fn len(&self) -> usize {
        self.cells.len()
    }

    pub(crate) fn idx(&self, i: usize, j: usize) -> usize {
        j * self.nx + i
    }

    pub(crate) fn ij(&self, idx: usize) -> (usize, usize) {
        (idx % self.nx, idx / self.nx)
    }

    pub(crate) fn cell(&self, i: usize, j: usize) -> &Cell {
        &self.cells[j * self.nx + i]
    }

    pub(crate) fn cell_mut(&mut self, i: usize, j: usize) -> &mut Cell {
        let nx = self.nx;
        &mut self.cells[j * nx + i]
    }

    /// The cell containing world (x, z), if inside the grid.
    pub(crate) fn cell_at(&self, x: f64, z: f64) -> Option<(usize, usize)> {
        let gx = (x - self.origin_x) / self.cell_m;
        let gz = (z - self.origin_z) / self.cell_m;
        // Truncation is floor() for non-negative values, and much cheaper on the render path.
        if !(gx >= 0.0 && gz >= 0.0 && gx.is_finite() && gz.is_finite()) {
            return None;
        }
        let (i, j) = (gx as usize, gz as usize);
        (i < self.nx && j < self.nz).then_some((i, j))
    }

    pub(crate) fn idx_at(&self, x: f64, z: f64) -> Option<usize> {
        self.cell_at(x, z).map(|(i, j)| self.idx(i, j))
    }

    /// World (x, z) of the centre of cell (i, j).
    pub(crate) fn centre(&self, i: usize, j: usize) -> [f64; 2] {
        [self.origin_x + (i as f64 + 0.5) * self.cell_m, self.origin_z + (j as f64 + 0.5) * self.cell_m]
    }

    /// World (x, z) of grid corner (i, j) (the low corner of cell (i, j)).
    pub(crate) fn corner(&self, i: usize, j: usize) -> [f64; 2] {
        [self.origin_x + i as f64 * self.cell_m, self.origin_z + j as f64 * self.cell_m]
    }

    /// The 8 neighbours of a cell that lie inside the grid.
    pub(crate) fn neighbours8(&self, i: usize, j: usize) -> impl Iterator<Item = (usize, usize)> + '_ {
        const D: [(isize, isize); 8] = [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)];
        D.iter().filter_map(move |&(di, dj)| {
            let (ni, nj) = (i as isize + di, j as isize + dj);
            (ni >= 0 && nj >= 0 && (ni as usize) < self.nx && (nj as usize) < self.nz).then_some((ni as usize, nj as usize))
        })
    }

    /// Cells whose centre is within `radius_m` of the segment a-b (world XZ), clipped to the grid.
    pub(crate) fn cells_near_segment(&self, a: [f64; 2], b: [f64; 2], radius_m: f64) -> Vec<(usize, usize)> {
        let lo = [a[0].min(b[0]) - radius_m, a[1].min(b[1]) - radius_m];
        let hi = [a[0].max(b[0]) + radius_m, a[1].max(b[1]) + radius_m];
        let to_i = |v: f64, o: f64, n: usize| (((v - o) / self.cell_m).floor().max(0.0) as usize).min(n);
        let (i0, i1) = (to_i(lo[0], self.origin_x, self.nx), (to_i(hi[0], self.origin_x, self.nx) + 1).min(self.nx));
        let (j0, j1) = (to_i(lo[1], self.origin_z, self.nz), (to_i(hi[1], self.origin_z, self.nz) + 1).min(self.nz));
        let mut out = Vec::new();
        for j in j0..j1 {
            for i in i0..i1 {
                if point_segment_distance(self.centre(i, j), a, b) <= radius_m {
                    out.push((i, j));
                }
            }
        }
        out
    }
}

/// Euclidean distance from p to the segment a-b in the plane.
pub(crate) fn point_segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dz) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dz * dz;
    let t = if len2 > 0.0 { (((p[0] - a[0]) * dx + (p[1] - a[1]) * dz) / len2).clamp(0.0, 1.0) } else { 0.0 };
    let (qx, qz) = (a[0] + t * dx, a[1] + t * dz);
    ((p[0] - qx).powi(2) + (p[1] - qz).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn world_and_cell_coordinates_agree() {
        let g = Grid::new(10, 8, -1.0, 2.0, 0.5);
        assert_eq!(g.cell_at(-1.0, 2.0), Some((0, 0)));
        assert_eq!(g.cell_at(-0.26, 2.74), Some((1, 1)));
        assert_eq!(g.cell_at(4.0, 2.0), None);
        assert_eq!(g.cell_at(-1.01, 2.0), None);
        assert_eq!(g.centre(1, 1), [-0.25, 2.75]);
        assert_eq!(g.ij(g.idx(3, 5)), (3, 5));
        assert_eq!(g.neighbours8(0, 0).count(), 3);
        let near = g.cells_near_segment([0.0, 3.0], [2.0, 3.0], 0.3);
        assert!(near.iter().all(|&(i, j)| point_segment_distance(g.centre(i, j), [0.0, 3.0], [2.0, 3.0]) <= 0.3));
        assert!(near.contains(&(2, 1)) && near.contains(&(5, 2)) && !near.contains(&(6, 2)));
    }
}
