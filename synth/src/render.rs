//! The renderer: RGB, z-depth and semantic ids of a pinhole camera in a 2.5D grid scene.
//!
//! Camera: at the agent foot + (0, camera_height_m, 0), the agent's yaw, zero pitch and roll,
//! HFOV `hfov`, square pixels, focal f = (W/2)/tan(hfov/2), principal point (W/2, H/2). Pixel
//! (u, v) (column u, row v from the top) has the camera-frame ray ((u+0.5-W/2)/f,
//! -(v+0.5-H/2)/f, -1), camera x right, y up, looking down -z; so column u grows to the agent's
//! right. Depth is z-depth along the optical axis in millimetres, clipped to depth_max_m, 0
//! only where a ray leaves the grid without a hit.
//!
//! With zero pitch every pixel of a column shares one horizontal direction, so each column
//! marches the grid once (a DDA) collecting the solid intervals along its ray; each pixel then
//! resolves against that list: a solid's side, its top or bottom face, else the floor or the
//! ceiling plane.

use crate::grid::Grid;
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

/// Which way a solid's visible face points.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Face {
    /// Entered across a cell boundary of constant x (normal along X).
    SideX,
    /// Entered across a boundary of constant z.
    SideZ,
    /// The ray starts inside the solid's cell (only under a lintel).
    Inside,
}

/// A run of consecutive cells of one solid along a column's ray, by z-depth.
#[derive(Debug, Clone, Copy)]
struct Segment {
    t0: f64,
    t1: f64,
    id: u16,
    bottom_m: f64,
    top_m: f64,
    /// Brightness of the run's side face (from its smoothed surface normal).
    side_light: f64,
}

/// What a pixel sees.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Hit {
    Side { t: f64, id: u16, light: f64 },
    Top { t: f64, id: u16 },
    Bottom { t: f64, id: u16 },
    Floor { t: f64 },
    Ceiling { t: f64 },
    Void,
}

/// Direction of the light in world XZ for side faces: X-facing and Z-facing walls differ in
/// brightness, so corners read clearly.
const LIGHT_XZ: [f64; 2] = [0.28, 0.96];

