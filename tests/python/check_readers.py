"""Reads every table of a cofls dataset with pyarrow, DuckDB and polars and checks the documented
columns, types, raster geometry and the shapes of a trainer's joined sample.

Usage: python check_readers.py OUT_DIR
"""
import json
import sys
from pathlib import Path

import duckdb
import numpy as np
import polars as pl
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq

COLUMNS = {
    "episodes": ["episode_id", "split", "scene", "trajectory_id", "instruction_text", "instruction_id", "language",
                 "num_frames", "num_frames_rejected", "sub_texts", "sub_goals", "start_position", "start_yaw_rad",
                 "goal_position", "geodesic_distance_m", "reference_path", "reference_path_length_m", "max_slide_m"],
    "frames": ["episode_id", "frame_idx", "split", "scene", "position", "rotation", "yaw_rad", "action", "sub_idx",
               "sub_count", "sub_text", "sub_is_last", "subgoal", "subpath", "progress_m", "path_offset_m",
               "rgb_png", "depth_png", "semantic_png"],
    "rejects": ["stage", "split", "episode_id", "frame_idx", "candidate", "reason", "message", "file"],
    "slots": ["episode_id", "frame_idx", "candidate", "family", "instruction", "side", "object_id", "object_category",
              "region_id", "region_category", "target_name", "goal_world", "goal_ego", "stop_snap", "is_backup",
              "subpath_ego"],
    "bev": ["episode_id", "frame_idx", "agent_row", "agent_col", "n_free", "n_vis", "n_eff", "mask", "d_free", "d_obs"],
    "geodesic": ["episode_id", "frame_idx", "slot", "candidate", "family", "agent_row", "agent_col", "goal_row",
                 "goal_col", "stop_snapped", "reachable_cells", "agent_d_w", "agent_d_m", "w_g", "w_obs", "b_obs",
                 "d_w", "d_m", "pred"],
    "fields": ["episode_id", "frame_idx", "slot", "candidate", "field"],
    "targets": ["episode_id", "frame_idx", "slot", "candidate", "family", "instruction", "trajectory", "path_length_m",
                "action", "training_eligible", "lookahead_theta_rad"],
}


def fail(msg):
    print(f"FAIL: {msg}")
    sys.exit(1)


def files_of(out, table):
    return sorted(str(p) for p in (out / "data" / table).rglob("*.parquet"))


def check_pyarrow(out, manifest):
    raster = manifest["raster"]
    cells = raster["rows"] * raster["cols"]
    for table, cols in COLUMNS.items():
        dataset = ds.dataset(files_of(out, table), format="parquet")
        t = dataset.to_table()
        missing = [c for c in cols if c not in t.column_names]
        if missing:
            fail(f"pyarrow: {table} lacks {missing}")
        md = {k.decode(): v.decode() for k, v in (dataset.schema.metadata or {}).items()}
        if md.get("cofls.schema_version") != "1":
            fail(f"pyarrow: {table} has no schema version in its metadata")
        if table in ("bev", "geodesic", "fields"):
            geo = json.loads(md["cofls.raster"])
            if (geo["rows"], geo["cols"]) != (raster["rows"], raster["cols"]):
                fail(f"pyarrow: {table} raster metadata {geo} differs from the manifest")
    fields = pq.read_table(files_of(out, "fields")[0])
    ftype = fields.schema.field("field").type
    if not pa.types.is_fixed_size_binary(ftype) or ftype.byte_width != 2 * 2 * cells:
        fail(f"pyarrow: fields.field is {ftype}, expected fixed_size_binary[{4 * cells}] (f16 blobs)")
    v = np.frombuffer(fields.column("field")[0].as_py(), dtype="<f2").reshape(raster["rows"], raster["cols"], 2)
    if not np.isfinite(v).all():
        fail("pyarrow: a stored field has non-finite values")
    print(f"pyarrow: {len(COLUMNS)} tables, columns and raster metadata ok")


def check_duckdb(out, manifest):
    con = duckdb.connect()
    counts = manifest["counts"]
    for table, key in [("frames", "frames"), ("geodesic", "slots"), ("fields", "fields"), ("targets", "targets")]:
        n = con.sql(f"SELECT count(*) FROM read_parquet({files_of(out, table)!r})").fetchall()[0][0]
        if n != counts[key]:
            fail(f"duckdb: {table} has {n} rows, manifest counts {counts[key]}")
    by_reason = dict(con.sql(f"SELECT reason, count(*) FROM read_parquet({files_of(out, 'rejects')!r}) GROUP BY reason").fetchall())
    if by_reason != counts.get("rejects", {}):
        fail(f"duckdb: rejects by reason {by_reason} differ from the manifest {counts.get('rejects')}")
    sample = con.sql(f"""
        SELECT t.episode_id, t.frame_idx, t.slot, s.instruction, s.family, t.action, octet_length(f.field) AS n_field,
               len(t.trajectory) AS n_traj
        FROM read_parquet({files_of(out, 'targets')!r}) t
        JOIN read_parquet({files_of(out, 'fields')!r}) f USING (episode_id, frame_idx, slot, candidate)
        JOIN read_parquet({files_of(out, 'slots')!r}) s USING (episode_id, frame_idx, candidate)
        JOIN read_parquet({files_of(out, 'frames')!r}) fr USING (episode_id, frame_idx)
        LIMIT 50""").fetchall()
    cells = manifest["raster"]["rows"] * manifest["raster"]["cols"]
    if not sample or any(r[6] != 4 * cells or r[7] != 202 for r in sample):
        fail("duckdb: joined sample has wrong shapes")
    print(f"duckdb: row counts match the manifest; joined sample of {len(sample)} ok")


def check_polars(out, manifest):
    rows, cols = manifest["raster"]["rows"], manifest["raster"]["cols"]
    for table in COLUMNS:
        df = pl.scan_parquet(files_of(out, table)).collect()
        if df.height == 0 and table not in ("rejects",):
            fail(f"polars: {table} is empty")
    t = pl.read_parquet(files_of(out, "targets")[0])
    f = pl.read_parquet(files_of(out, "fields")[0])
    s = pl.read_parquet(files_of(out, "slots")[0])
    joined = t.join(f, on=["episode_id", "frame_idx", "slot", "candidate"]).join(s, on=["episode_id", "frame_idx", "candidate"])
    if joined.height != t.height:
        fail(f"polars: the trainer join lost rows ({joined.height} of {t.height})")
    field = np.frombuffer(joined["field"][0], dtype="<f2").reshape(rows, cols, 2)
    traj = np.asarray(joined["trajectory"][0].to_list(), dtype=np.float32).reshape(101, 2)
    if field.shape != (rows, cols, 2) or not np.all(traj[0] == 0):
        fail("polars: sample shapes or trajectory origin wrong")
    g = pl.read_parquet(files_of(out, "geodesic")[0])
    d_w = np.frombuffer(g["d_w"][0], dtype="<f4").reshape(rows, cols)
    if not np.isfinite(d_w).any():
        fail("polars: geodesic d_w has no finite value")
    print(f"polars: every table reads; trainer join keeps {joined.height} rows; field {field.shape}, trajectory {traj.shape}")


def main():
    out = Path(sys.argv[1])
    manifest = json.loads((out / "manifest.json").read_text())
    check_pyarrow(out, manifest)
    check_duckdb(out, manifest)
    check_polars(out, manifest)
    print("readers ok")


if __name__ == "__main__":
    main()
