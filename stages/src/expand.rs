//! Stage 2, expand: the K-slot instruction pool of a frame (SPEC 5.2).
//!
//! Inputs: a `frames` row (pose, active sub-instruction, remaining sub-path), its decoded depth and
//! semantic images, the scene's semantics (objects with mpcat40 categories and regions, AABBs) and
//! navmesh. Outputs: the frame's `slots` rows, the candidate pool in rank order: candidate 0 is
//! the human anchor (sub-instruction text and sub-goal, with the remaining sub-path in the ego
//! frame), then up to K-1 primaries and `backups` backups sampled from what the frame shows, in
//! tiers: one candidate per visible target with a random applicable family, region-grounded
//! first (enter, turn into, exit-enter, turn and exit-enter, target-implicit turn), then
//! object-grounded (toward, past); then the other applicable families of the same targets
//! (regions first again); then the optional forward family. A rare terminal candidate ("stop
//! here") is inserted among the primaries. Candidates whose goal has no navigable point go to
//! `rejects`.
//!
//! Visibility: an object covers at least `object_min_pixels` (at 224x224-equivalent resolution),
//! its category at least `category_min_pixels`, its category is in the allow list and its centre
//! lies 0.3-8 m away; a region's objects cover at least `region_min_pixels` and it is not a
//! region the agent stands in (regions overlap: a stairwell's storeys, doorways). Goals: objects, the first navigable point walking from the centre
//! toward the agent (at most 1 m); passed objects, the same walk from a point beside and past the
//! object;
//! regions, the median-range navigable floor point of the region seen in the frame (else the
//! navigable point of its AABB nearest the agent); side = sign of the goal's bearing when it is
//! more than `side_threshold_deg` off-axis.
//!
//! Invariants: all randomness comes from generators keyed by (seed, episode, frame, purpose), so
//! the pool does not depend on thread order; every grounded candidate's text names its object or
//! region except the target-implicit turn (which by design names only the side).

use std::collections::BTreeMap;

use cofls_bundle::semantic::SceneSemantics;
use cofls_bundle::ReasonCode;
use cofls_schemas::{Family, FrameRow, RejectRow, Side, SlotRow, OBJECT_ALLOW_LIST};
use serde::{Deserialize, Serialize};

use crate::camera::Camera;
use crate::navindex::NavIndex;
use crate::pose::Pose;
use crate::rng::KeyedRng;
use crate::templates::{fill, object_display_name, phrases, region_display_name};

pub const NAME: &str = "expand";
pub const VERSION: u32 = 2;

/// Which template families may be sampled.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FamilySwitches {
    pub toward_object: bool,
    pub pass_object: bool,
    pub enter_region: bool,
    pub turn_into_region: bool,
    pub exit_enter_region: bool,
    pub turn_exit_enter_region: bool,
    pub implicit_turn: bool,
    pub forward: bool,
    pub terminal: bool,
}

impl Default for FamilySwitches {
    fn default() -> Self {
        Self {
            toward_object: true,
            pass_object: true,
            enter_region: true,
            turn_into_region: true,
            exit_enter_region: true,
            turn_exit_enter_region: true,
            implicit_turn: true,
            forward: false,
            terminal: true,
        }
    }
}

