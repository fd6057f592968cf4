//! The renderer: RGB, z-depth and semantic ids of a pinhole camera, by ray casting against the
//! scene's triangle mesh through its bounding-volume hierarchy.
//!
//! Camera: at the agent foot + (0, camera_height_m, 0), the agent's yaw, zero pitch and roll,
//! HFOV `hfov`, square pixels, focal f = (W/2)/tan(hfov/2), principal point (W/2, H/2). Pixel
//! (u, v) (column u, row v from the top) has the camera-frame ray ((u+0.5-W/2)/f,
//! -(v+0.5-H/2)/f, -1), camera x right, y up, looking down -z; so column u grows to the agent's
//! right. Depth is z-depth along the optical axis in millimetres, clipped to depth_max_m, 0
//! only where a ray hits nothing.
//!
//! With zero pitch the rays of one image column lie in one vertical plane, through the camera
//! along the column's horizontal direction d; a point of that plane is (t, y): t·d away
//! horizontally (t is the z-depth) at height y, and the ray of row v is y = cam_y + b_v·t. The
//! column's rays traverse the BVH together: a node is entered for the contiguous range of rows
//! whose rays meet its box (a box meets the plane in a convex region, which the rays cross in
//! an interval of slopes), nearer child first, and rows whose nearest hit is already closer
//! than a node are trimmed from its range. A triangle meets the plane in a segment; each row
//! of its slope range intersects that segment exactly, and keeps the nearest hit (ties to the
//! first triangle found, so a frame is a pure function of the scene and pose).

use crate::bvh::Bvh;
use crate::mesh::{self, FaceKind, Triangle};
use crate::pose::Pose;
use crate::scene::Scene;

/// The sensor, in the terms of `bundle.json`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Camera {
    pub width: u32,
    pub height: u32,
    pub hfov_rad: f64,
    /// Above the agent foot.
    pub height_m: f64,
    pub depth_max_m: f64,
}

impl Camera {
    pub(crate) fn from_meta(meta: &cofls_bundle::BundleMeta) -> Self {
        Self {
            width: meta.sensor.depth[0],
            height: meta.sensor.depth[1],
            hfov_rad: meta.sensor.hfov_deg.to_radians(),
            height_m: meta.sensor.camera_height_m,
            depth_max_m: meta.sensor.depth_max_m,
        }
    }

    pub(crate) fn focal_px(&self) -> f64 {
        0.5 * f64::from(self.width) / (0.5 * self.hfov_rad).tan()
    }

    /// Camera-frame ray of pixel (u, v) with unit forward component: (right, up, -1).
    #[cfg(test)]
    pub(crate) fn ray(&self, u: u32, v: u32) -> [f64; 3] {
        let f = self.focal_px();
        [(f64::from(u) + 0.5 - 0.5 * f64::from(self.width)) / f, -(f64::from(v) + 0.5 - 0.5 * f64::from(self.height)) / f, -1.0]
    }
}

/// One rendered frame, row-major from the top-left pixel.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Frame {
    pub rgb: Vec<u8>,
    pub depth_mm: Vec<u16>,
    pub semantic: Vec<u16>,
}

/// A scene ready to render: its mesh in a BVH and the colour of every object.
#[derive(Debug, Clone)]
pub(crate) struct RenderScene {
    bvh: Bvh,
    /// Base colour by object id (index 0 unused).
    rgb: Vec<[f32; 3]>,
    ceiling_m: f32,
}

impl RenderScene {
    pub(crate) fn new(scene: &Scene) -> Self {
        let bvh = Bvh::build(mesh::build(scene));
        let mut rgb = vec![[0.5; 3]; scene.objects.len() + 1];
        for o in &scene.objects {
            rgb[usize::from(o.id)] = o.rgb;
        }
        Self { bvh, rgb, ceiling_m: scene.ceiling_m as f32 }
    }

    #[cfg(test)]
    pub(crate) fn triangle_count(&self) -> usize {
        self.bvh.triangles.len()
    }
}