/// Brightness of the side face of cell (i, j): Lambert-like on the surface normal of the solid
/// around it. The normal is perpendicular to the principal direction of the object's cells in
/// the 7x7 neighbourhood, so walls that follow a diagonal in cell steps (carved scenes) shade
/// evenly instead of in stripes; where the cells have no clear direction (box corners) the
/// entry face's normal is used, which is exact for axis-aligned boxes.
fn side_light(grid: &Grid, i: isize, j: isize, face: Face) -> f64 {
    const R: isize = 3;
    let id = grid.cell(i as usize, j as usize).solid;
    let (mut n, mut sx, mut sz, mut sxx, mut szz, mut sxz) = (0.0f64, 0.0, 0.0, 0.0, 0.0, 0.0);
    for dj in -R..=R {
        for di in -R..=R {
            let (a, b) = (i + di, j + dj);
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
    let normal = if major > 2.0 * minor.max(1e-9) {
        let tangent = 0.5 * (2.0 * cxz).atan2(cxx - czz);
        [-tangent.sin(), tangent.cos()]
    } else if face == Face::SideX {
        [1.0, 0.0]
    } else {
        [0.0, 1.0]
    };
    0.7 + 0.3 * (normal[0] * LIGHT_XZ[0] + normal[1] * LIGHT_XZ[1]).abs()
}

/// How far a ray is marched at most (beyond the depth range, so far walls still get colour).
const MARCH_LIMIT_M: f64 = 60.0;

/// Collects the solid segments along the ray `origin + t·dir` (t = z-depth) until a
/// floor-to-ceiling solid; returns how far the ray stayed inside the grid (infinite when it
/// ended on such a solid).
fn march(grid: &Grid, ceiling_m: f64, origin: [f64; 2], dir: [f64; 2], segs: &mut Vec<Segment>) -> f64 {
    segs.clear();
    let c = grid.cell_m;
    let gx = (origin[0] - grid.origin_x) / c;
    let gz = (origin[1] - grid.origin_z) / c;
    if gx < 0.0 || gz < 0.0 || gx >= grid.nx as f64 || gz >= grid.nz as f64 {
        return 0.0;
    }
    let (mut i, mut j) = (gx.floor() as isize, gz.floor() as isize);
    let axis = |g: f64, cell: isize, d: f64| -> (isize, f64, f64) {
        if d > 0.0 {
            (1, ((cell + 1) as f64 - g) * c / d, c / d)
        } else if d < 0.0 {
            (-1, (g - cell as f64) * c / -d, c / -d)
        } else {
            (0, f64::INFINITY, f64::INFINITY)
        }
    };
    let (step_i, mut next_x, delta_x) = axis(gx, i, dir[0]);
    let (step_j, mut next_z, delta_z) = axis(gz, j, dir[1]);
    let mut t = 0.0;
    let mut face = Face::Inside;
    loop {
        let cell = grid.cell(i as usize, j as usize);
        let t_next = next_x.min(next_z);
        if cell.solid != 0 {
            let (bottom, top) = (f64::from(cell.bottom_m), f64::from(cell.top_m));
            match segs.last_mut() {
                Some(s) if s.t1 == t && s.id == cell.solid && s.bottom_m == bottom && s.top_m == top => s.t1 = t_next,
                _ => {
                    let side_light = side_light(grid, i, j, face);
                    segs.push(Segment { t0: t, t1: t_next, id: cell.solid, bottom_m: bottom, top_m: top, side_light });
                }
            }
            if cell.is_full_height(ceiling_m) {
                return f64::INFINITY;
            }
        }
        if next_x < next_z {
            i += step_i;
            t = next_x;
            next_x += delta_x;
            face = Face::SideX;
        } else {
            j += step_j;
            t = next_z;
            next_z += delta_z;
            face = Face::SideZ;
        }
        if i < 0 || j < 0 || i as usize >= grid.nx || j as usize >= grid.nz || t > MARCH_LIMIT_M {
            return t;
        }
    }
}

/// The first surface along a pixel's ray of vertical slope `b` (rise per unit z-depth), for a
/// camera `cam_h` above the floor.
fn resolve(segs: &[Segment], inside_until: f64, b: f64, cam_h: f64, ceiling_m: f64) -> Hit {
    let plane_t = if b < 0.0 {
        cam_h / -b
    } else if b > 0.0 {
        (ceiling_m - cam_h) / b
    } else {
        f64::INFINITY
    };
    for s in segs {
        if s.t0 >= plane_t {
            break;
        }
        let y0 = cam_h + b * s.t0;
        if y0 >= s.bottom_m && y0 <= s.top_m {
            return Hit::Side { t: s.t0, id: s.id, light: s.side_light };
        }
        if b < 0.0 && y0 > s.top_m {
            let t = (s.top_m - cam_h) / b;
            if t <= s.t1 {
                return Hit::Top { t, id: s.id };
            }
        } else if b > 0.0 && y0 < s.bottom_m {
            let t = (s.bottom_m - cam_h) / b;
            if t <= s.t1 {
                return Hit::Bottom { t, id: s.id };
            }
        }
    }
    if plane_t > inside_until {
        Hit::Void
    } else if b < 0.0 {
        Hit::Floor { t: plane_t }
    } else {
        Hit::Ceiling { t: plane_t }
    }
}

/// Renders one frame of `scene` from `pose`.
pub(crate) fn render(scene: &Scene, pose: &Pose, cam: &Camera) -> Frame {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let mut frame = Frame { rgb: vec![0; 3 * w * h], depth_mm: vec![0; w * h], semantic: vec![0; w * h] };
    let f = cam.focal_px();
    let fwd = pose.forward_xz();
    let right = [pose.yaw_rad.cos(), -pose.yaw_rad.sin()];
    let origin = [pose.position[0], pose.position[2]];
    let cam_h = pose.position[1] - scene.floor_y + cam.height_m;
    let max_mm = (cam.depth_max_m * 1000.0).round().clamp(1.0, 65535.0);
    let mut segs = Vec::with_capacity(64);
    for u in 0..w {
        let a = (u as f64 + 0.5 - 0.5 * w as f64) / f;
        let dir = [fwd[0] + a * right[0], fwd[1] + a * right[1]];
        let inside_until = march(&scene.grid, scene.ceiling_m, origin, dir, &mut segs);
        for v in 0..h {
            let b = -(v as f64 + 0.5 - 0.5 * h as f64) / f;
            let hit = resolve(&segs, inside_until, b, cam_h, scene.ceiling_m);
            let k = v * w + u;
            let Some((t, id, rgb)) = shade(scene, hit, origin, dir, cam_h, b) else {
                continue;
            };
            // Equal to round() for positive depths, without the library call.
            frame.depth_mm[k] = (t * 1000.0 + 0.5).clamp(1.0, max_mm) as u16;
            frame.semantic[k] = id;
            frame.rgb[3 * k..3 * k + 3].copy_from_slice(&rgb);
        }
    }
    frame
}

/// floor() as an integer by truncation and correction (a library call otherwise).
fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    t - i64::from((t as f64) > x)
}

/// Depth, semantic id and colour of a hit (None for the void).
fn shade(scene: &Scene, hit: Hit, origin: [f64; 2], dir: [f64; 2], cam_h: f64, b: f64) -> Option<(f64, u16, [u8; 3])> {
    let (t, id, light) = match hit {
        Hit::Void => return None,
        Hit::Side { t, id, light } => {
            let y = cam_h + b * t;
            // A little darker near the floor, as under indirect light.
            (t, id, light * (0.88 + 0.12 * (y / scene.ceiling_m).clamp(0.0, 1.0)))
        }
        Hit::Top { t, id } => (t, id, 1.05),
        Hit::Bottom { t, id } => (t, id, 0.55),
        Hit::Floor { t } => {
            let p = [origin[0] + t * dir[0], origin[1] + t * dir[1]];
            let region = scene.region_at(p[0], p[1]);
            let id = scene.region(region).map_or(0, |r| r.floor_obj);
            // A 0.5 m checker so that motion is visible on the floor.
            let checker = (floor_i64(2.0 * p[0]) + floor_i64(2.0 * p[1])) & 1;
            (t, id, 0.92 + 0.1 * checker as f64)
        }
        Hit::Ceiling { t } => {
            let p = [origin[0] + t * dir[0], origin[1] + t * dir[1]];
            let region = scene.region_at(p[0], p[1]);
            (t, scene.region(region).map_or(0, |r| r.ceiling_obj), 0.9)
        }
    };
    let base = scene.object(id).map_or([0.5, 0.5, 0.5], |o| o.rgb);
    let fog = 1.0 / (1.0 + 0.05 * t);
    let lit = (light * fog) as f32;
    // `as u8` saturates; +0.5 rounds (values are never negative). No `round()`: without SSE4.1
    // it is a library call, and it was a tenth of the frame time.
    let rgb = base.map(|c| (c * lit * 255.0 + 0.5) as u8);
    Some((t, id, rgb))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::grid::CellRect;

    /// A 6 m x 4 m room, x in [0, 6], z in [0, 4], 0.1 m walls; a box in one corner.
    fn room() -> (Scene, u16) {
        let mut s = Scene::new("t", Grid::new(120, 80, 0.0, 0.0, 0.05), 0.0);
        let r = s.add_region("kitchen").unwrap();
        for j in 0..80 {
            for i in 0..120 {
                s.grid.cell_mut(i, j).region = r;
                if i < 2 || j < 2 || i >= 118 || j >= 78 {
                    s.set_wall(i, j, 0.0);
                }
            }
        }
        let table = s.add_furniture("table", r, CellRect { i0: 100, j0: 60, i1: 110, j1: 70 }, [0.0, 0.75]).unwrap();
        (s, table)
    }

    fn cam() -> Camera {
        Camera { width: 224, height: 224, hfov_rad: 90f64.to_radians(), height_m: 1.25, depth_max_m: 10.0 }
    }

    #[test]
    fn facing_a_wall_gives_its_distance_as_constant_z_depth() {
        let (s, _) = room();
        // Facing -Z (yaw 0) from z = 2.1: the wall face is at z = 0.1, 2.0 m ahead.
        let pose = Pose { position: [3.0, 0.0, 2.1], yaw_rad: 0.0 };
        let fr = render(&s, &pose, &cam());
        let wall = s.regions[0].wall_obj;
        let at = |u: usize, v: usize| (fr.depth_mm[v * 224 + u], fr.semantic[v * 224 + u]);
        assert_eq!(at(112, 112), (2000, wall));
        // Fronto-parallel wall: same z-depth in every column that sees it at the horizon.
        for u in [10, 60, 111, 150, 213] {
            assert_eq!(at(u, 112), (2000, wall), "column {u}");
        }
        // The bottom-centre pixel sees the floor at 1.25/slope, and carries the floor id.
        let b = cam().ray(112, 223)[1];
        let (d, id) = at(112, 223);
        assert_eq!(id, s.regions[0].floor_obj);
        assert_eq!(d, ((1.25 / -b) * 1000.0).round() as u16);
        // The top row sees the ceiling.
        assert_eq!(at(112, 0).1, s.regions[0].ceiling_obj);
    }

    #[test]
    fn columns_grow_to_the_agents_right() {
        let (s, table) = room();
        // Table footprint x in [5.0, 5.5], z in [3.0, 3.5]. Standing at (4.0, 2.0) facing -X
        // (yaw +90 deg), +Z is to the agent's left, -Z to its right: the table is on the left.
        let pose = Pose { position: [4.0, 0.0, 2.0], yaw_rad: std::f64::consts::FRAC_PI_2 };
        let fr = render(&s, &pose, &cam());
        assert!(!fr.semantic.contains(&table), "behind the agent");
        let pose = Pose { position: [4.0, 0.0, 2.0], yaw_rad: -std::f64::consts::FRAC_PI_2 };
        let fr = render(&s, &pose, &cam());
        // Facing +X: +Z is to the right, so the table (z > 3) is in the right half.
        let cols: Vec<usize> = (0..224 * 224).filter(|&k| fr.semantic[k] == table).map(|k| k % 224).collect();
        assert!(cols.len() > 150 && cols.iter().all(|&u| u >= 112), "{}", cols.len());
        // Its top face is seen from above: rows below the horizon only.
        assert!((0..224 * 224).filter(|&k| fr.semantic[k] == table).all(|k| k / 224 >= 112));
        // Depth to the table's near face (x = 5.0) along the centre row is >= 1.0 m.
        let near = (0..224 * 224).filter(|&k| fr.semantic[k] == table).map(|k| fr.depth_mm[k]).min().unwrap();
        assert!(near >= 1000, "{near}");
    }

    #[test]
    fn depth_is_clipped_and_void_is_zero() {
        let mut s = Scene::new("t", Grid::new(400, 20, 0.0, 0.0, 0.05), 0.0);
        let r = s.add_region("hallway").unwrap();
        for j in 0..20 {
            for i in 0..400 {
                s.grid.cell_mut(i, j).region = r;
            }
        }
        // No walls: looking along +X the horizon rows leave the grid.
        let pose = Pose { position: [0.5, 0.0, 0.5], yaw_rad: -std::f64::consts::FRAC_PI_2 };
        let fr = render(&s, &pose, &cam());
        assert_eq!(fr.depth_mm[112 * 224 + 112], 0);
        assert!(fr.depth_mm.iter().all(|&d| d <= 10_000));
        assert_eq!(fr.depth_mm[223 * 224 + 112], ((1.25 / -cam().ray(112, 223)[1]) * 1000.0).round() as u16);
    }
}