impl FamilySwitches {
    pub fn enabled(&self, f: Family) -> bool {
        match f {
            Family::Anchor => true,
            Family::TowardObject => self.toward_object,
            Family::PassObject => self.pass_object,
            Family::EnterRegion => self.enter_region,
            Family::TurnIntoRegion => self.turn_into_region,
            Family::ExitEnterRegion => self.exit_enter_region,
            Family::TurnExitEnterRegion => self.turn_exit_enter_region,
            Family::ImplicitTurn => self.implicit_turn,
            Family::Forward => self.forward,
            Family::Terminal => self.terminal,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExpandConfig {
    /// Seed of every random draw of this stage (keyed further by episode, frame and purpose).
    pub seed: u64,
    /// Slots per frame, anchor included.
    pub k_slots: usize,
    /// Candidates ranked after the K-1 primaries, used when primaries fail to ground.
    pub backups: usize,
    /// Pixels (at 224x224-equivalent resolution) an object must cover to be visible.
    pub object_min_pixels: u32,
    /// Pixels its category must cover in the frame for the object to be named.
    pub category_min_pixels: u32,
    /// Pixels the objects of a region must cover for the region to be visible.
    pub region_min_pixels: u32,
    pub object_min_distance_m: f64,
    pub object_max_distance_m: f64,
    /// Largest distance from an object's centre to its goal.
    pub object_goal_max_offset_m: f64,
    /// Step of the walk from an object's centre toward the agent in search of a navigable goal.
    pub object_goal_step_m: f64,
    /// How far past a passed object's centre (along the line of sight) its goal lies, at most
    /// half a metre beyond its far side.
    pub pass_beyond_m: f64,
    /// A region goal more than this far off-axis gives a left or right side.
    pub side_threshold_deg: f64,
    /// Goal distance of the forward family.
    pub forward_distance_m: f64,
    pub terminal_probability: f64,
    /// Height tolerance of navigability checks against the agent's floor.
    pub navigable_height_tolerance_m: f64,
    pub allow_list: Vec<String>,
    pub families: FamilySwitches,
}

impl Default for ExpandConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            k_slots: 4,
            backups: 3,
            object_min_pixels: 150,
            category_min_pixels: 500,
            region_min_pixels: 1000,
            object_min_distance_m: 0.3,
            object_max_distance_m: 8.0,
            object_goal_max_offset_m: 1.0,
            object_goal_step_m: 0.05,
            pass_beyond_m: 1.0,
            side_threshold_deg: 15.0,
            forward_distance_m: 2.0,
            terminal_probability: 0.005,
            navigable_height_tolerance_m: 0.5,
            allow_list: OBJECT_ALLOW_LIST.iter().map(|s| s.to_string()).collect(),
            families: FamilySwitches::default(),
        }
    }
}

impl ExpandConfig {
    pub fn validate(&self) -> Result<(), String> {
        if !(1..=64).contains(&self.k_slots) {
            return Err(format!("expand.k_slots = {} must be in 1..=64", self.k_slots));
        }
        if !(self.object_min_distance_m >= 0.0 && self.object_max_distance_m > self.object_min_distance_m) {
            return Err("expand.object_min_distance_m must be >= 0 and below object_max_distance_m".into());
        }
        if !(self.object_goal_step_m > 0.0 && self.object_goal_max_offset_m >= 0.0 && self.pass_beyond_m >= 0.0) {
            return Err("expand: object_goal_step_m must be > 0, object_goal_max_offset_m and pass_beyond_m >= 0".into());
        }
        if !(0.0..=1.0).contains(&self.terminal_probability) {
            return Err("expand.terminal_probability must be in [0, 1]".into());
        }
        if !(0.0..90.0).contains(&self.side_threshold_deg) {
            return Err("expand.side_threshold_deg must be in [0, 90)".into());
        }
        if self.allow_list.iter().any(|c| c.trim().is_empty()) {
            return Err("expand.allow_list has an empty category".into());
        }
        Ok(())
    }
}

#[derive(Debug, Clone)]
struct ObjectInfo {
    id: u32,
    category: String,
    region: Option<u32>,
    center: [f64; 3],
    size: [f64; 3],
    is_floor: bool,
}

#[derive(Debug, Clone)]
struct RegionInfo {
    id: u32,
    category: String,
    lo: [f64; 3],
    hi: [f64; 3],
}

impl RegionInfo {
    fn contains_xz(&self, x: f64, z: f64) -> bool {
        x >= self.lo[0] && x <= self.hi[0] && z >= self.lo[2] && z <= self.hi[2]
    }
    fn area(&self) -> f64 {
        (self.hi[0] - self.lo[0]) * (self.hi[2] - self.lo[2])
    }
}

/// A scene's semantics and navmesh, indexed for the stages.
pub struct SceneInfo {
    pub nav: NavIndex,
    objects: Vec<ObjectInfo>,
    /// Object slot by semantic id (u32::MAX = unknown id).
    by_id: Vec<u32>,
    regions: BTreeMap<u32, RegionInfo>,
}

