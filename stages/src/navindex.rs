//! A spatial index over a scene's navmesh triangles (world XZ buckets), for rasterising the
//! triangles near an agent and for navigability queries at points.

use cofls_bundle::navmesh::NavMesh;

/// Triangles with world coordinates, bucketed on a square XZ grid (CSR layout).
#[derive(Debug, Clone)]
pub struct NavIndex {
    pub triangles: Vec<[[f64; 3]; 3]>,
    origin_xz: [f64; 2],
    bucket_m: f64,
    nx: usize,
    nz: usize,
    starts: Vec<u32>,
    items: Vec<u32>,
}

impl NavIndex {
    pub fn new(mesh: &NavMesh, bucket_m: f64) -> Self {
        let triangles: Vec<[[f64; 3]; 3]> = mesh.triangles.iter().map(|t| t.map(|i| mesh.vertices[i as usize].map(f64::from))).collect();
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for v in triangles.iter().flatten() {
            lo = [lo[0].min(v[0]), lo[1].min(v[2])];
            hi = [hi[0].max(v[0]), hi[1].max(v[2])];
        }
        if triangles.is_empty() {
            lo = [0.0; 2];
            hi = [0.0; 2];
        }
        let nx = (((hi[0] - lo[0]) / bucket_m).floor() as usize + 1).min(1 << 14);
        let nz = (((hi[1] - lo[1]) / bucket_m).floor() as usize + 1).min(1 << 14);
        let mut index = Self { triangles, origin_xz: lo, bucket_m, nx, nz, starts: vec![0; nx * nz + 1], items: Vec::new() };
        index.fill_buckets();
        index
    }

    fn bucket_range(&self, lo: [f64; 2], hi: [f64; 2]) -> ([usize; 2], [usize; 2]) {
        let cell = |v: f64, o: f64, n: usize| (((v - o) / self.bucket_m).floor().max(0.0) as usize).min(n - 1);
        (
            [cell(lo[0], self.origin_xz[0], self.nx), cell(lo[1], self.origin_xz[1], self.nz)],
            [cell(hi[0], self.origin_xz[0], self.nx), cell(hi[1], self.origin_xz[1], self.nz)],
        )
    }

    fn fill_buckets(&mut self) {
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); self.nx * self.nz];
        for (t, tri) in self.triangles.iter().enumerate() {
            let lo = [tri.iter().map(|v| v[0]).fold(f64::INFINITY, f64::min), tri.iter().map(|v| v[2]).fold(f64::INFINITY, f64::min)];
            let hi =
                [tri.iter().map(|v| v[0]).fold(f64::NEG_INFINITY, f64::max), tri.iter().map(|v| v[2]).fold(f64::NEG_INFINITY, f64::max)];
            let (a, b) = self.bucket_range(lo, hi);
            for z in a[1]..=b[1] {
                for x in a[0]..=b[0] {
                    lists[z * self.nx + x].push(t as u32);
                }
            }
        }
        let mut items = Vec::new();
        for (i, l) in lists.iter().enumerate() {
            self.starts[i] = items.len() as u32;
            items.extend_from_slice(l);
        }
        self.starts[lists.len()] = items.len() as u32;
        self.items = items;
    }

    /// Indices of triangles whose bounding box may overlap the XZ box, each once, unsorted (in
    /// bucket order, then first appearance). `seen` is a reusable buffer (all false between
    /// calls) that marks the triangles already taken.
    pub fn triangles_in_box(&self, lo: [f64; 2], hi: [f64; 2], out: &mut Vec<u32>, seen: &mut Vec<bool>) {
        out.clear();
        if self.triangles.is_empty() {
            return;
        }
        seen.resize(self.triangles.len(), false);
        let (a, b) = self.bucket_range(lo, hi);
        for z in a[1]..=b[1] {
            for x in a[0]..=b[0] {
                let i = z * self.nx + x;
                for &t in &self.items[self.starts[i] as usize..self.starts[i + 1] as usize] {
                    if let Some(taken) = seen.get_mut(t as usize).filter(|taken| !**taken) {
                        *taken = true;
                        out.push(t);
                    }
                }
            }
        }
        for &t in out.iter() {
            seen[t as usize] = false;
        }
    }

    /// The navmesh height at (x, z) nearest to `near_y` among triangles whose height there is
    /// within `tol_m` of it; `None` if the point is not navigable at that level.
    pub fn height_near(&self, x: f64, z: f64, near_y: f64, tol_m: f64) -> Option<f64> {
        if self.triangles.is_empty() {
            return None;
        }
        let (a, _) = self.bucket_range([x, z], [x, z]);
        let i = a[1] * self.nx + a[0];
        let mut best: Option<f64> = None;
        for &t in &self.items[self.starts[i] as usize..self.starts[i + 1] as usize] {
            if let Some(h) = height_in_triangle(&self.triangles[t as usize], x, z) {
                if (h - near_y).abs() <= tol_m && best.is_none_or(|b| (h - near_y).abs() < (b - near_y).abs()) {
                    best = Some(h);
                }
            }
        }
        best
    }

    pub fn is_navigable(&self, x: f64, z: f64, near_y: f64, tol_m: f64) -> bool {
        self.height_near(x, z, near_y, tol_m).is_some()
    }
}

