//! Stages 4-6 on hand-made BEV rasters whose answers are known: open floor, a wall between agent
//! and goal, a stop-snapped approach, and turn bucketing.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use cofls_kernels::edt::Edt;
use cofls_schemas::{mask_bits, BevRow, GeodesicRow, Memo, RasterGeometry, SlotRow};
use cofls_stages::field::{velocity_field, FieldConfig, FieldScratch};
use cofls_stages::geodesic::{geodesic_frame, GeodesicConfig, GeodesicScratch};
use cofls_stages::targets::{target_row, TargetsConfig, FORWARD, STOP, TURN_LEFT, TURN_RIGHT};

fn geometry() -> RasterGeometry {
    RasterGeometry::new(5.0, 0.1, 90f64.to_radians(), 5.0).unwrap()
}

/// A BEV row whose M_eff is `eff` (everything else marked free and visible too, which the later
/// stages ignore), with exact EDTs.
fn bev_from_eff(g: &RasterGeometry, eff: &[bool]) -> BevRow {
    let n = g.cells();
    let mut edt = Edt::new();
    let not_eff: Vec<bool> = eff.iter().map(|e| !e).collect();
    let (mut d_free, mut d_obs) = (vec![0f32; n], vec![0f32; n]);
    let res = g.res_m as f32;
    edt.run(&not_eff, g.rows, g.cols, res, &mut d_free);
    edt.run(eff, g.rows, g.cols, res, &mut d_obs);
    BevRow {
        episode_id: "e".into(),
        frame_idx: 0,
        agent_row: 0,
        agent_col: g.k as u16,
        n_free: n as u32,
        n_vis: n as u32,
        n_eff: eff.iter().filter(|&&e| e).count() as u32,
        mask: eff.iter().map(|&e| mask_bits::FREE | mask_bits::VIS | if e { mask_bits::EFF } else { 0 }).collect(),
        d_free,
        d_obs,
        nearest_eff: Memo::none(),
    }
}

/// [`bev_from_eff`] with the memo the bev stage keeps: D_obs's sites.
fn bev_with_sites(g: &RasterGeometry, eff: &[bool]) -> BevRow {
    let (mut dist, mut nearest) = (vec![0f32; g.cells()], vec![[0i16; 2]; g.cells()]);
    Edt::new().run_offsets(eff, g.rows, g.cols, 1.0, &mut dist, &mut nearest);
    BevRow { nearest_eff: Memo::new(std::sync::Arc::new(nearest)), ..bev_from_eff(g, eff) }
}

fn slot(candidate: u16, family: &str, goal: [f32; 2], stop_snap: bool) -> SlotRow {
    SlotRow {
        episode_id: "e".into(),
        frame_idx: 0,
        candidate,
        family: family.into(),
        instruction: format!("{family} instruction"),
        side: None,
        object_id: None,
        object_category: None,
        region_id: None,
        region_category: None,
        target_name: None,
        goal_world: [0.0; 3],
        goal_ego: goal,
        stop_snap,
        is_backup: false,
        subpath_ego: if family == "anchor" { vec![[0.0, 0.0], goal] } else { vec![] },
    }
}

fn solve(g: &RasterGeometry, eff: &[bool], slots: &[SlotRow]) -> Vec<GeodesicRow> {
    let bev = bev_from_eff(g, eff);
    let out = geodesic_frame(&bev, slots, "s", slots.len(), g, &GeodesicConfig::default(), &mut GeodesicScratch::default());
    assert!(out.rejects.is_empty(), "{:?}", out.rejects);
    out.rows
}

/// A deterministic generator of uniform numbers in [0, 1) (a 64-bit LCG's high bits).
fn uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut state = seed;
    move || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 33) as f64 / (1u64 << 31) as f64
    }
}

fn traj_points(t: &cofls_schemas::TargetRow) -> Vec<[f32; 2]> {
    t.trajectory.chunks(2).map(|p| [p[0], p[1]]).collect()
}