/// Hits nearer than this (metres of z-depth) are ignored.
const T_NEAR: f32 = 1e-3;
/// Slack of the segment parameter when a row meets a triangle's segment (shared edges).
const S_EPS: f32 = 1e-5;

/// One image column's rays.
struct ColumnRays<'a> {
    /// Camera position.
    o: [f32; 3],
    /// Horizontal direction (unit forward component), its inverse per axis (0 where the
    /// component is 0) and 1 / |d|^2.
    d: [f32; 2],
    inv_d: [f32; 2],
    inv_d2: f32,
    /// Slope of every row's ray (decreasing down the image) and its inverse, and the row of
    /// slope 0.
    slope: &'a [f32],
    inv_slope: &'a [f32],
    centre_row: f32,
    focal_px: f32,
}

impl ColumnRays<'_> {
    /// Rows whose slope lies in [b_lo, b_hi], widened by one row, within [v0, v1].
    fn rows(&self, b_lo: f32, b_hi: f32, v0: usize, v1: usize) -> Option<(usize, usize)> {
        let top = self.centre_row - b_hi * self.focal_px - 1.0;
        let bottom = self.centre_row - b_lo * self.focal_px + 1.0;
        if !(bottom >= v0 as f32 && top <= v1 as f32) {
            return None;
        }
        let lo = if top > v0 as f32 { top.ceil() as usize } else { v0 };
        let hi = if bottom < v1 as f32 { bottom.floor() as usize } else { v1 };
        (lo <= hi).then_some((lo, hi))
    }

    /// The z-depth interval over which the column plane crosses a box's XZ extent, and the
    /// rows whose rays meet the box there.
    fn enter(&self, lo: [f32; 3], hi: [f32; 3], v0: usize, v1: usize) -> Option<(f32, usize, usize)> {
        let (mut t0, mut t1) = (T_NEAR, f32::INFINITY);
        for (a, k) in [(0usize, 0usize), (2, 1)] {
            let d = self.d[k];
            if d == 0.0 {
                if self.o[a] < lo[a] || self.o[a] > hi[a] {
                    return None;
                }
            } else {
                let inv = self.inv_d[k];
                let (ta, tb) = ((lo[a] - self.o[a]) * inv, (hi[a] - self.o[a]) * inv);
                t0 = t0.max(ta.min(tb));
                t1 = t1.min(ta.max(tb));
            }
        }
        if t1 < t0 {
            return None;
        }
        let (ylo, yhi) = (lo[1] - self.o[1], hi[1] - self.o[1]);
        let b_lo = if ylo < 0.0 { ylo / t0 } else { ylo / t1 };
        let b_hi = if yhi > 0.0 { yhi / t0 } else { yhi / t1 };
        let (r0, r1) = self.rows(b_lo, b_hi, v0, v1)?;
        Some((t0, r0, r1))
    }

    /// The segment in which the column plane cuts a triangle, as ((t, y - cam_y), (t, y - cam_y))
    /// with t >= T_NEAR, or None.
    fn cut(&self, tri: &Triangle) -> Option<([f32; 2], [f32; 2])> {
        let dist = tri.v.map(|v| (v[0] - self.o[0]) * self.d[1] - (v[2] - self.o[2]) * self.d[0]);
        if (dist[0] > 0.0 && dist[1] > 0.0 && dist[2] > 0.0) || (dist[0] < 0.0 && dist[1] < 0.0 && dist[2] < 0.0) {
            return None;
        }
        let plane = |v: [f32; 3]| [((v[0] - self.o[0]) * self.d[0] + (v[2] - self.o[2]) * self.d[1]) * self.inv_d2, v[1] - self.o[1]];
        let mut pts: [[f32; 2]; 3] = [[0.0; 2]; 3];
        let mut n = 0;
        for (a, b) in [(0, 1), (1, 2), (2, 0)] {
            let (da, db) = (dist[a], dist[b]);
            if da == 0.0 {
                if n < 3 {
                    pts[n] = plane(tri.v[a]);
                    n += 1;
                }
            } else if (da < 0.0) != (db < 0.0) && db != 0.0 {
                let s = da / (da - db);
                let (va, vb) = (tri.v[a], tri.v[b]);
                if n < 3 {
                    pts[n] = plane([va[0] + s * (vb[0] - va[0]), va[1] + s * (vb[1] - va[1]), va[2] + s * (vb[2] - va[2])]);
                    n += 1;
                }
            }
        }
        if n < 2 {
            return None;
        }
        if n == 3 {
            // A vertex on the plane and the opposite edge crossing it: keep the two farthest.
            let d = |p: [f32; 2], q: [f32; 2]| (p[0] - q[0]).abs() + (p[1] - q[1]).abs();
            let (d01, d02, d12) = (d(pts[0], pts[1]), d(pts[0], pts[2]), d(pts[1], pts[2]));
            if d02 >= d01 && d02 >= d12 {
                pts[1] = pts[2];
            } else if d12 > d01 {
                pts[0] = pts[2];
            }
        }
        let (mut p, mut q) = (pts[0], pts[1]);
        if p[0] < T_NEAR && q[0] < T_NEAR {
            return None;
        }
        // Clip the part behind the near limit.
        let clip = |a: [f32; 2], b: [f32; 2]| {
            let s = (T_NEAR - a[0]) / (b[0] - a[0]);
            [T_NEAR, a[1] + s * (b[1] - a[1])]
        };
        if p[0] < T_NEAR {
            p = clip(p, q);
        } else if q[0] < T_NEAR {
            q = clip(q, p);
        }
        Some((p, q))
    }
}