impl SceneInfo {
    pub fn new(sem: &SceneSemantics, nav: NavIndex) -> Self {
        let mut objects: Vec<ObjectInfo> = sem
            .objects
            .iter()
            .map(|o| ObjectInfo {
                id: o.id,
                category: o.category.clone(),
                region: o.region,
                center: o.aabb.center,
                size: o.aabb.size,
                is_floor: o.category == "floor",
            })
            .collect();
        objects.sort_by_key(|o| o.id);
        let max_id = objects.last().map_or(0, |o| o.id) as usize;
        let mut by_id = vec![u32::MAX; max_id + 1];
        for (k, o) in objects.iter().enumerate() {
            by_id[o.id as usize] = k as u32;
        }
        let regions = sem
            .regions
            .iter()
            .map(|r| (r.id, RegionInfo { id: r.id, category: r.category.clone(), lo: r.aabb.min(), hi: r.aabb.max() }))
            .collect();
        Self { nav, objects, by_id, regions }
    }

    fn object(&self, id: u16) -> Option<&ObjectInfo> {
        match self.by_id.get(id as usize) {
            Some(&k) if k != u32::MAX => self.objects.get(k as usize),
            _ => None,
        }
    }

    /// The smallest region that holds the agent (see [`holds_agent`]).
    fn current_region(&self, p: [f64; 3]) -> Option<&RegionInfo> {
        self.regions.values().filter(|r| holds_agent(r, p)).min_by(|a, b| a.area().total_cmp(&b.area()).then(a.id.cmp(&b.id)))
    }
}

/// Whether a region's AABB holds the agent at `p`: in XZ, with its floor within the AABB's
/// vertical span give or take half a metre. Regions overlap (a stairwell's storeys, a doorway):
/// the smallest such region is the current one, and none of them is a goal to go to.
fn holds_agent(r: &RegionInfo, p: [f64; 3]) -> bool {
    r.contains_xz(p[0], p[2]) && p[1] >= r.lo[1] - 0.5 && p[1] <= r.hi[1] + 0.5
}

/// What expansion needs besides the frame: the camera and the resolved config.
pub struct ExpandContext {
    pub camera: Camera,
    pub cfg: ExpandConfig,
}

#[derive(Debug, Default)]
pub struct FrameExpansion {
    pub slots: Vec<SlotRow>,
    pub rejects: Vec<RejectRow>,
}

/// Candidates of one kind: one per target with a random family, and the other families.
#[derive(Default)]
struct Tiered {
    primary: Vec<Candidate>,
    extra: Vec<Candidate>,
}

/// A candidate before ranking.
struct Candidate {
    family: Family,
    text: String,
    side: Option<Side>,
    object: Option<(u32, String)>,
    region: Option<(u32, String)>,
    target_name: Option<String>,
    goal: [f64; 3],
}

struct FrameView<'a> {
    frame: &'a FrameRow,
    pose: Pose,
    ctx: &'a ExpandContext,
    scene: &'a SceneInfo,
}

impl FrameView<'_> {
    fn rng(&self, purpose: &str) -> KeyedRng {
        KeyedRng::new(self.ctx.cfg.seed, &self.frame.episode_id, self.frame.frame_idx, purpose)
    }

    fn navigable(&self, x: f64, z: f64) -> Option<f64> {
        self.scene.nav.height_near(x, z, self.pose.position[1], self.ctx.cfg.navigable_height_tolerance_m)
    }

    fn reject(&self, message: String) -> RejectRow {
        RejectRow {
            stage: NAME.to_string(),
            split: self.frame.split.clone(),
            episode_id: Some(self.frame.episode_id.clone()),
            frame_idx: Some(self.frame.frame_idx),
            candidate: None,
            reason: ReasonCode::CandidateNoNavigableGoal.as_str().to_string(),
            message,
            file: None,
        }
    }

    fn side_of(&self, goal: [f64; 3]) -> Option<Side> {
        let e = self.pose.ego_from_world(goal);
        let theta = e[1].atan2(e[0]);
        if theta.abs() <= self.ctx.cfg.side_threshold_deg.to_radians() {
            None
        } else if theta > 0.0 {
            Some(Side::Left)
        } else {
            Some(Side::Right)
        }
    }

    fn phrase(&self, family: Family, key: &str) -> &'static str {
        let list = phrases(family);
        list[self.rng(&format!("phrase:{}:{key}", family.as_str())).below(list.len())]
    }
}