#[test]
fn open_floor_goal_straight_ahead() {
    let g = geometry();
    let eff = vec![true; g.cells()];
    let rows = solve(&g, &eff, &[slot(0, "anchor", [3.0, 0.0], false)]);
    let geo = &rows[0];
    assert_eq!((geo.goal_row, geo.goal_col), (30, g.k as u16));
    // The agent is straight behind the goal: exact metric distance-to-go.
    assert!((geo.agent_d_m - 3.0).abs() < 1e-4, "{}", geo.agent_d_m);
    let v = velocity_field(geo, &g, &FieldConfig::default(), &mut FieldScratch::default()).unwrap();
    let (gx, gy) = g.center(30, g.k);
    for r in 0..g.rows {
        for c in 0..g.cols {
            let i = g.idx(r, c);
            let (x, y) = g.center(r, c);
            let (dx, dy) = (gx - x, gy - y);
            let dist = dx.hypot(dy);
            let d_m = f64::from(geo.d_m.get(i));
            // 8-connected paths are octile: between the Euclidean distance and 1.0824 times it.
            assert!(d_m + 1e-4 >= dist && d_m <= 1.0824 * dist + 1e-3, "cell ({r},{c}): d_m {d_m} vs {dist}");
            assert!(f64::from(geo.d_w.get(i)) + 1e-4 >= d_m);
            if dist >= 0.25 {
                let (vx, vy) = (f64::from(v[2 * i]), f64::from(v[2 * i + 1]));
                let cos = (vx * dx + vy * dy) / (vx.hypot(vy) * dist);
                // Directions of an 8-connected distance field are exact up to the 22.5 degree
                // sectors of its moves.
                assert!(cos >= 22.6f64.to_radians().cos(), "cell ({r},{c}): direction off by {} deg", cos.acos().to_degrees());
                // Distance-to-go scaling: |V| = D_m / v_norm.
                assert!((vx.hypot(vy) - d_m / 5.0).abs() < 1e-4);
            }
        }
    }
    let t = target_row(geo, "go", 1, &g, &TargetsConfig::default());
    let pts = traj_points(&t);
    assert_eq!(pts[0], [0.0, 0.0]);
    assert_eq!(pts[100], [3.0, 0.0]);
    assert!((t.path_length_m - 3.0).abs() < 1e-4);
    assert_eq!(t.action, Some(1), "slot 0 keeps the official action");
}

/// A wall across the agent's column at x = 2 m, from y = -1.5 m to y = 1.5 m.
fn walled(g: &RasterGeometry) -> Vec<bool> {
    (0..g.cells())
        .map(|i| {
            let (x, y) = g.center(i / g.cols, i % g.cols);
            !((1.85..=2.15).contains(&x) && y.abs() <= 1.5)
        })
        .collect()
}

#[test]
fn wall_between_agent_and_goal() {
    let g = geometry();
    let eff = walled(&g);
    let rows = solve(&g, &eff, &[slot(0, "anchor", [3.5, 0.0], false), slot(1, "enter_region", [3.5, 0.0], false)]);
    assert_eq!(rows.len(), 2);
    // The anchor follows its sub-path only until the path first leaves reachable free space: its
    // goal is the last sample before the wall.
    assert_eq!((rows[0].goal_row, rows[0].goal_col), (18, g.k as u16));
    assert!((rows[0].agent_d_m - 1.8).abs() < 1e-5);
    // The alternative's goal lies behind the wall.
    for geo in &rows[1..] {
        assert!(geo.agent_d_m > 3.5 + 0.5, "the path must go around the wall: {}", geo.agent_d_m);
        let t = target_row(geo, "x", 1, &g, &TargetsConfig::default());
        let pts = traj_points(&t);
        assert_eq!(pts[0], [0.0, 0.0]);
        assert_eq!(pts[100], [3.5, 0.0]);
        for p in &pts {
            let (r, c) = g.cell_of(f64::from(p[0]), f64::from(p[1])).unwrap();
            assert!(eff[g.idx(r, c)], "trajectory point {p:?} lies in an invalid cell");
        }
        assert!(f64::from(t.path_length_m) > 3.5);
    }
    // Escape vectors inside the wall point to a cell closer to effective free space.
    let v = velocity_field(&rows[1], &g, &FieldConfig::default(), &mut FieldScratch::default()).unwrap();
    let bev = bev_from_eff(&g, &eff);
    let mut checked = 0;
    for r in 0..g.rows {
        for c in 0..g.cols {
            let i = g.idx(r, c);
            if eff[i] {
                continue;
            }
            let (vx, vy) = (v[2 * i], v[2 * i + 1]);
            assert!(((vx * vx + vy * vy).sqrt() - 1.0).abs() < 1e-5, "escape speed is s_esc");
            let ang = vy.atan2(vx);
            let (dr, dc) = ((ang.cos() * 1.0f32).round() as isize, (ang.sin() * 1.0f32).round() as isize);
            let (nr, nc) = (r as isize + dr, c as isize + dc);
            let j = g.idx(nr as usize, nc as usize);
            assert!(bev.d_obs[j] < bev.d_obs[i], "escape at ({r},{c}) does not approach free space");
            checked += 1;
        }
    }
    assert!(checked > 50);
}