/// Per-row nearest hits of one column.
struct ColumnHits {
    t: Vec<f32>,
    tri: Vec<u32>,
}

const NO_HIT: u32 = u32::MAX;

fn trace_column(bvh: &Bvh, rays: &ColumnRays, hits: &mut ColumnHits, stack: &mut Vec<(u32, f32, usize, usize)>) {
    let h = rays.slope.len();
    hits.t.clear();
    hits.t.resize(h, f32::INFINITY);
    hits.tri.clear();
    hits.tri.resize(h, NO_HIT);
    let Some(root) = bvh.nodes.first() else { return };
    let Some((t0, r0, r1)) = rays.enter(root.lo, root.hi, 0, h - 1) else { return };
    stack.clear();
    stack.push((0, t0, r0, r1));
    while let Some((n, t0, mut r0, mut r1)) = stack.pop() {
        while r0 <= r1 && hits.t[r0] <= t0 {
            r0 += 1;
        }
        while r1 > r0 && hits.t[r1] <= t0 {
            r1 -= 1;
        }
        if r0 > r1 {
            continue;
        }
        let node = &bvh.nodes[n as usize];
        if node.count > 0 {
            let first = node.index as usize;
            for k in first..first + node.count as usize {
                hit_triangle(&bvh.triangles[k], k as u32, rays, hits, r0, r1);
            }
            continue;
        }
        let (a, b) = (n as usize + 1, node.index as usize);
        let ea = rays.enter(bvh.nodes[a].lo, bvh.nodes[a].hi, r0, r1);
        let eb = rays.enter(bvh.nodes[b].lo, bvh.nodes[b].hi, r0, r1);
        match (ea, eb) {
            (Some(x), Some(y)) => {
                let (near, far) = if x.0 <= y.0 { ((a, x), (b, y)) } else { ((b, y), (a, x)) };
                stack.push((far.0 as u32, far.1 .0, far.1 .1, far.1 .2));
                stack.push((near.0 as u32, near.1 .0, near.1 .1, near.1 .2));
            }
            (Some(x), None) => stack.push((a as u32, x.0, x.1, x.2)),
            (None, Some(y)) => stack.push((b as u32, y.0, y.1, y.2)),
            (None, None) => {}
        }
    }
}

