//! The BEV stage on a flat navmesh and synthetic depth images with known answers.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use cofls_bundle::meta::{BundleMeta, Source};
use cofls_bundle::navmesh::NavMesh;
use cofls_schemas::{mask_bits, FrameRow, RasterGeometry};
use cofls_stages::bev::{bev_frame, BevConfig, BevContext, BevScratch};
use cofls_stages::camera::Camera;
use cofls_stages::navindex::NavIndex;

fn frame() -> FrameRow {
    FrameRow {
        episode_id: "e".into(),
        frame_idx: 3,
        split: "s".into(),
        scene: "x".into(),
        position: [0.0, 0.0, 0.0],
        rotation: [0.0, 0.0, 0.0, 1.0],
        yaw_rad: 0.0,
        action: 1,
        sub_idx: 0,
        sub_count: 1,
        sub_text: String::new(),
        sub_is_last: true,
        subgoal: [0.0; 3],
        subpath: vec![],
        progress_m: 0.0,
        path_offset_m: 0.0,
        rgb_png: vec![],
        depth_png: vec![],
        semantic_png: vec![],
    }
}

/// A rectangle of navmesh at height y (world X in [x0, x1], Z in [z0, z1]).
fn rect(mesh: &mut NavMesh, x0: f32, x1: f32, z0: f32, z1: f32, y: f32) {
    let b = mesh.vertices.len() as u32;
    mesh.vertices.extend([[x0, y, z0], [x1, y, z0], [x1, y, z1], [x0, y, z1]]);
    mesh.triangles.extend([[b, b + 1, b + 2], [b, b + 2, b + 3]]);
}

fn context() -> BevContext {
    let meta = BundleMeta::r2r_default(Source::Synth);
    let g = RasterGeometry::new(5.0, 0.1, 90f64.to_radians(), 5.0).unwrap();
    BevContext::new(g, Camera::depth_camera(&meta.sensor), BevConfig::default())
}

#[test]
fn free_space_is_the_navmesh_at_the_agents_floor() {
    let ctx = context();
    let g = ctx.geometry;
    let mut mesh = NavMesh::default();
    // Yaw 0 looks down -Z: the navmesh covers x_fwd in [0, 2] m, y_lft in [-10, 10] m.
    rect(&mut mesh, -10.0, 10.0, -2.0, 0.0, 0.02);
    // A floor 3 m above covering everything must not count.
    rect(&mut mesh, -10.0, 10.0, -10.0, 10.0, 3.0);
    let nav = NavIndex::new(&mesh, 1.0);
    let depth = vec![0u16; 224 * 224];
    let bev = bev_frame(&frame(), &depth, &nav, &ctx, &mut BevScratch::default()).unwrap();
    for r in 0..g.rows {
        for c in 0..g.cols {
            let i = g.idx(r, c);
            let (x, y) = g.center(r, c);
            let free = bev.mask[i] & mask_bits::FREE != 0;
            let want = x <= 2.0 + 1e-9 && y.abs() <= 10.0;
            assert_eq!(free, want, "cell ({r},{c}) at ({x:.2},{y:.2})");
        }
    }
    assert_eq!((bev.agent_row, bev.agent_col), (0, g.k as u16));
}

