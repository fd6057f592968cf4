//! Properties of a complete build of synthetic bundles: every table, the families, the
//! geometry, and the physics of the stored targets.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::{BTreeMap, BTreeSet, HashMap};

use arrow_array::Array;
use cofls_kernels::edt::Edt;
use cofls_pipeline::default_bundle::ensure_default_bundle;
use cofls_pipeline::manifest::read_manifest;
use cofls_pipeline::store::OutputLayout;
use cofls_schemas::parquet_io::read_kv_metadata;
use cofls_schemas::{BevRow, EpisodeRow, Family, FieldRow, FrameRow, GeodesicRow, RasterGeometry, SlotRow, TableContext, TargetRow};
use common::*;

struct Built {
    ctx: TableContext,
    frames: Vec<FrameRow>,
    slots: Vec<SlotRow>,
    bev: Vec<BevRow>,
    geo: Vec<GeodesicRow>,
    fields: Vec<FieldRow>,
    targets: Vec<TargetRow>,
}

fn load(out: &std::path::Path, cfg: &cofls_pipeline::config::ResolvedConfig) -> Built {
    let ctx = default_context(cfg);
    Built {
        ctx,
        frames: read_table(out, "frames", &ctx),
        slots: read_table(out, "slots", &ctx),
        bev: read_table(out, "bev", &ctx),
        geo: read_table(out, "geodesic", &ctx),
        fields: read_table(out, "fields", &ctx),
        targets: read_table(out, "targets", &ctx),
    }
}

#[test]
fn default_build_is_complete_and_physically_sound() {
    let out = scratch("default-build");
    let bundle = ensure_default_bundle(&OutputLayout::new(&out)).unwrap();
    let cfg = config("");
    let report = run_build(&bundle, &out, &cfg, 2);
    assert!(report.manifest_written);
    let b = load(&out, &cfg);
    let episodes: Vec<EpisodeRow> = read_table(&out, "episodes", &b.ctx);
    assert!(!episodes.is_empty() && !b.frames.is_empty() && !b.geo.is_empty());
    assert_eq!(b.fields.len(), b.geo.len());
    assert_eq!(b.targets.len(), b.geo.len());

    for bev in &b.bev {
        let g = &b.ctx.geometry;
        let agent = g.idx(bev.agent_row as usize, bev.agent_col as usize);
        assert!(bev.mask[agent] & cofls_schemas::mask_bits::EFF != 0, "the agent cell is effective free space");
        assert_eq!(bev.n_eff as usize, bev.mask.iter().filter(|m| *m & cofls_schemas::mask_bits::EFF != 0).count());
    }
    families_appear_and_texts_name_targets(&b);
    region_goals_are_on_the_agents_storey(&b, &bundle);
    trajectories_start_at_origin_and_end_at_goal(&b);
    distances_are_ordered(&b);
    field_directions_are_unit_and_escapes_approach_free_space(&b);
    geometry_metadata_matches_arrays(&out, &b.ctx.geometry);
    let _ = std::fs::remove_dir_all(&out);
}

fn families_appear_and_texts_name_targets(b: &Built) {
    let by_key: HashMap<(&str, u32, u16), &SlotRow> =
        b.slots.iter().map(|s| ((s.episode_id.as_str(), s.frame_idx, s.candidate), s)).collect();
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    for g in &b.geo {
        *seen.entry(g.family.clone()).or_default() += 1;
        let s = by_key[&(g.episode_id.as_str(), g.frame_idx, g.candidate)];
        assert_eq!(s.family, g.family);
        let fam = Family::parse(&s.family).unwrap();
        if fam.is_object() || (fam.is_region() && fam != Family::ImplicitTurn) {
            let name = s.target_name.as_deref().unwrap();
            assert!(s.instruction.contains(name), "{:?} does not name {name}", s.instruction);
        }
        if fam == Family::Anchor {
            assert_eq!(g.slot, 0);
        } else {
            assert!(g.slot > 0);
        }
    }
    region_targets_are_ranked_first(&b.slots);
    for f in Family::ALL {
        if f == Family::Forward {
            continue; // off by default
        }
        assert!(seen.get(f.as_str()).copied().unwrap_or(0) > 0, "family {f} never appears in the default build: {seen:?}");
    }
}