/// Expands one frame into its ranked candidate pool.
pub fn expand_frame(frame: &FrameRow, semantic: &[u16], depth_mm: &[u16], scene: &SceneInfo, ctx: &ExpandContext) -> FrameExpansion {
    let pose = Pose { position: frame.position.map(f64::from), yaw_rad: f64::from(frame.yaw_rad) };
    let view = FrameView { frame, pose, ctx, scene };
    let mut out = FrameExpansion::default();
    let counts = pixel_counts(semantic, scene);
    let scale = f64::from(ctx.camera.width * ctx.camera.height) / (224.0 * 224.0);
    let current = scene.current_region(pose.position);
    let regions = region_candidates(&view, &counts, scale, current, semantic, depth_mm, &mut out.rejects);
    let objects = object_candidates(&view, &counts, scale, &mut out.rejects);
    let tiers =
        [(regions.primary, "regions"), (objects.primary, "objects"), (regions.extra, "regions:extra"), (objects.extra, "objects:extra")];
    let mut pool: Vec<Candidate> = Vec::new();
    for (mut tier, name) in tiers {
        view.rng(&format!("order:{name}")).shuffle(&mut tier);
        pool.extend(tier);
    }
    pool.extend(forward_candidate(&view));
    insert_terminal(&view, &mut pool);
    let keep = ctx.cfg.k_slots.saturating_sub(1) + ctx.cfg.backups;
    pool.truncate(keep);
    out.slots.push(anchor_slot(&view));
    for (k, c) in pool.into_iter().enumerate() {
        out.slots.push(slot_row(&view, c, k + 1));
    }
    out
}

/// Pixels per semantic id (index = id; ids unknown to the scene are not counted).
fn pixel_counts(semantic: &[u16], scene: &SceneInfo) -> Vec<u32> {
    let mut counts = vec![0u32; scene.by_id.len()];
    for &id in semantic {
        if let Some(c) = counts.get_mut(id as usize) {
            *c += 1;
        }
    }
    counts
}

fn anchor_slot(v: &FrameView<'_>) -> SlotRow {
    let f = v.frame;
    let goal = f.subgoal.map(f64::from);
    let e = v.pose.ego_from_world(goal);
    SlotRow {
        episode_id: f.episode_id.clone(),
        frame_idx: f.frame_idx,
        candidate: 0,
        family: Family::Anchor.as_str().to_string(),
        instruction: f.sub_text.clone(),
        side: None,
        object_id: None,
        object_category: None,
        region_id: None,
        region_category: None,
        target_name: None,
        goal_world: f.subgoal,
        goal_ego: [e[0] as f32, e[1] as f32],
        stop_snap: f.sub_is_last,
        is_backup: false,
        subpath_ego: f.subpath.iter().map(|p| v.pose.ego_from_world(p.map(f64::from)).map(|x| x as f32)).collect(),
    }
}

fn slot_row(v: &FrameView<'_>, c: Candidate, rank: usize) -> SlotRow {
    let e = v.pose.ego_from_world(c.goal);
    SlotRow {
        episode_id: v.frame.episode_id.clone(),
        frame_idx: v.frame.frame_idx,
        candidate: rank as u16,
        family: c.family.as_str().to_string(),
        instruction: c.text,
        side: c.side.map(|s| s.as_str().to_string()),
        object_id: c.object.as_ref().map(|o| o.0),
        object_category: c.object.map(|o| o.1),
        region_id: c.region.as_ref().map(|r| r.0),
        region_category: c.region.map(|r| r.1),
        target_name: c.target_name,
        goal_world: c.goal.map(|x| x as f32),
        goal_ego: [e[0] as f32, e[1] as f32],
        stop_snap: matches!(c.family, Family::TowardObject | Family::Terminal),
        is_backup: rank >= v.ctx.cfg.k_slots,
        subpath_ego: Vec::new(),
    }
}

// ---------------------------------------------------------------------------------------------
// regions