#[test]
fn visibility_follows_depth_and_effective_space_is_the_intersection() {
    let ctx = context();
    let g = ctx.geometry;
    let mut mesh = NavMesh::default();
    rect(&mut mesh, -10.0, 10.0, -10.0, 10.0, 0.0);
    let nav = NavIndex::new(&mesh, 1.0);
    // A fronto-parallel wall 3 m ahead fills the image: z-depth 3000 mm everywhere.
    let depth = vec![3000u16; 224 * 224];
    let bev = bev_frame(&frame(), &depth, &nav, &ctx, &mut BevScratch::default()).unwrap();
    let half_fov = 45f64.to_radians();
    for r in 0..g.rows {
        for c in 0..g.cols {
            let i = g.idx(r, c);
            let (x, y) = g.center(r, c);
            let theta = y.atan2(x);
            let vis = bev.mask[i] & mask_bits::VIS != 0;
            // Comfortably inside the sector and in front of the wall: visible; beyond the wall
            // plus margin and dilation: not.
            if x >= 0.3 && theta.abs() < half_fov - 0.05 && x <= 2.95 {
                assert!(vis, "({r},{c}) should be visible");
            }
            // Not visible: beyond the wall plus margin and one cell of dilation, or with no cell
            // of the sector within one cell (dilation reaches one cell past the sector edge).
            let near_sector = (-1i64..=1).any(|dr| {
                (-1i64..=1).any(|dc| {
                    let (x2, y2) = (x + dr as f64 * 0.1, y + dc as f64 * 0.1);
                    x2 >= 0.0 && (x2.hypot(y2) == 0.0 || y2.atan2(x2).abs() <= half_fov + 1e-9)
                })
            });
            if x >= 3.35 || !near_sector {
                assert!(!vis, "({r},{c}) at x {x:.2} should not be visible");
            }
            let eff = bev.mask[i] & mask_bits::EFF != 0;
            assert_eq!(eff, vis && bev.mask[i] & mask_bits::FREE != 0);
        }
    }
    // EDTs against brute force.
    let eff: Vec<bool> = bev.mask.iter().map(|m| m & mask_bits::EFF != 0).collect();
    for i in (0..g.cells()).step_by(7) {
        let (r, c) = (i / g.cols, i % g.cols);
        let nearest = |want: bool| {
            (0..g.cells())
                .filter(|&j| eff[j] == want)
                .map(|j| (((j / g.cols) as f64 - r as f64).powi(2) + ((j % g.cols) as f64 - c as f64).powi(2)).sqrt())
                .fold(f64::INFINITY, f64::min)
        };
        let want_free = if eff[i] { nearest(false) * 0.1 } else { 0.0 };
        let want_obs = if eff[i] { 0.0 } else { nearest(true) * 0.1 };
        assert!((f64::from(bev.d_free[i]) - want_free).abs() < 1e-5, "d_free at {i}");
        assert!((f64::from(bev.d_obs[i]) - want_obs).abs() < 1e-5, "d_obs at {i}");
    }
}

#[test]
fn a_frame_without_local_support_is_rejected() {
    let ctx = context();
    let mut mesh = NavMesh::default();
    rect(&mut mesh, 20.0, 30.0, 20.0, 30.0, 0.0);
    let nav = NavIndex::new(&mesh, 1.0);
    let depth = vec![0u16; 224 * 224];
    let err = bev_frame(&frame(), &depth, &nav, &ctx, &mut BevScratch::default()).unwrap_err();
    assert_eq!(err.reason, "insufficient_local_bev_support");
    assert_eq!((err.episode_id.as_deref(), err.frame_idx), (Some("e"), Some(3)));
}

#[test]
fn an_agent_just_off_the_mesh_takes_the_nearest_effective_cell() {
    let ctx = context();
    let g = ctx.geometry;
    let mut mesh = NavMesh::default();
    // Free space starts 0.2 m ahead of the agent.
    rect(&mut mesh, -10.0, 10.0, -10.0, -0.15, 0.0);
    let nav = NavIndex::new(&mesh, 1.0);
    let bev = bev_frame(&frame(), &vec![0u16; 224 * 224], &nav, &ctx, &mut BevScratch::default()).unwrap();
    assert_eq!((bev.agent_row, bev.agent_col), (2, g.k as u16));
}

#[test]
fn a_ramp_is_free_only_where_its_height_is_within_tolerance() {
    let ctx = context();
    let g = ctx.geometry;
    // A ramp ahead: y rises 0.5 m per metre of x_fwd (world -Z), so it leaves the 0.5 m
    // tolerance at x_fwd = 1 m.
    let mesh = NavMesh {
        vertices: vec![[-10.0, 0.0, 0.0], [10.0, 0.0, 0.0], [10.0, 2.5, -5.0], [-10.0, 2.5, -5.0]],
        triangles: vec![[0, 1, 2], [0, 2, 3]],
    };
    let nav = NavIndex::new(&mesh, 1.0);
    let bev = bev_frame(&frame(), &vec![0u16; 224 * 224], &nav, &ctx, &mut BevScratch::default()).unwrap();
    for r in 0..g.rows {
        for c in 0..g.cols {
            let (x, _) = g.center(r, c);
            let free = bev.mask[g.idx(r, c)] & mask_bits::FREE != 0;
            assert_eq!(free, x <= 1.0 + 1e-9, "cell ({r},{c}) at x_fwd {x:.2}");
        }
    }
}