/// SPEC 5.2 "region-family candidates are ranked first": in every frame's pool (candidate order),
/// the first candidate of each visible region comes before the first candidate of any object
/// (the other families of the same targets follow, regions again first).
fn region_targets_are_ranked_first(slots: &[SlotRow]) {
    let mut frames: BTreeMap<(&str, u32), Vec<&SlotRow>> = BTreeMap::new();
    for s in slots {
        frames.entry((s.episode_id.as_str(), s.frame_idx)).or_default().push(s);
    }
    let (mut regions_checked, mut frames_with_both) = (0, 0);
    for pool in frames.values_mut() {
        pool.sort_by_key(|s| s.candidate);
        let (mut regions, mut objects) = (BTreeSet::new(), BTreeSet::new());
        for s in pool.iter() {
            let family = Family::parse(&s.family).unwrap();
            if family.is_region() {
                if regions.insert(s.region_id.unwrap()) {
                    assert!(objects.is_empty(), "a region is first ranked after an object in {:?}", (&s.episode_id, s.frame_idx));
                    regions_checked += 1;
                }
            } else if family.is_object() {
                objects.insert(s.object_id.unwrap());
            }
        }
        frames_with_both += usize::from(!regions.is_empty() && !objects.is_empty());
    }
    assert!(regions_checked > 0 && frames_with_both > 0, "the check saw {regions_checked} regions, {frames_with_both} mixed pools");
}

/// Regression: in the two-floor scene a room of the other storey, seen through the stairwell, got
/// a "goal" on the navigable floor below it, at the agent's feet (51 slots of the default build
/// with no action). A region's goal lies in its AABB in height too, and no region holding the
/// agent is a goal.
fn region_goals_are_on_the_agents_storey(b: &Built, bundle: &std::path::Path) {
    let positions: HashMap<(&str, u32), [f32; 3]> = b.frames.iter().map(|f| ((f.episode_id.as_str(), f.frame_idx), f.position)).collect();
    let scenes: HashMap<(&str, u32), &str> = b.frames.iter().map(|f| ((f.episode_id.as_str(), f.frame_idx), f.scene.as_str())).collect();
    let mut semantics = HashMap::new();
    let mut checked = 0;
    for s in b.slots.iter().filter(|s| Family::parse(&s.family).is_some_and(|f| f.is_region())) {
        let key = (s.episode_id.as_str(), s.frame_idx);
        let scene = scenes[&key];
        let sem = semantics
            .entry(scene)
            .or_insert_with(|| cofls_bundle::semantic::read_semantics(&bundle.join(format!("scenes/{scene}/semantic.json"))).unwrap());
        let region = sem.regions.iter().find(|r| Some(r.id) == s.region_id).unwrap();
        let (lo, hi) = (region.aabb.min(), region.aabb.max());
        let y = f64::from(s.goal_world[1]);
        assert!(y >= lo[1] - 0.5 && y <= hi[1] + 0.5, "{key:?}: region {} goal at y {y} outside its span {lo:?}..{hi:?}", region.id);
        let a = positions[&key].map(f64::from);
        let holds = a[0] >= lo[0] && a[0] <= hi[0] && a[2] >= lo[2] && a[2] <= hi[2] && a[1] >= lo[1] - 0.5 && a[1] <= hi[1] + 0.5;
        assert!(!holds, "{key:?}: region {} holds the agent", region.id);
        checked += 1;
    }
    assert!(checked > 100, "{checked} region candidates");
    let degenerate = b.targets.iter().filter(|t| t.action.is_none()).count();
    assert!(degenerate * 200 < b.targets.len(), "{degenerate} of {} slots have no action", b.targets.len());
}