/// Height of the triangle's plane at (x, z) if (x, z) lies inside its XZ projection (edges
/// included, with a tiny tolerance so shared edges are never gaps).
pub fn height_in_triangle(t: &[[f64; 3]; 3], x: f64, z: f64) -> Option<f64> {
    let [a, b, c] = t;
    let det = (b[2] - c[2]) * (a[0] - c[0]) + (c[0] - b[0]) * (a[2] - c[2]);
    if det.abs() < 1e-12 {
        return None;
    }
    let l0 = ((b[2] - c[2]) * (x - c[0]) + (c[0] - b[0]) * (z - c[2])) / det;
    let l1 = ((c[2] - a[2]) * (x - c[0]) + (a[0] - c[0]) * (z - c[2])) / det;
    let l2 = 1.0 - l0 - l1;
    const EPS: f64 = 1e-9;
    (l0 >= -EPS && l1 >= -EPS && l2 >= -EPS).then(|| l0 * a[1] + l1 * b[1] + l2 * c[1])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_floors() -> NavMesh {
        NavMesh {
            vertices: vec![
                [0.0, 0.0, 0.0],
                [4.0, 0.0, 0.0],
                [4.0, 0.0, 4.0],
                [0.0, 0.0, 4.0],
                [0.0, 3.0, 0.0],
                [4.0, 3.0, 0.0],
                [4.0, 3.0, 4.0],
            ],
            triangles: vec![[0, 1, 2], [0, 2, 3], [4, 5, 6]],
        }
    }

    #[test]
    fn navigability_respects_floor_level() {
        let idx = NavIndex::new(&two_floors(), 1.0);
        assert_eq!(idx.height_near(1.0, 1.0, 0.1, 0.5), Some(0.0));
        assert_eq!(idx.height_near(3.0, 1.0, 2.9, 0.5), Some(3.0));
        assert_eq!(idx.height_near(1.0, 3.0, 2.9, 0.5), None, "upper floor covers only one triangle");
        assert!(!idx.is_navigable(5.0, 1.0, 0.0, 0.5));
        assert!(idx.is_navigable(2.0, 2.0, 0.0, 0.5), "a point on the shared diagonal");
        let (mut out, mut seen) = (Vec::new(), Vec::new());
        idx.triangles_in_box([0.0, 0.0], [0.5, 0.5], &mut out, &mut seen);
        out.sort_unstable();
        assert_eq!(out, vec![0, 1, 2]);
        assert!(seen.iter().all(|&s| !s), "the buffer is clear again");
        // A box over many buckets lists each triangle once.
        idx.triangles_in_box([-1.0, -1.0], [5.0, 5.0], &mut out, &mut seen);
        out.sort_unstable();
        assert_eq!(out, vec![0, 1, 2]);
    }
}
