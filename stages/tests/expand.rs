//! Expansion's visibility rules on a hand-made frame whose semantic image has chosen pixel counts
//! (SPEC 5.2): an object needs >= 150 pixels, its category >= 500 and a centre 0.3-8 m away; a
//! region needs >= 1000 pixels of its objects and must not be the agent's own; one candidate per
//! object category.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeSet;

use cofls_bundle::meta::{BundleMeta, Source};
use cofls_bundle::navmesh::NavMesh;
use cofls_bundle::semantic::{Aabb, SceneSemantics, SemanticObject, SemanticRegion};
use cofls_schemas::{Family, FrameRow};
use cofls_stages::camera::Camera;
use cofls_stages::expand::{expand_frame, ExpandConfig, ExpandContext, SceneInfo};
use cofls_stages::navindex::NavIndex;

fn object(id: u32, category: &str, region: u32, center: [f64; 3]) -> SemanticObject {
    SemanticObject { id, category: category.into(), region: Some(region), aabb: Aabb { center, size: [0.5, 1.0, 0.5] } }
}

fn region(id: u32, category: &str, center: [f64; 3], size: [f64; 3]) -> SemanticRegion {
    SemanticRegion { id, category: category.into(), aabb: Aabb { center, size } }
}

/// A flat 40 x 40 m floor; the agent at the origin in a hallway, facing -Z (yaw 0), with a
/// kitchen ahead and a bedroom ahead right.
fn scene() -> SceneInfo {
    let floor = [[-20.0, 0.0, -20.0], [20.0, 0.0, -20.0], [20.0, 0.0, 20.0], [-20.0, 0.0, 20.0]];
    let nav = NavMesh::from_soup(&floor, &[[0, 1, 2], [0, 2, 3]]);
    let sem = SceneSemantics {
        regions: vec![
            region(10, "hallway", [0.0, 1.0, 0.0], [4.0, 3.0, 4.0]),
            region(11, "kitchen", [0.0, 1.0, -8.0], [8.0, 3.0, 10.0]),
            region(12, "bedroom/guest room", [7.0, 1.0, -6.0], [4.0, 3.0, 4.0]),
        ],
        objects: vec![
            object(1, "chair", 11, [0.0, 0.5, -3.0]),
            object(2, "chair", 11, [1.0, 0.5, -4.0]),
            object(3, "table", 11, [0.0, 0.5, -9.0]),
            object(4, "sofa", 11, [-1.0, 0.5, -3.0]),
            object(5, "bed", 12, [6.0, 0.5, -5.0]),
            object(6, "cabinet", 11, [-2.0, 0.5, -2.0]),
            object(7, "tv_monitor", 11, [2.0, 0.5, -2.0]),
            object(8, "plant", 11, [-1.5, 0.5, -3.5]),
            object(9, "plant", 11, [1.5, 0.5, -3.5]),
            object(13, "plant", 11, [-2.5, 0.5, -3.0]),
            object(14, "plant", 11, [2.5, 0.5, -3.0]),
            object(20, "floor", 11, [0.0, 0.0, -8.0]),
            object(21, "floor", 12, [7.0, 0.0, -6.0]),
            object(22, "floor", 10, [0.0, 0.0, 0.0]),
        ],
    };
    SceneInfo::new(&sem, NavIndex::new(&nav, 1.0))
}

/// A 224 x 224 semantic image with exactly these pixel counts per id (the rest id 0).
fn semantic(counts: &[(u16, usize)]) -> Vec<u16> {
    let mut img = Vec::with_capacity(224 * 224);
    for &(id, n) in counts {
        img.extend(std::iter::repeat_n(id, n));
    }
    img.resize(224 * 224, 0);
    img
}

fn frame() -> FrameRow {
    FrameRow {
        episode_id: "e".into(),
        frame_idx: 0,
        split: "val".into(),
        scene: "s".into(),
        position: [0.0; 3],
        rotation: [0.0, 0.0, 0.0, 1.0],
        yaw_rad: 0.0,
        action: 1,
        sub_idx: 0,
        sub_count: 2,
        sub_text: "walk into the kitchen".into(),
        sub_is_last: false,
        subgoal: [0.0, 0.0, -6.0],
        subpath: vec![[0.0, 0.0, 0.0], [0.0, 0.0, -6.0]],
        progress_m: 0.0,
        path_offset_m: 0.0,
        rgb_png: vec![],
        depth_png: vec![],
        semantic_png: vec![],
    }
}

/// The object and region ids the frame's pool is grounded on.
fn targets(bedroom_floor_px: usize) -> (BTreeSet<u32>, BTreeSet<u32>) {
    let ctx = ExpandContext { camera: Camera::depth_camera(&BundleMeta::r2r_default(Source::Synth).sensor), cfg: ExpandConfig::default() };
    let counts = [
        (1, 400), // chair, 3 m: the category's largest
        (2, 300), // chair, 4.1 m: same category, fewer pixels
        (3, 600), // table at 9 m: too far
        (4, 149), // sofa: one pixel short
        (5, 200), // bed: visible, but its category has < 500 pixels
        (6, 500), // cabinet: exactly at both thresholds
        (7, 150), // tv: visible, category < 500
        (8, 150), // plant: exactly the object threshold, and the largest of its category
        (9, 149),
        (13, 149),
        (14, 52), // plants: 500 pixels together
        (20, 400),
        (21, bedroom_floor_px),
        (22, 5000), // the hallway the agent stands in
    ];
    let depth = vec![0u16; 224 * 224];
    let out = expand_frame(&frame(), &semantic(&counts), &depth, &scene(), &ctx);
    assert_eq!(out.slots[0].family, "anchor");
    let (mut objects, mut regions) = (BTreeSet::new(), BTreeSet::new());
    for s in &out.slots[1..] {
        let family = Family::parse(&s.family).unwrap();
        if family.is_object() {
            objects.insert(s.object_id.unwrap());
        } else if family.is_region() {
            regions.insert(s.region_id.unwrap());
        }
    }
    (objects, regions)
}

#[test]
fn visibility_thresholds_and_one_object_per_category() {
    // Bedroom: bed 200 + floor 799 = 999 pixels, one short of a visible region.
    let (objects, regions) = targets(799);
    assert_eq!(objects, BTreeSet::from([1, 6, 8]));
    assert_eq!(regions, BTreeSet::from([11]), "the hallway is the agent's own region");
    // 1000 pixels exactly: the bedroom becomes a candidate.
    let (_, regions) = targets(800);
    assert_eq!(regions, BTreeSet::from([11, 12]));
}