fn traj_end(t: &TargetRow) -> [f32; 2] {
    let n = t.trajectory.len();
    [t.trajectory[n - 2], t.trajectory[n - 1]]
}

fn trajectories_start_at_origin_and_end_at_goal(b: &Built) {
    let g = &b.ctx.geometry;
    for (geo, t) in b.geo.iter().zip(&b.targets) {
        assert_eq!((geo.episode_id.as_str(), geo.frame_idx, geo.slot), (t.episode_id.as_str(), t.frame_idx, t.slot));
        assert_eq!([t.trajectory[0], t.trajectory[1]], [0.0, 0.0]);
        let (gx, gy) = g.center(geo.goal_row as usize, geo.goal_col as usize);
        let at_origin_cell = (geo.agent_row, geo.agent_col) == (0, g.k as u16);
        if t.path_length_m > 0.0 || at_origin_cell {
            let end = traj_end(t);
            assert!(
                (f64::from(end[0]) - gx).abs() < 1e-5 && (f64::from(end[1]) - gy).abs() < 1e-5,
                "trajectory ends at {end:?}, goal ({gx}, {gy})"
            );
        }
        assert!(geo.agent_d_w.is_finite(), "retained slots reach their goal");
    }
}

fn distances_are_ordered(b: &Built) {
    let g = &b.ctx.geometry;
    for geo in b.geo.iter().step_by(3) {
        let (gx, gy) = g.center(geo.goal_row as usize, geo.goal_col as usize);
        let (d_w, d_m) = (geo.d_w.to_dense(), geo.d_m.to_dense());
        let max_dw = d_w.iter().copied().filter(|d| d.is_finite()).fold(0f32, f32::max);
        assert_eq!(geo.b_obs, geo.w_g * max_dw + 1.0, "b_obs = w_g max finite D_w + 1");
        assert_eq!(geo.reachable().len(), d_w.iter().filter(|d| d.is_finite()).count());
        for i in 0..g.cells() {
            let (dw, dm) = (d_w[i], d_m[i]);
            if !dw.is_finite() {
                assert!(!dm.is_finite());
                continue;
            }
            let (x, y) = g.center(i / g.cols, i % g.cols);
            let euclid = (x - gx).hypot(y - gy) as f32;
            assert!(dw + 1e-4 >= dm && dm + 1e-4 >= euclid, "D_w {dw} >= D_m {dm} >= euclid {euclid} fails");
        }
    }
}

fn field_directions_are_unit_and_escapes_approach_free_space(b: &Built) {
    let g = &b.ctx.geometry;
    let mut edt = Edt::new();
    let n = g.cells();
    let (mut dist, mut checked_escape) = (vec![0f32; n], 0usize);
    for (geo, f) in b.geo.iter().zip(&b.fields).step_by(5) {
        let (d_w, d_m) = (geo.d_w.to_dense(), geo.d_m.to_dense());
        let reach: Vec<bool> = d_w.iter().map(|d| d.is_finite()).collect();
        edt.run(&reach, g.rows, g.cols, 1.0, &mut dist);
        for i in 0..n {
            let (vx, vy) = (f.field.get(2 * i), f.field.get(2 * i + 1));
            let mag = (vx * vx + vy * vy).sqrt();
            if reach[i] {
                // |V| = D_m / v_norm with a unit direction (f16 storage: relative error ~1e-3).
                let want = d_m[i] / 5.0;
                if d_m[i] > 0.0 {
                    assert!((mag - want).abs() <= 2e-3 * want.max(0.05), "cell {i}: |V| {mag}, D_m/v_norm {want}");
                } else {
                    assert_eq!(mag, 0.0);
                }
            } else {
                assert!((mag - 1.0).abs() < 2e-3, "escape speed is s_esc = 1: {mag}");
                let ang = vy.atan2(vx);
                let (r, c) = ((i / g.cols) as isize + ang.cos().round() as isize, (i % g.cols) as isize + ang.sin().round() as isize);
                if r >= 0 && c >= 0 && (r as usize) < g.rows && (c as usize) < g.cols {
                    let j = r as usize * g.cols + c as usize;
                    assert!(dist[j] < dist[i], "escape vector at {i} does not approach reachable space");
                    checked_escape += 1;
                }
            }
        }
    }
    assert!(checked_escape > 1000);
}

