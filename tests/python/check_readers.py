"""Reads every table of a cofls dataset with pyarrow, DuckDB and polars and checks the documented
columns, types, raster geometry, that every raster column reads as numeric arrays of its
documented shape in all three (no decoding by hand), and the shapes of a trainer's joined sample.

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


# Raster columns: (table, column, numpy dtype, shape given the raster's rows and cols).
RASTERS = [
    ("bev", "mask", "uint8", lambda r, c: (r, c)),
    ("bev", "d_free", "float32", lambda r, c: (r, c)),
    ("bev", "d_obs", "float32", lambda r, c: (r, c)),
    ("geodesic", "d_w", "float32", lambda r, c: (r, c)),
    ("geodesic", "d_m", "float32", lambda r, c: (r, c)),
    ("geodesic", "pred", "uint8", lambda r, c: (r, c)),
    ("fields", "field", "float16", lambda r, c: (r, c, 2)),
    ("targets", "trajectory", "float32", lambda r, c: (101, 2)),
]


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
        if md.get("cofls.schema_version") != "2":
            fail(f"pyarrow: {table} has no schema version in its metadata")
        if table in ("bev", "geodesic", "fields"):
            geo = json.loads(md["cofls.raster"])
            if (geo["rows"], geo["cols"]) != (raster["rows"], raster["cols"]):
                fail(f"pyarrow: {table} raster metadata {geo} differs from the manifest")
    for table, col, dtype, shape_of in RASTERS:
        shape = shape_of(raster["rows"], raster["cols"])
        t = pq.read_table(files_of(out, table)[0], columns=[col])
        ctype = t.schema.field(col).type
        if not isinstance(ctype, pa.FixedShapeTensorType) or tuple(ctype.shape) != shape:
            fail(f"pyarrow: {table}.{col} is {ctype}, expected arrow.fixed_shape_tensor of shape {shape}")
        arr = t.column(col).combine_chunks().to_numpy_ndarray()
        if arr.shape != (t.num_rows, *shape) or arr.dtype != np.dtype(dtype):
            fail(f"pyarrow: {table}.{col} reads as {arr.dtype} {arr.shape}, expected {dtype} {(t.num_rows, *shape)}")
        if col == "field" and not np.isfinite(arr).all():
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
        SELECT t.episode_id, t.frame_idx, t.slot, s.instruction, s.family, t.action, len(f.field) AS n_field,
               len(t.trajectory) AS n_traj
        FROM read_parquet({files_of(out, 'targets')!r}) t
        JOIN read_parquet({files_of(out, 'fields')!r}) f USING (episode_id, frame_idx, slot, candidate)
        JOIN read_parquet({files_of(out, 'slots')!r}) s USING (episode_id, frame_idx, candidate)
        JOIN read_parquet({files_of(out, 'frames')!r}) fr USING (episode_id, frame_idx)
        LIMIT 50""").fetchall()
    cells = manifest["raster"]["rows"] * manifest["raster"]["cols"]
    if not sample or any(r[6] != 2 * cells or r[7] != 202 for r in sample):
        fail("duckdb: joined sample has wrong shapes")
    for table, col, _, shape_of in RASTERS:
        n = int(np.prod(shape_of(manifest["raster"]["rows"], manifest["raster"]["cols"])))
        lens, total = con.sql(f"SELECT min(len({col})), sum(list_sum({col})::DOUBLE) FROM read_parquet({files_of(out, table)[:1]!r})").fetchall()[0]
        if lens != n or total is None:
            fail(f"duckdb: {table}.{col} lists have {lens} numeric values, expected {n}")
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
    field = joined["field"].to_numpy()[0].reshape(rows, cols, 2)
    traj = joined["trajectory"].to_numpy()[0].reshape(101, 2)
    if field.shape != (rows, cols, 2) or not np.all(traj[0] == 0):
        fail("polars: sample shapes or trajectory origin wrong")
    for table, col, dtype, shape_of in RASTERS:
        shape = shape_of(rows, cols)
        s = pl.read_parquet(files_of(out, table)[0], columns=[col])[col]
        values = s.to_numpy()
        if values.shape[0] != len(s) or int(np.prod(values.shape[1:])) != int(np.prod(shape)) or values.dtype.kind not in "uif":
            fail(f"polars: {table}.{col} reads as {s.dtype} {values.shape}, expected numeric arrays of shape {shape}")
    g = pl.read_parquet(files_of(out, "geodesic")[0])
    d_w = g["d_w"].to_numpy()[0].reshape(rows, cols)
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
