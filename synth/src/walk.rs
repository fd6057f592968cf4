//! Where the agent may stand: the walkable mask, clearance, line of sight and the navmesh.
//!
//! A cell is walkable when it has floor and the distance from its centre to every blocking cell
//! (no floor, or a solid whose bottom is below the agent's height) exceeds the agent radius,
//! the distance to a cell being the distance to its square. The navmesh is exactly the union of
//! the walkable cells' squares, so a point is on the navmesh iff its cell is walkable.

use cofls_bundle::navmesh::NavMesh;

use crate::grid::Grid;

/// The blocking mask of a grid for an agent of `agent_height_m`.
pub(crate) fn blocking_mask(grid: &Grid, agent_height_m: f64) -> Vec<bool> {
    grid.cells.iter().map(|c| c.blocks(agent_height_m)).collect()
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

/// The walkable mask (see the module doc). Cells within the radius of the grid border are not
/// walkable either, as if the world outside the grid were solid.
pub(crate) fn walkable_mask(grid: &Grid, radius_m: f64, agent_height_m: f64) -> Vec<bool> {
    let blocking = blocking_mask(grid, agent_height_m);
    let mut walk: Vec<bool> = blocking.iter().map(|b| !b).collect();
    let radius_cells = radius_m / grid.cell_m;
    let offsets = disk_offsets(radius_cells);
    let (nx, nz) = (grid.nx as isize, grid.nz as isize);
    for j in 0..grid.nz {
        for i in 0..grid.nx {
            let k = grid.idx(i, j);
            // Only blocking cells on a boundary can be the nearest blocking cell of a free one.
            if !blocking[k] || grid.neighbours8(i, j).all(|(a, b)| blocking[grid.idx(a, b)]) {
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

/// Distance in metres from each cell centre to the nearest blocking cell's square
/// (approximately: exact centre-to-centre distance minus half a cell), 0 on blocking cells.
pub(crate) fn clearance_m(grid: &Grid, agent_height_m: f64) -> Vec<f32> {
    let blocking = blocking_mask(grid, agent_height_m);
    let d2 = squared_edt(&blocking, grid.nx, grid.nz);
    d2.iter().zip(&blocking).map(|(&d, &b)| if b { 0.0 } else { ((d.sqrt() - 0.5).max(0.0) * grid.cell_m) as f32 }).collect()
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

/// Whether every point of the segment a-b (world XZ) lies in a cell for which `ok` holds,
/// sampled finely enough (a quarter cell) that no cell the segment crosses is skipped by more
/// than a corner.
pub(crate) fn segment_clear(grid: &Grid, a: [f64; 2], b: [f64; 2], ok: impl Fn(usize) -> bool) -> bool {
    let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    let steps = ((len / (0.25 * grid.cell_m)).ceil() as usize).max(1);
    (0..=steps).all(|s| {
        let t = s as f64 / steps as f64;
        grid.idx_at(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])).is_some_and(&ok)
    })
}

/// The navmesh: walkable cells merged greedily into maximal rectangles (rows first), two
/// upward-facing triangles each, at the floor height.
pub(crate) fn navmesh(grid: &Grid, walkable: &[bool], floor_y: f64) -> NavMesh {
    let mut used = vec![false; walkable.len()];
    let mut positions: Vec<[f32; 3]> = Vec::new();
    let mut indices: Vec<[u32; 3]> = Vec::new();
    let free = |used: &[bool], i: usize, j: usize| walkable[j * grid.nx + i] && !used[j * grid.nx + i];
    for j in 0..grid.nz {
        for i in 0..grid.nx {
            if !free(&used, i, j) {
                continue;
            }
            let mut i1 = i + 1;
            while i1 < grid.nx && free(&used, i1, j) {
                i1 += 1;
            }
            let mut j1 = j + 1;
            while j1 < grid.nz && (i..i1).all(|a| free(&used, a, j1)) {
                j1 += 1;
            }
            for b in j..j1 {
                for a in i..i1 {
                    used[b * grid.nx + a] = true;
                }
            }
            let corner = |a: usize, b: usize| {
                let p = grid.corner(a, b);
                [p[0] as f32, floor_y as f32, p[1] as f32]
            };
            let base = positions.len() as u32;
            positions.extend([corner(i, j), corner(i, j1), corner(i1, j1), corner(i1, j)]);
            // Counter-clockwise seen from +Y, so the normals point up.
            indices.push([base, base + 1, base + 2]);
            indices.push([base, base + 2, base + 3]);
        }
    }
    NavMesh::from_soup(&positions, &indices)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::grid::Cell;

    fn room() -> Grid {
        let mut g = Grid::new(40, 30, 0.0, 0.0, 0.05);
        for j in 0..30 {
            for i in 0..40 {
                let wall = i < 2 || j < 2 || i >= 38 || j >= 28;
                g.cells[j * 40 + i] = Cell { region: 1, solid: u16::from(wall), bottom_m: 0.0, top_m: 2.6 };
            }
        }
        g
    }

    #[test]
    fn walkable_keeps_the_radius_from_walls() {
        let g = room();
        let w = walkable_mask(&g, 0.18, 1.5);
        // Wall square ends at x = 0.10; cell 5 has its centre at 0.275 (0.175 away), cell 6 at 0.325.
        assert!(!w[g.idx(5, 15)] && w[g.idx(6, 15)]);
        assert!(!w[g.idx(34, 15)] && w[g.idx(33, 15)]);
        let c = clearance_m(&g, 1.5);
        assert!((c[g.idx(6, 15)] - 0.225).abs() < 1e-6, "{}", c[g.idx(6, 15)]);
        assert_eq!(c[g.idx(0, 0)], 0.0);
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

    #[test]
    fn navmesh_is_exactly_the_walkable_area() {
        let g = room();
        let w = walkable_mask(&g, 0.18, 1.5);
        let mesh = navmesh(&g, &w, 0.25);
        let area: f64 = mesh
            .triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|k| mesh.vertices[k as usize]);
                let cross_y = (b[2] - a[2]) * (c[0] - a[0]) - (b[0] - a[0]) * (c[2] - a[2]);
                assert!(cross_y > 0.0, "triangle faces down");
                0.5 * f64::from(cross_y)
            })
            .sum();
        let cells = w.iter().filter(|&&x| x).count() as f64 * 0.05 * 0.05;
        assert!((area - cells).abs() < 1e-6, "{area} vs {cells}");
        assert!(mesh.vertices.iter().all(|v| v[1] == 0.25));
        assert!(segment_clear(&g, [0.5, 0.5], [1.5, 1.0], |k| w[k]));
        assert!(!segment_clear(&g, [0.5, 0.5], [0.05, 0.5], |k| w[k]));
    }
}