fn hit_triangle(tri: &Triangle, k: u32, rays: &ColumnRays, hits: &mut ColumnHits, r0: usize, r1: usize) {
    let Some((p, q)) = rays.cut(tri) else { return };
    let (bp, bq) = (p[1] / p[0], q[1] / q[0]);
    let Some((v0, v1)) = rays.rows(bp.min(bq), bp.max(bq), r0, r1) else { return };
    // The mesh's faces are horizontal or vertical: their segments have constant height or
    // constant z-depth, where a row's hit needs no division.
    if tri.v[0][1] == tri.v[1][1] && tri.v[1][1] == tri.v[2][1] {
        let y = 0.5 * (p[1] + q[1]);
        let (t_lo, t_hi) = (p[0].min(q[0]), p[0].max(q[0]));
        let slack = S_EPS * (t_hi - t_lo).max(1.0);
        for v in v0..=v1 {
            let t = y * rays.inv_slope[v];
            if t >= t_lo - slack && t <= t_hi + slack && t >= T_NEAR && t < hits.t[v] {
                hits.t[v] = t;
                hits.tri[v] = k;
            }
        }
        return;
    }
    let (dt, dy) = (q[0] - p[0], q[1] - p[1]);
    if dt.abs() <= S_EPS * p[0].max(q[0]) {
        let t = 0.5 * (p[0] + q[0]);
        let (y_lo, y_hi) = (p[1].min(q[1]), p[1].max(q[1]));
        let slack = S_EPS * (y_hi - y_lo).max(1.0);
        if t < T_NEAR {
            return;
        }
        for v in v0..=v1 {
            let y = rays.slope[v] * t;
            if y >= y_lo - slack && y <= y_hi + slack && t < hits.t[v] {
                hits.t[v] = t;
                hits.tri[v] = k;
            }
        }
        return;
    }
    for v in v0..=v1 {
        let b = rays.slope[v];
        let denom = dy - b * dt;
        if denom == 0.0 {
            continue;
        }
        let s = (b * p[0] - p[1]) / denom;
        if !(-S_EPS..=1.0 + S_EPS).contains(&s) {
            continue;
        }
        let t = p[0] + s * dt;
        if t >= T_NEAR && t < hits.t[v] {
            hits.t[v] = t;
            hits.tri[v] = k;
        }
    }
}

/// Renders one frame of a scene from `pose`.
pub(crate) fn render(rs: &RenderScene, pose: &Pose, cam: &Camera) -> Frame {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let mut frame = Frame { rgb: vec![0; 3 * w * h], depth_mm: vec![0; w * h], semantic: vec![0; w * h] };
    let f = cam.focal_px();
    let fwd = pose.forward_xz();
    let right = [pose.yaw_rad.cos(), -pose.yaw_rad.sin()];
    let cam_y = pose.position[1] + cam.height_m;
    let o = [pose.position[0] as f32, cam_y as f32, pose.position[2] as f32];
    let slope: Vec<f32> = (0..h).map(|v| (-(v as f64 + 0.5 - 0.5 * h as f64) / f) as f32).collect();
    let inv_slope: Vec<f32> = slope.iter().map(|&b| 1.0 / b).collect();
    let max_mm = (cam.depth_max_m * 1000.0).round().clamp(1.0, 65535.0) as f32;
    let mut hits = ColumnHits { t: Vec::with_capacity(h), tri: Vec::with_capacity(h) };
    let mut stack = Vec::with_capacity(64);
    for u in 0..w {
        let a = (u as f64 + 0.5 - 0.5 * w as f64) / f;
        let d = [fwd[0] + a * right[0], fwd[1] + a * right[1]];
        let rays = ColumnRays {
            o,
            d: [d[0] as f32, d[1] as f32],
            inv_d: d.map(|c| if c == 0.0 { 0.0 } else { (1.0 / c) as f32 }),
            inv_d2: (1.0 / (d[0] * d[0] + d[1] * d[1])) as f32,
            slope: &slope,
            inv_slope: &inv_slope,
            centre_row: (0.5 * h as f64 - 0.5) as f32,
            focal_px: f as f32,
        };
        trace_column(&rs.bvh, &rays, &mut hits, &mut stack);
        for (v, (&k, &t)) in hits.tri.iter().zip(&hits.t).enumerate() {
            if k == NO_HIT {
                continue;
            }
            let tri = &rs.bvh.triangles[k as usize];
            let px = v * w + u;
            // Equal to round() for positive depths, without the library call.
            frame.depth_mm[px] = (t * 1000.0 + 0.5).clamp(1.0, max_mm) as u16;
            frame.semantic[px] = tri.object;
            let y = o[1] + slope[v] * t;
            let p = [o[0] + t * rays.d[0], o[2] + t * rays.d[1]];
            let rgb = shade(rs, tri, t, y, p);
            frame.rgb[3 * px..3 * px + 3].copy_from_slice(&rgb);
        }
    }
    frame
}