fn region_candidates(
    v: &FrameView<'_>,
    counts: &[u32],
    scale: f64,
    current: Option<&RegionInfo>,
    semantic: &[u16],
    depth_mm: &[u16],
    rejects: &mut Vec<RejectRow>,
) -> Tiered {
    let mut per_region: BTreeMap<u32, u64> = BTreeMap::new();
    for o in &v.scene.objects {
        if let (Some(r), c) = (o.region, counts[o.id as usize]) {
            if c > 0 {
                *per_region.entry(r).or_default() += u64::from(c);
            }
        }
    }
    let min_px = f64::from(v.ctx.cfg.region_min_pixels) * scale;
    let visible: Vec<&RegionInfo> = per_region
        .iter()
        .filter(|(_, &px)| px as f64 >= min_px)
        .filter_map(|(id, _)| v.scene.regions.get(id))
        .filter(|r| !holds_agent(r, v.pose.position))
        .collect();
    let mut out = Tiered::default();
    if visible.is_empty() {
        return out;
    }
    let floor_points = visible_floor_points(v, semantic, depth_mm);
    for r in visible {
        let goal = region_goal(v, r, floor_points.get(&r.id).map(Vec::as_slice).unwrap_or(&[]));
        let Some(goal) = goal else {
            rejects.push(v.reject(format!("region {} ({}) has no navigable point at the agent's level", r.id, r.category)));
            continue;
        };
        let mut families = region_families(v, current, goal);
        v.rng(&format!("region_family:{}", r.id)).shuffle(&mut families);
        for (k, f) in families.into_iter().enumerate() {
            let c = region_candidate(v, r, current, goal, f);
            if k == 0 {
                out.primary.push(c);
            } else {
                out.extra.push(c);
            }
        }
    }
    out
}

/// Navigable floor points seen in the frame, per region, with their range from the agent.
fn visible_floor_points(v: &FrameView<'_>, semantic: &[u16], depth_mm: &[u16]) -> BTreeMap<u32, Vec<(f64, [f64; 3])>> {
    const STRIDE: u32 = 4;
    let cam = &v.ctx.camera;
    let mut out: BTreeMap<u32, Vec<(f64, [f64; 3])>> = BTreeMap::new();
    for row in (STRIDE / 2..cam.height).step_by(STRIDE as usize) {
        for col in (STRIDE / 2..cam.width).step_by(STRIDE as usize) {
            let i = (row * cam.width + col) as usize;
            let Some(obj) = v.scene.object(semantic[i]) else { continue };
            let (true, Some(region), Some(z)) = (obj.is_floor, obj.region, cam.depth_m(depth_mm[i])) else { continue };
            let p = cam.back_project(&v.pose, col, row, z);
            let in_region = v.scene.regions.get(&region).is_some_and(|r| r.contains_xz(p[0], p[2]));
            // The floor seen must be the navigable floor there, not one of another storey
            // seen through a stairwell above or below it.
            let on_floor = |h: f64| (p[1] - h).abs() <= v.ctx.cfg.navigable_height_tolerance_m;
            if let (true, Some(h)) = (in_region, v.navigable(p[0], p[2]).filter(|&h| on_floor(h))) {
                let range = (p[0] - v.pose.position[0]).hypot(p[2] - v.pose.position[2]);
                out.entry(region).or_default().push((range, [p[0], h, p[2]]));
            }
        }
    }
    out
}

/// The median-range visible navigable floor point of the region, else the navigable point of
/// its AABB (on a 0.25 m grid, within its height span give or take half a metre) nearest the
/// agent.
fn region_goal(v: &FrameView<'_>, r: &RegionInfo, seen: &[(f64, [f64; 3])]) -> Option<[f64; 3]> {
    if !seen.is_empty() {
        let mut sorted = seen.to_vec();
        sorted.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1[0].total_cmp(&b.1[0])).then(a.1[2].total_cmp(&b.1[2])));
        return Some(sorted[sorted.len() / 2].1);
    }
    const STEP: f64 = 0.25;
    let (nx, nz) = (((r.hi[0] - r.lo[0]) / STEP) as usize, ((r.hi[2] - r.lo[2]) / STEP) as usize);
    let a = v.pose.position;
    let mut best: Option<(f64, [f64; 3])> = None;
    for i in 0..=nx.min(400) {
        for j in 0..=nz.min(400) {
            let (x, z) = (r.lo[0] + i as f64 * STEP, r.lo[2] + j as f64 * STEP);
            // Inside the AABB in height too: a region of another storey has no goal here.
            if let Some(h) = v.navigable(x, z).filter(|&h| h >= r.lo[1] - 0.5 && h <= r.hi[1] + 0.5) {
                let d = (x - a[0]).hypot(z - a[2]);
                if best.is_none_or(|b| d < b.0) {
                    best = Some((d, [x, h, z]));
                }
            }
        }
    }
    best.map(|b| b.1)
}