#[test]
fn stop_snapped_approach_is_a_stop_with_zero_field_at_the_agent() {
    let g = geometry();
    let eff = vec![true; g.cells()];
    let rows = solve(&g, &eff, &[slot(0, "anchor", [3.0, 0.0], false), slot(1, "toward_object", [0.8, 0.2], true)]);
    let geo = &rows[1];
    assert!(geo.stop_snapped);
    assert_eq!((geo.goal_row, geo.goal_col), (0, g.k as u16));
    let v = velocity_field(geo, &g, &FieldConfig::default(), &mut FieldScratch::default()).unwrap();
    let a = g.idx(0, g.k);
    assert_eq!((v[2 * a], v[2 * a + 1]), (0.0, 0.0));
    let t = target_row(geo, "approach the chair", 1, &g, &TargetsConfig::default());
    assert!(t.trajectory.iter().all(|&x| x == 0.0));
    assert_eq!(t.action, Some(STOP));
    assert!(t.training_eligible);
    // Far away, the same family is not snapped.
    let far = solve(&g, &eff, &[slot(0, "anchor", [3.0, 0.0], false), slot(1, "toward_object", [2.5, 0.0], true)]);
    assert!(!far[1].stop_snapped);
}

#[test]
fn turns_bucket_to_left_and_right() {
    let g = geometry();
    let eff = vec![true; g.cells()];
    let cases = [([1.0, 2.0], TURN_LEFT), ([1.0, -2.0], TURN_RIGHT), ([3.0, 0.3], FORWARD), ([0.6, 3.0], TURN_LEFT)];
    for (goal, want) in cases {
        let rows = solve(&g, &eff, &[slot(0, "anchor", [3.0, 0.0], false), slot(1, "enter_region", goal, false)]);
        let t = target_row(&rows[1], "x", 0, &g, &TargetsConfig::default());
        assert_eq!(t.action, Some(want), "goal {goal:?}");
        assert!(t.training_eligible);
    }
}

#[test]
fn alternatives_ground_in_rank_order_and_failures_are_rejected() {
    let g = geometry();
    let eff = walled(&g);
    // Candidate 1's goal lies in the middle of the wall (0.15 m deep): still within 0.5 m of a
    // reachable cell; candidate 2's is 1 m outside the raster; candidate 3 grounds.
    let slots = [
        slot(0, "anchor", [3.0, 0.0], false),
        slot(1, "pass_object", [2.0, 0.0], false),
        slot(2, "enter_region", [1.0, 7.0], false),
        slot(3, "enter_region", [1.0, 1.0], false),
    ];
    let bev = bev_from_eff(&g, &eff);
    let out = geodesic_frame(&bev, &slots, "s", 3, &g, &GeodesicConfig::default(), &mut GeodesicScratch::default());
    let cands: Vec<u16> = out.rows.iter().map(|r| r.candidate).collect();
    assert_eq!(cands, vec![0, 1, 3]);
    assert_eq!(out.rows.iter().map(|r| r.slot).collect::<Vec<_>>(), vec![0, 1, 2]);
    assert_eq!(out.rejects.len(), 1);
    assert_eq!(out.rejects[0].candidate, Some(2));
    assert_eq!(out.rejects[0].reason, "candidate_goal_unreachable");
}

