//! A bounding-volume hierarchy over the scene's triangles: axis-aligned boxes, binary, built
//! top-down by the surface-area heuristic over 16 bins of triangle centroids along the
//! longest axis (a median split where the bins cannot separate the centroids), leaves of at
//! most `LEAF_SIZE` triangles. Nodes are stored depth-first (a node's first child follows it);
//! the triangles are reordered so that every leaf holds a contiguous range. The build is a
//! pure function of the triangle list (ties go to the lower index), so a scene always gets the
//! same tree.
//!
//! Hand-written rather than taken from a crate: the renderer traverses it with a whole image
//! column of rays at once (see `render`), which the BVH crates do not offer, and the tree is
//! seventy lines without a dependency to build.

use crate::mesh::Triangle;

const LEAF_SIZE: usize = 8;
const BINS: usize = 16;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Node {
    pub lo: [f32; 3],
    pub hi: [f32; 3],
    /// Leaf: first triangle; inner node: index of the second child (the first is next).
    pub index: u32,
    /// Number of triangles of a leaf; 0 for an inner node.
    pub count: u32,
}

#[derive(Debug, Clone)]
pub(crate) struct Bvh {
    pub nodes: Vec<Node>,
    /// The triangles in leaf order.
    pub triangles: Vec<Triangle>,
}

#[derive(Debug, Clone, Copy)]
struct Bounds {
    lo: [f32; 3],
    hi: [f32; 3],
}

impl Bounds {
    const EMPTY: Bounds = Bounds { lo: [f32::INFINITY; 3], hi: [f32::NEG_INFINITY; 3] };

    fn grow(&mut self, p: [f32; 3]) {
        self.lo = [0, 1, 2].map(|a| self.lo[a].min(p[a]));
        self.hi = [0, 1, 2].map(|a| self.hi[a].max(p[a]));
    }

    fn join(&mut self, b: &Bounds) {
        self.grow(b.lo);
        self.grow(b.hi);
    }

    fn area(&self) -> f32 {
        let d = [0, 1, 2].map(|a| (self.hi[a] - self.lo[a]).max(0.0));
        d[0] * d[1] + d[1] * d[2] + d[2] * d[0]
    }
}

fn tri_bounds(t: &Triangle) -> Bounds {
    let mut b = Bounds::EMPTY;
    for v in t.v {
        b.grow(v);
    }
    b
}

fn centroid(b: &Bounds) -> [f32; 3] {
    [0, 1, 2].map(|a| 0.5 * (b.lo[a] + b.hi[a]))
}

impl Bvh {
    pub(crate) fn build(triangles: Vec<Triangle>) -> Self {
        let bounds: Vec<Bounds> = triangles.iter().map(tri_bounds).collect();
        let mut order: Vec<u32> = (0..triangles.len() as u32).collect();
        let mut nodes = Vec::with_capacity(2 * triangles.len() / LEAF_SIZE + 1);
        if !triangles.is_empty() {
            build_node(&bounds, &mut order, 0, &mut nodes);
        }
        let triangles = order.iter().map(|&k| triangles[k as usize]).collect();
        Self { nodes, triangles }
    }
}

/// Builds the subtree over `order` (whose first entry is triangle number `first` in leaf
/// order) and appends it to `nodes`.
fn build_node(bounds: &[Bounds], order: &mut [u32], first: usize, nodes: &mut Vec<Node>) {
    let mut b = Bounds::EMPTY;
    let mut cb = Bounds::EMPTY;
    for &k in order.iter() {
        b.join(&bounds[k as usize]);
        cb.grow(centroid(&bounds[k as usize]));
    }
    let me = nodes.len();
    nodes.push(Node { lo: b.lo, hi: b.hi, index: first as u32, count: order.len() as u32 });
    if order.len() <= LEAF_SIZE {
        return;
    }
    let extent = [0, 1, 2].map(|a| cb.hi[a] - cb.lo[a]);
    let axis = (0..3).fold(0, |best, a| if extent[a] > extent[best] { a } else { best });
    let mid = if extent[axis] > 0.0 { sah_split(bounds, order, axis, cb.lo[axis], extent[axis]) } else { None };
    let mid = mid.unwrap_or_else(|| {
        order.sort_by(|&x, &y| centroid(&bounds[x as usize])[axis].total_cmp(&centroid(&bounds[y as usize])[axis]).then(x.cmp(&y)));
        order.len() / 2
    });
    let (left, right) = order.split_at_mut(mid);
    build_node(bounds, left, first, nodes);
    let second = nodes.len();
    build_node(bounds, right, first + mid, nodes);
    nodes[me].index = second as u32;
    nodes[me].count = 0;
}