/// floor() as an integer by truncation and correction (a library call otherwise).
fn floor_i64(x: f32) -> i64 {
    let t = x as i64;
    t - i64::from((t as f32) > x)
}

/// Colour of a hit at z-depth `t`, height `y` and world XZ `p`.
fn shade(rs: &RenderScene, tri: &Triangle, t: f32, y: f32, p: [f32; 2]) -> [u8; 3] {
    let light = match tri.kind {
        // A little darker near the floor, as under indirect light.
        FaceKind::Side => tri.light * (0.88 + 0.12 * ((y - tri.base_y) / rs.ceiling_m).clamp(0.0, 1.0)),
        FaceKind::Top => 1.05,
        FaceKind::Bottom => 0.55,
        FaceKind::Floor => {
            // A 0.5 m checker so that motion is visible on the floor.
            let checker = (floor_i64(2.0 * p[0]) + floor_i64(2.0 * p[1])) & 1;
            0.92 + 0.1 * checker as f32
        }
        FaceKind::Ceiling => 0.9,
    };
    let base = rs.rgb.get(usize::from(tri.object)).copied().unwrap_or([0.5; 3]);
    let lit = light / (1.0 + 0.05 * t);
    // `as u8` saturates; +0.5 rounds (values are never negative). No `round()`: without SSE4.1
    // it is a library call.
    base.map(|c| (c * lit * 255.0 + 0.5) as u8)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::grid::{CellRect, Grid};

    /// A 6 m x 4 m room, x in [0, 6], z in [0, 4], 0.1 m walls; a table in one corner and a
    /// stair of 0.25 m treads and 0.2 m risers from x = 2 to 3.25 along z in [0.5, 1.5].
    fn room() -> (Scene, u16, u16) {
        let mut s = Scene::new("t", Grid::new(120, 80, 0.0, 0.0, 0.05), 0.0);
        let r = s.add_region("kitchen", 0).unwrap();
        for j in 0..80 {
            for i in 0..120 {
                s.grid_mut(0).cell_mut(i, j).region = r;
                if i < 2 || j < 2 || i >= 118 || j >= 78 {
                    s.set_wall(0, i, j, 0.0);
                }
            }
        }
        let table = s.add_furniture(0, "table", r, CellRect { i0: 100, j0: 60, i1: 110, j1: 70 }, [0.0, 0.75]).unwrap();
        let stairs = s.add_stairs(r, 1.0).unwrap();
        for j in 10..30 {
            for i in 40..65 {
                let c = s.grid_mut(0).cell_mut(i, j);
                c.tread_m = 0.2 * ((i - 40) / 5 + 1) as f32;
                c.floor_m = c.tread_m;
                c.floor_obj = stairs;
            }
        }
        (s, table, stairs)
    }

    fn cam() -> Camera {
        Camera { width: 224, height: 224, hfov_rad: 90f64.to_radians(), height_m: 1.25, depth_max_m: 10.0 }
    }

    fn at(fr: &Frame, u: usize, v: usize) -> (u16, u16) {
        (fr.depth_mm[v * 224 + u], fr.semantic[v * 224 + u])
    }

    #[test]
    fn facing_a_wall_gives_its_distance_as_constant_z_depth() {
        let (s, _, _) = room();
        let rs = RenderScene::new(&s);
        // Facing -Z (yaw 0) from z = 2.1: the wall face is at z = 0.1, 2.0 m ahead.
        let pose = Pose { position: [4.0, 0.0, 2.1], yaw_rad: 0.0 };
        let fr = render(&rs, &pose, &cam());
        let wall = s.regions[0].wall_obj;
        assert_eq!(at(&fr, 112, 112), (2000, wall));
        // Fronto-parallel wall: same z-depth in every column that sees it at the horizon.
        for u in [10, 60, 111, 150, 213] {
            assert_eq!(at(&fr, u, 112), (2000, wall), "column {u}");
        }
        // The bottom-centre pixel sees the floor at 1.25/slope, and carries the floor id.
        let b = cam().ray(112, 223)[1];
        let (d, id) = at(&fr, 112, 223);
        assert_eq!(id, s.regions[0].floor_obj);
        assert_eq!(d, ((1.25 / -b) * 1000.0).round() as u16);
        // The top row sees the ceiling at (2.6 - 1.25) / slope.
        let b = cam().ray(112, 0)[1];
        assert_eq!(at(&fr, 112, 0), (((1.35 / b) * 1000.0).round() as u16, s.regions[0].ceiling_obj));
    }

    #[test]
    fn a_stairs_risers_and_treads_are_seen_at_their_depths() {
        let (s, _, stairs) = room();
        let rs = RenderScene::new(&s);
        // Facing +X (yaw -90 deg) from x = 0.5 along z = 1.0: the first riser is at x = 2.0.
        let pose = Pose { position: [0.5, 0.0, 1.0], yaw_rad: -std::f64::consts::FRAC_PI_2 };
        let fr = render(&rs, &pose, &cam());
        let (mut risers, mut treads) = (0, 0);
        for v in 112..224 {
            let b = cam().ray(112, v)[1];
            // The first surface of the first two steps along the ray y = 1.25 + b t (t = x - 0.5).
            let expected = (0..2).find_map(|k| {
                let (x, y0, y1) = (2.0 + 0.25 * k as f64, 0.2 * k as f64, 0.2 * (k + 1) as f64);
                let t = x - 0.5;
                let y = 1.25 + b * t;
                if (y0..=y1).contains(&y) {
                    return Some((t, true));
                }
                let t_tread = (y1 - 1.25) / b;
                (t_tread >= t && t_tread <= t + 0.25).then_some((t_tread, false))
            });
            let Some((t, riser)) = expected else { continue };
            let (d, id) = at(&fr, 112, v as usize);
            assert_eq!(id, stairs, "row {v}");
            assert!((f64::from(d) - 1000.0 * t).abs() <= 1.0, "row {v}: {d} mm, expected {:.1}", 1000.0 * t);
            if riser {
                assert_eq!(d, (1000.0 * t).round() as u16, "a riser is fronto-parallel");
                risers += 1;
            } else {
                treads += 1;
            }
        }
        assert!(risers >= 5 && treads >= 5, "{risers} riser rows, {treads} tread rows");
    }

    #[test]
    fn a_box_is_seen_exactly_where_its_faces_project() {
        let (s, table, _) = room();
        let rs = RenderScene::new(&s);
        // Table footprint x in [5.0, 5.5], z in [3.0, 3.5], top at 0.75. From (4.0, 3.25) facing
        // +X the near face x = 5 spans y in [0, 0.75] at z-depth 1.0; the top is seen beyond.
        let pose = Pose { position: [4.0, 0.0, 3.25], yaw_rad: -std::f64::consts::FRAC_PI_2 };
        let fr = render(&rs, &pose, &cam());
        let f = cam().focal_px();
        for v in 0..224 {
            for u in 0..224 {
                let [a, b, _] = cam().ray(u, v);
                // Ray (t, 1.25 + b t, a t) hits the near face at t = 1 if |a| <= 0.25 and the
                // height is within the box; or the top face y = 0.75 at t = -0.5 / b within it.
                let near = a.abs() <= 0.25 && (0.0..=0.75).contains(&(1.25 + b));
                let t_top = -0.5 / b;
                let top = b < 0.0 && (1.0..=1.5).contains(&t_top) && (a * t_top).abs() <= 0.25;
                let margin = 1.5 / f;
                let edge = (a.abs() - 0.25).abs() < margin || (1.25 + b - 0.75).abs() < margin || (1.25 + b).abs() < margin;
                let t_edge = (t_top - 1.5).abs() < 2.0 * margin * t_top * t_top || ((a * t_top).abs() - 0.25).abs() < 2.0 * margin * t_top;
                if edge || (b < 0.0 && t_edge) {
                    continue;
                }
                let (d, id) = at(&fr, u as usize, v as usize);
                assert_eq!(id == table, near || top, "pixel ({u}, {v})");
                if near {
                    assert_eq!(d, 1000, "pixel ({u}, {v})");
                } else if top {
                    assert!((f64::from(d) - 1000.0 * t_top).abs() <= 1.0, "pixel ({u}, {v})");
                }
            }
        }
    }

    #[test]
    fn columns_grow_to_the_agents_right() {
        let (s, table, _) = room();
        let rs = RenderScene::new(&s);
        // Table footprint x in [5.0, 5.5], z in [3.0, 3.5]. Standing at (4.0, 2.0) facing -X
        // (yaw +90 deg) the table is behind the agent.
        let pose = Pose { position: [4.0, 0.0, 2.0], yaw_rad: std::f64::consts::FRAC_PI_2 };
        let fr = render(&rs, &pose, &cam());
        assert!(!fr.semantic.contains(&table), "behind the agent");
        let pose = Pose { position: [4.0, 0.0, 2.0], yaw_rad: -std::f64::consts::FRAC_PI_2 };
        let fr = render(&rs, &pose, &cam());
        // Facing +X: +Z is to the right, so the table (z > 3) is in the right half.
        let cols: Vec<usize> = (0..224 * 224).filter(|&k| fr.semantic[k] == table).map(|k| k % 224).collect();
        assert!(cols.len() > 150 && cols.iter().all(|&u| u >= 112), "{}", cols.len());
        // Its top face is seen from above: rows below the horizon only.
        assert!((0..224 * 224).filter(|&k| fr.semantic[k] == table).all(|k| k / 224 >= 112));
    }

    /// The nearest triangle along a pixel's ray by testing every triangle (Moller-Trumbore in
    /// f64): (z-depth, object).
    fn brute_force(rs: &RenderScene, pose: &Pose, cam: &Camera, u: u32, v: u32) -> Option<(f64, u16)> {
        let [a, b, _] = cam.ray(u, v);
        let f = pose.forward_xz();
        let r = [pose.yaw_rad.cos(), -pose.yaw_rad.sin()];
        let dir = [f[0] + a * r[0], b, f[1] + a * r[1]];
        let o = [pose.position[0], pose.position[1] + cam.height_m, pose.position[2]];
        let sub = |p: [f64; 3], q: [f64; 3]| [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
        let cross = |p: [f64; 3], q: [f64; 3]| [p[1] * q[2] - p[2] * q[1], p[2] * q[0] - p[0] * q[2], p[0] * q[1] - p[1] * q[0]];
        let dot = |p: [f64; 3], q: [f64; 3]| p[0] * q[0] + p[1] * q[1] + p[2] * q[2];
        let mut best: Option<(f64, u16)> = None;
        for tri in &rs.bvh.triangles {
            let [v0, v1, v2] = tri.v.map(|p| p.map(f64::from));
            let (e1, e2) = (sub(v1, v0), sub(v2, v0));
            let pv = cross(dir, e2);
            let det = dot(e1, pv);
            if det.abs() < 1e-12 {
                continue;
            }
            let tv = sub(o, v0);
            let bu = dot(tv, pv) / det;
            let qv = cross(tv, e1);
            let bv = dot(dir, qv) / det;
            let t = dot(e2, qv) / det;
            if bu >= 0.0 && bv >= 0.0 && bu + bv <= 1.0 && t > 1e-3 && best.is_none_or(|(bt, _)| t < bt) {
                best = Some((t, tri.object));
            }
        }
        best
    }

    #[test]
    fn the_column_traversal_agrees_with_testing_every_triangle() {
        let (s, _, _) = room();
        let rs = RenderScene::new(&s);
        let small = Camera { width: 64, height: 48, ..cam() };
        let mut agree = 0;
        let mut total = 0;
        for (k, &(x, z, yaw)) in [(3.0, 2.0, 0.3), (1.0, 3.0, -1.2), (4.5, 1.0, 2.5), (0.6, 0.6, -2.4), (2.5, 2.4, 1.9)].iter().enumerate()
        {
            let pose = Pose { position: [x, 0.0, z], yaw_rad: yaw };
            let fr = render(&rs, &pose, &small);
            for v in 0..48 {
                for u in 0..64 {
                    let px = (v * 64 + u) as usize;
                    total += 1;
                    let want = brute_force(&rs, &pose, &small, u, v);
                    let got = (fr.depth_mm[px], fr.semantic[px]);
                    match want {
                        Some((t, id)) => {
                            let mm = (t * 1000.0).round().min(10_000.0);
                            if got.1 == id && (f64::from(got.0) - mm).abs() <= 1.0 {
                                agree += 1;
                            }
                        }
                        None => assert_eq!(got, (0, 0), "pose {k} pixel ({u}, {v})"),
                    }
                }
            }
        }
        // Only rays through an edge shared by two objects may differ.
        assert!(agree * 1000 >= total * 998, "{agree} of {total}");
    }

    #[test]
    fn frames_are_identical_on_one_and_two_threads() {
        let (s, _, _) = room();
        let rs = RenderScene::new(&s);
        let poses: Vec<Pose> = (0..6).map(|k| Pose { position: [1.0 + 0.7 * k as f64, 0.0, 2.5], yaw_rad: 1.1 * k as f64 }).collect();
        let run = |threads: usize| {
            use rayon::prelude::*;
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| poses.par_iter().map(|p| render(&rs, p, &cam())).collect::<Vec<Frame>>())
        };
        assert_eq!(run(1), run(2));
    }

    #[test]
    fn depth_is_clipped_and_void_is_zero() {
        let mut s = Scene::new("t", Grid::new(400, 20, 0.0, 0.0, 0.05), 0.0);
        let r = s.add_region("hallway", 0).unwrap();
        for j in 0..20 {
            for i in 0..400 {
                s.grid_mut(0).cell_mut(i, j).region = r;
            }
        }
        let rs = RenderScene::new(&s);
        // No walls: looking along +X the horizon rows see nothing.
        let pose = Pose { position: [0.5, 0.0, 0.5], yaw_rad: -std::f64::consts::FRAC_PI_2 };
        let fr = render(&rs, &pose, &cam());
        assert_eq!(fr.depth_mm[112 * 224 + 112], 0);
        assert!(fr.depth_mm.iter().all(|&d| d <= 10_000));
        assert_eq!(fr.depth_mm[223 * 224 + 112], ((1.25 / -cam().ray(112, 223)[1]) * 1000.0).round() as u16);
        assert!(rs.triangle_count() > 0);
    }
}
