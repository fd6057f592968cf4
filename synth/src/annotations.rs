//! The annotation files of a synthetic bundle, in the released formats: the VLN-CE episode
//! file (with R2R's `instruction_vocab`), the GT file, and FG-R2R (R2R) or Landmark-RxR (RxR)
//! sub-instructions.
//!
//! Ids: episode n (1-based, bundle order) has `episode_id` n (an int for R2R, a string for
//! RxR), `trajectory_id` = FG-R2R `path_id` = 10000 + n and, for RxR, `instruction_id` =
//! 50000 + n, so that joins by the wrong key fail visibly.

use cofls_bundle::meta::Dataset;
use cofls_bundle::BundleLayout;
use serde_json::{json, Value};

use crate::error::SynthError;
use crate::language::{self, Instruction};
use crate::output;
use crate::pose::quat_from_yaw;
use crate::prepared::PreparedScene;
use crate::scene::Scene;
use crate::synthetic::Planned;
use crate::SynthOptions;

/// VLN-CE success radius written into every goal.
const GOAL_RADIUS_M: f64 = 3.0;
/// R2R-CE pads instruction token lists to this length.
const TOKEN_LEN: usize = 200;

/// The `scene_id` of a synthetic scene; its file stem is the scene directory name.
pub(crate) fn scene_id(name: &str) -> String {
    format!("synth/{name}/{name}.glb")
}

/// An episode's id in the JSON: an int for R2R, a string for RxR (as in the real datasets).
fn json_id(dataset: Dataset, n: usize) -> Value {
    match dataset {
        Dataset::R2r => json!(n),
        Dataset::Rxr => json!(n.to_string()),
    }
}

fn trajectory_id(n: usize) -> usize {
    10_000 + n
}

fn instruction_id(n: usize) -> usize {
    50_000 + n
}

fn episode_json(p: &Planned, n: usize, scene: &Scene, dataset: Dataset, vocab: &[String]) -> Value {
    let start = p.follow.locations[0];
    let text = p.instructions[p.own].text();
    let instruction = match dataset {
        Dataset::R2r => {
            json!({"instruction_text": text, "instruction_tokens": language::token_ids(&text, vocab, TOKEN_LEN)})
        }
        Dataset::Rxr => {
            json!({"instruction_id": instruction_id(n), "instruction_text": text, "language": "en-US", "annotator_id": 0})
        }
    };
    json!({
        "episode_id": json_id(dataset, n),
        "trajectory_id": trajectory_id(n),
        "scene_id": scene_id(&scene.name),
        "start_position": start,
        "start_rotation": quat_from_yaw(p.start_yaw_rad),
        "info": {"geodesic_distance": p.geodesic_m},
        "goals": [{"position": p.goal, "radius": GOAL_RADIUS_M}],
        "instruction": instruction,
        "reference_path": p.reference,
    })
}

fn vocab_json(vocab: &[String]) -> Value {
    let index: serde_json::Map<String, Value> = vocab.iter().enumerate().map(|(i, w)| (w.clone(), json!(i))).collect();
    json!({
        "word_list": vocab,
        "word2idx_dict": index,
        "itos": vocab,
        "stoi": index,
        "num_vocab": vocab.len(),
        "UNK_INDEX": 1,
        "PAD_INDEX": 0,
    })
}

fn gt_json(p: &Planned) -> Value {
    let forward_steps = p.follow.locations.len() - 1;
    json!({
        "actions": p.follow.actions,
        "locations": p.follow.locations,
        "forward_steps": forward_steps,
    })
}

/// R2R's heading: clockwise from the scan's +Y seen from above, i.e. the negated Habitat yaw,
/// in [0, 2pi) rounded like the released files.
fn r2r_heading(yaw_rad: f64) -> f64 {
    ((-yaw_rad).rem_euclid(std::f64::consts::TAU) * 1000.0).round() / 1000.0
}

fn fgr2r_json(p: &Planned, n: usize, scene: &Scene) -> Value {
    let tokens: Vec<Vec<Vec<String>>> = p.instructions.iter().map(|i| i.subs.iter().map(|s| s.tokens.clone()).collect()).collect();
    let chunks: Vec<Vec<[usize; 2]>> = p.instructions.iter().map(|i| i.subs.iter().map(|s| [s.start + 1, s.end + 1]).collect()).collect();
    json!({
        "distance": (p.geodesic_m * 100.0).round() / 100.0,
        "scan": scene.name,
        "path_id": trajectory_id(n),
        "path": p.viewpoints,
        "heading": r2r_heading(p.start_yaw_rad),
        "instructions": p.instructions.iter().map(Instruction::text).collect::<Vec<_>>(),
        "new_instructions": language::py_repr_nested(&tokens),
        "chunk_view": chunks,
    })
}

fn landmark_json(p: &Planned, n: usize, scene: &Scene) -> Value {
    let own = &p.instructions[p.own];
    json!({
        "instruction_id": instruction_id(n),
        "path_id": trajectory_id(n),
        "scan": scene.name,
        "path": p.viewpoints,
        "heading": r2r_heading(p.start_yaw_rad),
        "instruction": own.text().trim_end(),
        "sub_instructions": own.subs.iter().map(|s| s.sentence()).collect::<Vec<_>>(),
        "sub_paths": own.subs.iter().map(|s| p.viewpoints[s.start..=s.end].to_vec()).collect::<Vec<_>>(),
    })
}

/// Writes the VLN-CE episode and GT files and the sub-instruction file.
pub(crate) fn write_annotations(
    layout: &BundleLayout,
    opts: &SynthOptions,
    planned: &[(usize, Planned)],
    ctxs: &[PreparedScene],
) -> Result<(), SynthError> {
    let vocab = language::vocabulary();
    let episodes: Vec<Value> = planned.iter().map(|(n, p)| episode_json(p, *n, &ctxs[p.scene].scene, opts.dataset, &vocab)).collect();
    let root = match opts.dataset {
        Dataset::R2r => json!({"episodes": episodes, "instruction_vocab": vocab_json(&vocab)}),
        Dataset::Rxr => json!({"episodes": episodes}),
    };
    output::write_json_gz(&layout.episodes(&opts.split), &root)?;
    let gt: serde_json::Map<String, Value> = planned.iter().map(|(n, p)| (n.to_string(), gt_json(p))).collect();
    output::write_json_gz(&layout.gt(&opts.split), &Value::Object(gt))?;
    let sub: Vec<Value> = planned
        .iter()
        .map(|(n, p)| match opts.dataset {
            Dataset::R2r => fgr2r_json(p, *n, &ctxs[p.scene].scene),
            Dataset::Rxr => landmark_json(p, *n, &ctxs[p.scene].scene),
        })
        .collect();
    output::write_json(&layout.subinstructions(opts.dataset, &opts.split), &sub)
}