fn geometry_metadata_matches_arrays(out: &std::path::Path, g: &RasterGeometry) {
    let m = read_manifest(&OutputLayout::new(out)).unwrap();
    assert_eq!(m.raster["rows"], g.rows);
    assert_eq!(m.raster["cols"], g.cols);
    for table in ["bev", "geodesic", "fields"] {
        let f = m.files().into_iter().find(|f| f.file.starts_with(&format!("data/{table}/"))).unwrap().clone();
        let kv = read_kv_metadata(std::fs::read(out.join(&f.file)).unwrap()).unwrap();
        let raster: serde_json::Value = serde_json::from_str(&kv["cofls.raster"]).unwrap();
        assert_eq!(raster["rows"], g.rows, "{table}");
        assert_eq!(raster["cols"], g.cols, "{table}");
        assert_eq!(raster["res_m"], g.res_m, "{table}");
    }
}

#[test]
fn fine_raster_builds_with_matching_geometry() {
    let dir = scratch("fine-raster");
    let bundle = dir.join("bundle");
    synth(&bundle, &small_synth_options(3));
    let out = dir.join("out");
    let cfg = config("[bev]\nres_m = 0.05\n");
    run_build(&bundle, &out, &cfg, 2);
    let b = load(&out, &cfg);
    assert_eq!((b.ctx.geometry.rows, b.ctx.geometry.cols), (101, 201));
    assert!(!b.geo.is_empty());
    for geo in &b.geo {
        assert_eq!(geo.d_w.len(), 101 * 201);
    }
    for f in &b.fields {
        assert_eq!(f.field.len(), 2 * 101 * 201);
    }
    trajectories_start_at_origin_and_end_at_goal(&b);
    distances_are_ordered(&b);
    geometry_metadata_matches_arrays(&out, &b.ctx.geometry);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn tables_are_shard_aligned_and_sorted() {
    let dir = scratch("aligned");
    let bundle = dir.join("bundle");
    synth(&bundle, &small_synth_options(5));
    let out = dir.join("out");
    let cfg = config("[pipeline]\nepisodes_per_shard = 1\n");
    run_build(&bundle, &out, &cfg, 2);
    let ctx = default_context(&cfg);
    let m = read_manifest(&OutputLayout::new(&out)).unwrap();
    assert!(m.shards.len() >= 2);
    for s in &m.shards {
        let shard_eps: BTreeSet<String> = s.episodes.iter().map(|e| e.split_once('/').unwrap().1.to_string()).collect();
        for table in ["episodes", "frames", "slots", "bev", "geodesic", "fields", "targets"] {
            let f = m.stages.values().flat_map(|st| st.shards.iter()).find(|e| e.shard == s.index && e.files.contains_key(table)).unwrap();
            let batch = cofls_schemas::parquet_io::decode_parquet(std::fs::read(out.join(&f.files[table].file)).unwrap()).unwrap();
            let ids = batch.column_by_name("episode_id").unwrap();
            let ids = ids.as_any().downcast_ref::<arrow_array::StringArray>().unwrap();
            for i in 0..ids.len() {
                assert!(shard_eps.contains(ids.value(i)), "{table} of shard {} holds episode {}", s.index, ids.value(i));
            }
        }
    }
    let frames: Vec<FrameRow> = read_table(&out, "frames", &ctx);
    for w in frames.windows(2) {
        if w[0].episode_id == w[1].episode_id {
            assert!(w[1].frame_idx > w[0].frame_idx, "frames sorted by frame within an episode");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