/// The enabled region families that apply to a goal (side-dependent ones need a side, exit
/// families a current region).
fn region_families(v: &FrameView<'_>, current: Option<&RegionInfo>, goal: [f64; 3]) -> Vec<Family> {
    let side = v.side_of(goal);
    let families = &v.ctx.cfg.families;
    [
        (Family::EnterRegion, true),
        (Family::TurnIntoRegion, side.is_some()),
        (Family::ExitEnterRegion, current.is_some()),
        (Family::TurnExitEnterRegion, side.is_some() && current.is_some()),
        (Family::ImplicitTurn, side.is_some()),
    ]
    .into_iter()
    .filter(|&(f, ok)| ok && families.enabled(f))
    .map(|(f, _)| f)
    .collect()
}

fn region_candidate(v: &FrameView<'_>, r: &RegionInfo, current: Option<&RegionInfo>, goal: [f64; 3], family: Family) -> Candidate {
    let side = v.side_of(goal);
    let name = region_display_name(&r.category);
    let cur_name = current.map(|c| region_display_name(&c.category));
    let text = fill(v.phrase(family, &r.id.to_string()), None, Some(&name), cur_name.as_deref(), side);
    let side = if matches!(family, Family::TurnIntoRegion | Family::TurnExitEnterRegion | Family::ImplicitTurn) { side } else { None };
    Candidate { family, text, side, object: None, region: Some((r.id, r.category.clone())), target_name: Some(name), goal }
}

// ---------------------------------------------------------------------------------------------
// objects

fn object_candidates(v: &FrameView<'_>, counts: &[u32], scale: f64, rejects: &mut Vec<RejectRow>) -> Tiered {
    let cfg = &v.ctx.cfg;
    let (obj_px, cat_px) = (f64::from(cfg.object_min_pixels) * scale, f64::from(cfg.category_min_pixels) * scale);
    let mut per_category: BTreeMap<&str, u64> = BTreeMap::new();
    let mut best: BTreeMap<&str, (u32, &ObjectInfo)> = BTreeMap::new();
    let a = v.pose.position;
    for o in &v.scene.objects {
        let c = counts[o.id as usize];
        if c == 0 || !cfg.allow_list.iter().any(|x| x == &o.category) {
            continue;
        }
        *per_category.entry(&o.category).or_default() += u64::from(c);
        let dist = (o.center[0] - a[0]).hypot(o.center[2] - a[2]);
        let in_range = dist >= cfg.object_min_distance_m && dist <= cfg.object_max_distance_m;
        if f64::from(c) >= obj_px && in_range && best.get(o.category.as_str()).is_none_or(|b| c > b.0) {
            best.insert(&o.category, (c, o));
        }
    }
    let mut out = Tiered::default();
    for (cat, (_, o)) in best {
        if (per_category[cat] as f64) < cat_px {
            continue;
        }
        let mut families: Vec<Family> =
            [Family::TowardObject, Family::PassObject].into_iter().filter(|&f| cfg.families.enabled(f)).collect();
        v.rng(&format!("object_family:{}", o.id)).shuffle(&mut families);
        let mut first = true;
        for family in families {
            let goal = match family {
                Family::PassObject => pass_goal(v, o),
                _ => toward_goal(v, o),
            };
            let Some(goal) = goal else {
                let m = format!(
                    "{} object {} ({}) has no navigable goal within {} m",
                    family.as_str(),
                    o.id,
                    o.category,
                    cfg.object_goal_max_offset_m
                );
                rejects.push(v.reject(m));
                continue;
            };
            let name = object_display_name(&o.category);
            let text = fill(v.phrase(family, &o.id.to_string()), Some(&name), None, None, None);
            let c = Candidate {
                family,
                text,
                side: None,
                object: Some((o.id, o.category.clone())),
                region: None,
                target_name: Some(name),
                goal,
            };
            if std::mem::take(&mut first) {
                out.primary.push(c);
            } else {
                out.extra.push(c);
            }
        }
    }
    out
}