/// The escape sites bev keeps in memory change no field: a field computed with them equals, bit
/// for bit, one computed by the field's own EDT (as after a rebuild that reads the geodesic rows
/// back, without memos); and geodesic passes them on only when all of M_eff is reachable.
#[test]
fn kept_escape_sites_change_no_field() {
    let g = geometry();
    let mut unit = uniform(5u64);
    let (mut with_memo, mut without) = (0, 0);
    for trial in 0..24 {
        let density = [0.55, 0.7, 0.9][trial % 3];
        let mut eff: Vec<bool> = (0..g.cells()).map(|_| unit() < density).collect();
        eff[g.idx(0, g.k)] = true;
        if trial % 2 == 0 {
            // A wall across the raster: M_eff beyond it is not reachable.
            (0..g.cols).for_each(|c| eff[g.idx(g.rows / 2, c)] = false);
        }
        let bev = bev_with_sites(&g, &eff);
        let slots = [slot(0, "anchor", [3.0, 0.0], false), slot(1, "toward_object", [1.0, 0.6], true)];
        let out = geodesic_frame(&bev, &slots, "s", 2, &g, &GeodesicConfig::default(), &mut GeodesicScratch::default());
        for geo in &out.rows {
            let all_of_eff = geo.reachable().len() == bev.n_eff as usize;
            assert_eq!(geo.nearest_reachable.get().is_some(), all_of_eff, "trial {trial}");
            let stripped = GeodesicRow { nearest_reachable: Memo::none(), ..geo.clone() };
            let cfg = FieldConfig::default();
            let a = velocity_field(geo, &g, &cfg, &mut FieldScratch::default()).unwrap();
            let b = velocity_field(&stripped, &g, &cfg, &mut FieldScratch::default()).unwrap();
            assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()), "trial {trial}");
            if all_of_eff {
                with_memo += 1;
            } else {
                without += 1;
            }
        }
    }
    assert!(with_memo > 5 && without > 5, "both cases covered: {with_memo} / {without}");
}

/// Regression: the field's per-reachable-set cache (stencil scales) ignored the cell size, so a
/// scratch reused across two geometries with the same raster shape kept the first one's scales.
#[test]
fn field_cache_is_keyed_by_the_geometry_not_only_the_reachable_set() {
    let coarse = geometry();
    let fine = RasterGeometry::new(2.5, 0.05, 90f64.to_radians(), 5.0).unwrap();
    assert_eq!((coarse.rows, coarse.cols), (fine.rows, fine.cols));
    let eff = vec![true; coarse.cells()];
    let geo_coarse = &solve(&coarse, &eff, &[slot(0, "anchor", [3.0, 0.0], false)])[0];
    let geo_fine = &solve(&fine, &eff, &[slot(0, "anchor", [1.5, 0.0], false)])[0];
    // A large epsilon makes the field depend on the gradient's magnitude, not only its direction.
    let cfg = FieldConfig { epsilon: 0.5, ..FieldConfig::default() };
    let mut reused = FieldScratch::default();
    let _ = velocity_field(geo_coarse, &coarse, &cfg, &mut reused).unwrap();
    let from_reused = velocity_field(geo_fine, &fine, &cfg, &mut reused).unwrap();
    let from_fresh = velocity_field(geo_fine, &fine, &cfg, &mut FieldScratch::default()).unwrap();
    assert!(from_reused.iter().zip(&from_fresh).all(|(a, b)| a.to_bits() == b.to_bits()));
}

/// Regression: a stop-snapped toward-object slot whose agent cell is not (0, K) (the agent stood
/// just outside M_eff) has a path from the origin to that cell's centre, longer than the stop
/// length; it was bucketed by the bearing of that stub (here TURN_RIGHT) instead of STOP.
#[test]
fn stop_snapped_approach_from_a_displaced_agent_cell_is_still_a_stop() {
    let g = geometry();
    let mut eff = vec![true; g.cells()];
    eff[g.idx(0, g.k)] = false;
    let mut bev = bev_from_eff(&g, &eff);
    // bev's rule: the nearest M_eff cell within 0.3 m, ties to the lowest row, then column.
    (bev.agent_row, bev.agent_col) = (0, g.k as u16 - 1);
    let slots = [slot(0, "anchor", [3.0, 0.0], false), slot(1, "toward_object", [0.8, 0.2], true)];
    let out = geodesic_frame(&bev, &slots, "s", 2, &g, &GeodesicConfig::default(), &mut GeodesicScratch::default());
    let geo = &out.rows[1];
    assert!(geo.stop_snapped);
    let t = target_row(geo, "approach the chair", 1, &g, &TargetsConfig::default());
    assert!(t.path_length_m > 0.05, "the stub from the origin to the agent cell");
    assert_eq!(t.action, Some(STOP));
    assert!(t.training_eligible);
}

