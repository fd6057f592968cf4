"""Replay VLN-CE episodes in Habitat and write a cofls replay bundle (SPEC section 3).

    python tools/habitat/export_bundle.py --episodes DIR --split train --scenes MP3D_DIR \
        --fine-grained FGR2R_train.json --out BUNDLE [--limit N]

Needs habitat-sim (0.2.x/0.3.x) with the Matterport3D scenes and their semantic annotations,
numpy and pyarrow. IT CANNOT RUN IN THIS REPOSITORY'S CI (no habitat-sim, no MP3D scenes there),
so it is untested here; `cofls synth` writes the same layout and is what the tests use.

For every episode of <split>.json.gz it replays the official actions of <split>_gt.json.gz from
the start pose, records one frame before every action (pose, RGB, depth in mm, semantic ids) and
writes replay/<split>/<episode_id>.parquet; per scene it writes the navmesh triangle soup
(PathFinder.build_navmesh_vertices / build_navmesh_vertex_indices) and semantic.json (objects with
their mpcat40 category, region and AABB; regions with their category and AABB). The episode, GT
and fine-grained files are copied unchanged.
"""
import argparse
import gzip
import io
import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

HFOV_DEG, SIZE, CAMERA_HEIGHT_M = 90.0, 224, 1.25
FORWARD_M, TURN_DEG = 0.25, 15.0
DEPTH_MIN_M, DEPTH_MAX_M = 0.0, 10.0
ACTIONS = {1: "move_forward", 2: "turn_left", 3: "turn_right"}


def make_sim(scene_path):
    import habitat_sim

    sim_cfg = habitat_sim.SimulatorConfiguration()
    sim_cfg.scene_id = str(scene_path)
    sensors = []
    for uuid, kind in [("rgb", habitat_sim.SensorType.COLOR), ("depth", habitat_sim.SensorType.DEPTH),
                       ("semantic", habitat_sim.SensorType.SEMANTIC)]:
        spec = habitat_sim.CameraSensorSpec()
        spec.uuid, spec.sensor_type = uuid, kind
        spec.resolution = [SIZE, SIZE]
        spec.position = [0.0, CAMERA_HEIGHT_M, 0.0]
        spec.hfov = HFOV_DEG
        sensors.append(spec)
    agent = habitat_sim.agent.AgentConfiguration()
    agent.sensor_specifications = sensors
    agent.action_space = {
        "move_forward": habitat_sim.agent.ActionSpec("move_forward", habitat_sim.agent.ActuationSpec(amount=FORWARD_M)),
        "turn_left": habitat_sim.agent.ActionSpec("turn_left", habitat_sim.agent.ActuationSpec(amount=TURN_DEG)),
        "turn_right": habitat_sim.agent.ActionSpec("turn_right", habitat_sim.agent.ActuationSpec(amount=TURN_DEG)),
    }
    return habitat_sim.Simulator(habitat_sim.Configuration(sim_cfg, [agent]))


def png(array, bits16):
    from PIL import Image

    buf = io.BytesIO()
    img = Image.fromarray(array.astype(np.uint16), mode="I;16") if bits16 else Image.fromarray(array[..., :3].astype(np.uint8))
    img.save(buf, format="PNG")
    return buf.getvalue()


def write_scene(sim, out_dir):
    out_dir.mkdir(parents=True, exist_ok=True)
    verts = sim.pathfinder.build_navmesh_vertices()
    idx = sim.pathfinder.build_navmesh_vertex_indices()
    with open(out_dir / "navmesh.obj", "w") as f:
        f.write("# cofls navmesh exported from habitat-sim PathFinder (triangle soup)\n")
        for v in verts:
            f.write(f"v {v[0]} {v[1]} {v[2]}\n")
        for k in range(0, len(idx), 3):
            f.write(f"f {idx[k] + 1} {idx[k + 1] + 1} {idx[k + 2] + 1}\n")
    scene = sim.semantic_scene
    regions, objects = [], []
    region_ids = {}
    for k, r in enumerate(scene.regions):
        region_ids[r.id] = k + 1
        regions.append({"id": k + 1, "category": r.category.name(),
                        "aabb": {"center": list(map(float, r.aabb.center)), "size": list(map(float, r.aabb.sizes))}})
    for o in scene.objects:
        if o is None or o.semantic_id <= 0 or o.semantic_id > 65535:
            continue
        try:
            category = o.category.name("mpcat40")
        except TypeError:
            category = o.category.name()
        objects.append({"id": int(o.semantic_id), "category": category,
                        "region": region_ids.get(o.region.id) if o.region is not None else None,
                        "aabb": {"center": list(map(float, o.aabb.center)), "size": list(map(float, o.aabb.sizes))}})
    (out_dir / "semantic.json").write_text(json.dumps({"objects": objects, "regions": regions}))