/// Walks from `start` toward the agent in steps, at most `max_m`, returning the first navigable
/// point.
fn walk_to_navigable(v: &FrameView<'_>, start: [f64; 2], max_m: f64) -> Option<[f64; 3]> {
    let a = v.pose.position;
    let (dx, dz) = (a[0] - start[0], a[2] - start[1]);
    let len = dx.hypot(dz);
    if len == 0.0 {
        return v.navigable(start[0], start[1]).map(|h| [start[0], h, start[1]]);
    }
    let step = v.ctx.cfg.object_goal_step_m;
    let n = (max_m.min(len) / step).floor() as usize;
    (0..=n).find_map(|k| {
        let t = k as f64 * step / len;
        let (x, z) = (start[0] + t * dx, start[1] + t * dz);
        v.navigable(x, z).map(|h| [x, h, z])
    })
}

fn toward_goal(v: &FrameView<'_>, o: &ObjectInfo) -> Option<[f64; 3]> {
    walk_to_navigable(v, [o.center[0], o.center[2]], v.ctx.cfg.object_goal_max_offset_m)
}

/// A point beside the object and `pass_beyond_m` past its centre's depth (seen from the agent),
/// on whichever side (tried in random order) is navigable, walked back toward the agent to the
/// first navigable point. Beside rather than behind, so the goal is usually in view.
fn pass_goal(v: &FrameView<'_>, o: &ObjectInfo) -> Option<[f64; 3]> {
    let a = v.pose.position;
    let (dx, dz) = (o.center[0] - a[0], o.center[2] - a[2]);
    let len = dx.hypot(dz);
    if len == 0.0 {
        return None;
    }
    let (ux, uz) = (dx / len, dz / len);
    let (nx, nz) = (-uz, ux);
    let along = 0.5 * (ux.abs() * o.size[0] + uz.abs() * o.size[2]);
    let across = 0.5 * (nx.abs() * o.size[0] + nz.abs() * o.size[2]);
    let ahead = v.ctx.cfg.pass_beyond_m.min(along + 0.5);
    let side_offset = across + 0.5;
    let mut sides = [1.0, -1.0];
    v.rng(&format!("pass_side:{}", o.id)).shuffle(&mut sides);
    sides.iter().find_map(|s| {
        let p = [o.center[0] + ux * ahead + s * nx * side_offset, o.center[2] + uz * ahead + s * nz * side_offset];
        walk_to_navigable(v, p, v.ctx.cfg.object_goal_max_offset_m)
    })
}

// ---------------------------------------------------------------------------------------------
// forward and terminal

fn forward_candidate(v: &FrameView<'_>) -> Option<Candidate> {
    if !v.ctx.cfg.families.forward {
        return None;
    }
    const STEP: f64 = 0.1;
    let f = v.pose.forward_xz();
    let a = v.pose.position;
    let n = (v.ctx.cfg.forward_distance_m / STEP).floor() as usize;
    let mut goal = None;
    for k in 1..=n {
        let (x, z) = (a[0] + f[0] * STEP * k as f64, a[2] + f[1] * STEP * k as f64);
        match v.navigable(x, z) {
            Some(h) => goal = Some([x, h, z]),
            None => break,
        }
    }
    let goal = goal?;
    if (goal[0] - a[0]).hypot(goal[2] - a[2]) < 0.5 {
        return None;
    }
    let text = v.phrase(Family::Forward, "forward").to_string();
    Some(Candidate { family: Family::Forward, text, side: None, object: None, region: None, target_name: None, goal })
}

/// With probability `terminal_probability` (never when the anchor is the last sub-instruction),
/// a "stop here" candidate at a random primary rank.
fn insert_terminal(v: &FrameView<'_>, pool: &mut Vec<Candidate>) {
    let cfg = &v.ctx.cfg;
    if !cfg.families.terminal || v.frame.sub_is_last || cfg.k_slots < 2 {
        return;
    }
    let mut rng = v.rng("terminal");
    if rng.next_f64() >= cfg.terminal_probability {
        return;
    }
    let at = rng.below(cfg.k_slots - 1).min(pool.len());
    let text = v.phrase(Family::Terminal, "terminal").to_string();
    let goal = v.pose.position;
    pool.insert(at, Candidate { family: Family::Terminal, text, side: None, object: None, region: None, target_name: None, goal });
}