/// Partitions `order` at the cheapest of the bin boundaries along `axis` (stable, so ties keep
/// index order); the split point, or None when every triangle falls on one side.
fn sah_split(bounds: &[Bounds], order: &mut [u32], axis: usize, lo: f32, extent: f32) -> Option<usize> {
    let bin_of = |k: u32| (((centroid(&bounds[k as usize])[axis] - lo) / extent * BINS as f32) as usize).min(BINS - 1);
    let mut bin_bounds = [Bounds::EMPTY; BINS];
    let mut bin_count = [0usize; BINS];
    for &k in order.iter() {
        let b = bin_of(k);
        bin_bounds[b].join(&bounds[k as usize]);
        bin_count[b] += 1;
    }
    let mut best: Option<(f32, usize)> = None;
    for split in 1..BINS {
        let (mut l, mut r) = (Bounds::EMPTY, Bounds::EMPTY);
        let (mut nl, mut nr) = (0, 0);
        for b in 0..split {
            l.join(&bin_bounds[b]);
            nl += bin_count[b];
        }
        for b in split..BINS {
            r.join(&bin_bounds[b]);
            nr += bin_count[b];
        }
        if nl == 0 || nr == 0 {
            continue;
        }
        let cost = l.area() * nl as f32 + r.area() * nr as f32;
        if best.is_none_or(|(c, _)| cost < c) {
            best = Some((cost, split));
        }
    }
    let (_, split) = best?;
    let (mut left, mut right): (Vec<u32>, Vec<u32>) = order.iter().partition(|&&k| bin_of(k) < split);
    let mid = left.len();
    left.append(&mut right);
    order.copy_from_slice(&left);
    Some(mid)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::mesh::FaceKind;

    #[test]
    fn every_leaf_box_holds_its_triangles_and_every_triangle_is_in_one_leaf() {
        let tris: Vec<Triangle> = (0..200)
            .map(|k| {
                let (x, z) = ((k % 20) as f32 * 0.3, (k / 20) as f32 * 0.7);
                Triangle {
                    v: [[x, 0.0, z], [x + 0.2, 0.1 * (k % 3) as f32, z], [x, 1.0, z + 0.5]],
                    object: k as u16,
                    kind: FaceKind::Side,
                    light: 1.0,
                    base_y: 0.0,
                }
            })
            .collect();
        let bvh = Bvh::build(tris.clone());
        let mut seen = vec![0; tris.len()];
        let mut stack = vec![(0usize, Bounds { lo: bvh.nodes[0].lo, hi: bvh.nodes[0].hi })];
        while let Some((n, parent)) = stack.pop() {
            let node = bvh.nodes[n];
            for a in 0..3 {
                assert!(node.lo[a] >= parent.lo[a] && node.hi[a] <= parent.hi[a]);
            }
            if node.count > 0 {
                assert!(node.count as usize <= LEAF_SIZE);
                for t in &bvh.triangles[node.index as usize..(node.index + node.count) as usize] {
                    seen[usize::from(t.object)] += 1;
                    let b = tri_bounds(t);
                    for a in 0..3 {
                        assert!(b.lo[a] >= node.lo[a] && b.hi[a] <= node.hi[a]);
                    }
                }
            } else {
                let b = Bounds { lo: node.lo, hi: node.hi };
                stack.push((n + 1, b));
                stack.push((node.index as usize, b));
            }
        }
        assert!(seen.iter().all(|&c| c == 1));
        let again = Bvh::build(tris);
        assert_eq!(again.nodes, bvh.nodes);
    }
}