def replay_episode(sim, episode, actions):
    import habitat_sim

    agent = sim.get_agent(0)
    state = habitat_sim.AgentState()
    state.position = np.array(episode["start_position"], dtype=np.float32)
    x, y, z, w = episode["start_rotation"]
    state.rotation = np.quaternion(w, x, y, z)
    agent.set_state(state)
    rows = {k: [] for k in ["frame_idx", "position", "rotation", "action", "rgb", "depth", "semantic"]}
    for t, a in enumerate(actions):
        obs = sim.get_sensor_observations()
        s = agent.get_state()
        q = s.rotation
        rows["frame_idx"].append(t)
        rows["position"].append([float(v) for v in s.position])
        rows["rotation"].append([float(q.x), float(q.y), float(q.z), float(q.w)])
        rows["action"].append(int(a))
        rows["rgb"].append(png(obs["rgb"], False))
        rows["depth"].append(png(np.clip(obs["depth"] * 1000.0, 0, 65535), True))
        rows["semantic"].append(png(np.clip(obs["semantic"], 0, 65535), True))
        if a != 0:
            sim.step(ACTIONS[a])
    return pa.table({
        "frame_idx": pa.array(rows["frame_idx"], pa.uint32()),
        "position": pa.array(rows["position"], pa.list_(pa.float32(), 3)),
        "rotation": pa.array(rows["rotation"], pa.list_(pa.float32(), 4)),
        "action": pa.array(rows["action"], pa.uint8()),
        "rgb": pa.array(rows["rgb"], pa.binary()),
        "depth": pa.array(rows["depth"], pa.binary()),
        "semantic": pa.array(rows["semantic"], pa.binary()),
    })


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", required=True, type=Path)
    ap.add_argument("--split", required=True)
    ap.add_argument("--scenes", required=True, type=Path, help="directory holding mp3d/<scan>/<scan>.glb")
    ap.add_argument("--fine-grained", required=True, type=Path)
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--limit", type=int)
    args = ap.parse_args()
    out = args.out
    (out / "episodes").mkdir(parents=True, exist_ok=True)
    (out / "subinstructions").mkdir(exist_ok=True)
    for name in [f"{args.split}.json.gz", f"{args.split}_gt.json.gz"]:
        shutil.copyfile(args.episodes / name, out / "episodes" / name)
    shutil.copyfile(args.fine_grained, out / "subinstructions" / f"FGR2R_{args.split}.json")
    episodes = json.load(gzip.open(args.episodes / f"{args.split}.json.gz"))["episodes"][: args.limit]
    gt = json.load(gzip.open(args.episodes / f"{args.split}_gt.json.gz"))
    meta = {"format": "cofls-replay-bundle/1", "source": "habitat", "dataset": "r2r",
            "sensor": {"hfov_deg": HFOV_DEG, "rgb": [SIZE, SIZE], "depth": [SIZE, SIZE], "camera_height_m": CAMERA_HEIGHT_M,
                       "depth_min_m": DEPTH_MIN_M, "depth_max_m": DEPTH_MAX_M},
            "agent": {"radius_m": 0.18, "height_m": 1.5}, "actions": {"forward_step_m": FORWARD_M, "turn_deg": TURN_DEG}}
    (out / "bundle.json").write_text(json.dumps(meta, indent=2))
    by_scene = {}
    for e in episodes:
        by_scene.setdefault(e["scene_id"], []).append(e)
    for scene_id, eps in sorted(by_scene.items()):
        scan = Path(scene_id).stem
        sim = make_sim(args.scenes / scene_id)
        try:
            write_scene(sim, out / "scenes" / scan)
            for e in eps:
                table = replay_episode(sim, e, gt[str(e["episode_id"])]["actions"])
                path = out / "replay" / args.split / f"{e['episode_id']}.parquet"
                path.parent.mkdir(parents=True, exist_ok=True)
                pq.write_table(table, path, compression="zstd")
        finally:
            sim.close()


if __name__ == "__main__":
    main()