/// Slots of a frame whose goals ground on one cell share that goal's run: their rasters hold one
/// buffer, equal to what each slot gets when solved alone; slots with other goals get their own.
#[test]
fn slots_with_one_goal_cell_share_its_run() {
    let g = geometry();
    let mut eff = vec![true; g.cells()];
    // A wall with a gap, so that the runs differ by goal.
    (0..g.cols - 10).for_each(|c| eff[g.idx(20, c)] = false);
    let slots = [
        slot(0, "anchor", [3.0, 0.0], false),
        slot(1, "enter_region", [2.5, 1.0], false),
        slot(2, "exit_enter_region", [2.5, 1.0], false),
        slot(3, "toward_object", [2.5, -1.0], false),
    ];
    let rows = solve(&g, &eff, &slots);
    assert_eq!(rows.len(), 4);
    let shares = |a: &GeodesicRow, b: &GeodesicRow| {
        std::sync::Arc::ptr_eq(a.d_w.shared_values(), b.d_w.shared_values())
            && std::sync::Arc::ptr_eq(a.d_m.shared_values(), b.d_m.shared_values())
            && std::sync::Arc::ptr_eq(a.pred.shared_values(), b.pred.shared_values())
    };
    assert!(shares(&rows[1], &rows[2]));
    assert!(!shares(&rows[0], &rows[1]) && !shares(&rows[1], &rows[3]) && !shares(&rows[0], &rows[3]));
    for (row, cand) in rows.iter().zip(&slots) {
        // Alone, behind an anchor of its own goal (slot 0 must be an anchor).
        let alone = if row.slot == 0 {
            solve(&g, &eff, &slots[..1])
        } else {
            solve(&g, &eff, &[slot(0, "anchor", cand.goal_ego, false), cand.clone()])
        };
        let want = alone.last().unwrap();
        assert_eq!((row.goal_row, row.goal_col), (want.goal_row, want.goal_col));
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(row.d_w.values()), bits(want.d_w.values()), "slot {}", row.slot);
        assert_eq!(bits(row.d_m.values()), bits(want.d_m.values()), "slot {}", row.slot);
        assert_eq!(row.pred.values(), want.pred.values(), "slot {}", row.slot);
    }
}

/// The field reuses the previous slot's stored values only for the same geodesic buffers,
/// scalars and escape field: every row through one scratch equals its field from a fresh
/// scratch (a row with the shared buffers but another w_g, and one with another escape speed,
/// included).
#[test]
fn the_field_of_a_shared_run_is_reused_only_when_it_is_the_same() {
    use cofls_stages::field::field_row;
    let g = geometry();
    let mut eff = vec![true; g.cells()];
    (0..g.cols - 10).for_each(|c| eff[g.idx(20, c)] = false);
    let slots =
        [slot(0, "anchor", [3.0, 0.0], false), slot(1, "enter_region", [2.5, 1.0], false), slot(2, "exit_enter_region", [2.5, 1.0], false)];
    let mut rows = solve(&g, &eff, &slots);
    rows.push(GeodesicRow { w_g: 2.0, slot: 3, ..rows[2].clone() });
    rows.push(rows[0].clone());
    let cfg = FieldConfig { epsilon: 0.5, ..FieldConfig::default() };
    let dense = |f: &cofls_schemas::FieldRow| (0..2 * g.cells()).map(|i| f.field.get(i).to_bits()).collect::<Vec<_>>();
    let mut reused = FieldScratch::default();
    let mut fields = Vec::new();
    for row in &rows {
        let got = field_row(row, &g, &cfg, &mut reused).unwrap();
        assert_eq!(dense(&got), dense(&field_row(row, &g, &cfg, &mut FieldScratch::default()).unwrap()), "slot {}", row.slot);
        fields.push(dense(&got));
    }
    assert_eq!(fields[1], fields[2]);
    assert_ne!(fields[2], fields[3], "w_g changes the field (epsilon 0.5)");
    // Slot 2 got slot 1's stored values (reused, not recomputed); the same rows again under
    // another v_norm, epsilon or dtype through the same scratch are computed anew.
    let values_of = |f: &cofls_schemas::FieldRow| match &f.field {
        cofls_schemas::FieldValues::F16(v) => v.shared_values().as_ptr() as usize,
        cofls_schemas::FieldValues::F32(v) => v.shared_values().as_ptr() as usize,
    };
    let (one, two) = (field_row(&rows[1], &g, &cfg, &mut reused).unwrap(), field_row(&rows[2], &g, &cfg, &mut reused).unwrap());
    assert_eq!(values_of(&one), values_of(&two));
    let others = [
        FieldConfig { v_norm: 2.0, ..cfg.clone() },
        FieldConfig { epsilon: 0.25, ..cfg.clone() },
        FieldConfig { dtype: cofls_stages::field::StoredDtype::F32, ..cfg.clone() },
    ];
    for other in &others {
        // Right after the same row under `cfg`, whose stored values the scratch holds.
        field_row(&rows[2], &g, &cfg, &mut reused).unwrap();
        let got = field_row(&rows[2], &g, other, &mut reused).unwrap();
        assert_eq!(dense(&got), dense(&field_row(&rows[2], &g, other, &mut FieldScratch::default()).unwrap()), "{other:?}");
        assert_ne!(dense(&got), fields[2], "{other:?} changes the field");
    }
    // The same row again with another escape speed: the escape field is new, so is the row's.
    let slower = FieldConfig { escape_speed: 0.5, ..cfg };
    let again = field_row(&rows[4], &g, &slower, &mut reused).unwrap();
    assert_eq!(dense(&again), dense(&field_row(&rows[4], &g, &slower, &mut FieldScratch::default()).unwrap()));
    assert_ne!(dense(&again), fields[4]);
}

/// A stop-snap slot snaps exactly when its goal's whole run puts the agent within the radius
/// (the early-ending run decides as the whole run does), and a slot that does not snap stores a
/// D_m beyond it; on the bucket queue (the defaults) and on the binary heap (a cost ratio too
/// large for the buckets), with goals in the agent's cell too. (The one case where the early run
/// and the whole run may disagree, a whole run restarting on the heap after the agent settled,
/// is not built here: the kernel's tests cover such restarts.)
#[test]
fn stop_snap_decisions_follow_the_whole_run() {
    let g = geometry();
    let mut unit = uniform(11u64);
    let (mut snapped, mut kept) = (0, 0);
    for trial in 0..60 {
        let cfg =
            if trial % 2 == 0 { GeodesicConfig::default() } else { GeodesicConfig { lambda_safe_per_m: 1e7, ..GeodesicConfig::default() } };
        let mut eff: Vec<bool> = (0..g.cells()).map(|_| unit() < 0.8).collect();
        eff[g.idx(0, g.k)] = true;
        let bev = bev_from_eff(&g, &eff);
        // Every fifth goal in the agent's own cell (which snaps without an early run).
        let goal = if trial % 5 == 0 { [0.02, 0.0] } else { [0.2 + 1.3 * unit() as f32, 1.4 * unit() as f32 - 0.7] };
        let frame = |stop_snap: bool| {
            let slots = [slot(0, "anchor", [3.0, 0.0], false), slot(1, "toward_object", goal, stop_snap)];
            geodesic_frame(&bev, &slots, "s", 2, &g, &cfg, &mut GeodesicScratch::default()).rows
        };
        let (with_snap, whole) = (frame(true), frame(false));
        let (Some(row), Some(reference)) = (with_snap.get(1), whole.get(1)) else { continue };
        let want = f64::from(reference.agent_d_m) <= cfg.stop_snap_radius_m;
        assert_eq!(row.stop_snapped, want, "trial {trial}: whole-run D_m {}", reference.agent_d_m);
        if want {
            assert_eq!((row.goal_row, row.goal_col, row.agent_d_m), (row.agent_row, row.agent_col, 0.0));
            snapped += 1;
        } else {
            assert_eq!(row.agent_d_m.to_bits(), reference.agent_d_m.to_bits());
            kept += 1;
        }
    }
    assert!(snapped > 5 && kept > 5, "both outcomes covered: {snapped} / {kept}");
}

/// A scratch reused from frame to frame forgets the previous frame's runs: two frames whose
/// slots share goal cells but not their grids give, through one scratch, the rows each gives
/// through a fresh one.
#[test]
fn a_reused_geodesic_scratch_forgets_the_previous_frame() {
    let g = geometry();
    let open = vec![true; g.cells()];
    let mut walled = open.clone();
    (0..g.cols - 10).for_each(|c| walled[g.idx(20, c)] = false);
    let slots = [slot(0, "anchor", [3.0, 0.0], false), slot(1, "enter_region", [2.5, 1.0], false)];
    let cfg = GeodesicConfig::default();
    let mut reused = GeodesicScratch::default();
    for eff in [&open, &walled, &open] {
        let bev = bev_from_eff(&g, eff);
        let got = geodesic_frame(&bev, &slots, "s", 2, &g, &cfg, &mut reused).rows;
        let want = geodesic_frame(&bev, &slots, "s", 2, &g, &cfg, &mut GeodesicScratch::default()).rows;
        assert_eq!(got.len(), 2);
        for (a, b) in got.iter().zip(&want) {
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(
                (bits(a.d_w.values()), bits(a.d_m.values()), a.pred.values()),
                (bits(b.d_w.values()), bits(b.d_m.values()), b.pred.values())
            );
        }
    }
}
