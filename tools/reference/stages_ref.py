#!/usr/bin/env python3
"""NumPy/SciPy reference implementation of cofls stages 3-6 (bev, geodesic, field, targets).

What it is
    A second, independent implementation of the four per-frame stages of the cofls dataset
    compiler (SPEC sections 5.3-5.6), written the way a researcher would write them with NumPy
    and SciPy: vectorised array code, `scipy.ndimage.distance_transform_edt` for the exact
    EDTs, `scipy.ndimage.label` for the agent's connected component, and
    `scipy.sparse.csgraph.dijkstra` on one sparse 8-connected graph per frame for the shortest
    paths. It serves two purposes (SPEC section 11):
      1. the baseline of the side-by-side performance ratio (frame-slots per second, one core);
      2. a cross-check of the Rust outputs (`--check`): every table of stages 3-6 is recomputed
         and compared with what `cofls build` wrote.

Inputs
    --bundle DIR   the replay bundle the dataset was built from (bundle.json for the sensor,
                   scenes/<scene>/navmesh.obj for the navmeshes).
    --dataset DIR  a finished `cofls build` output: manifest.json (resolved config and raster
                   geometry) and data/<table>/part-NNNNN.parquet. The `frames` table gives poses,
                   official actions and the depth PNGs; the `slots` table (stage 2) gives the
                   candidate pool that stage 4 grounds.
    --json FILE    where the report goes (keys: frames, frame_slots, seconds{bev, geodesic,
                   field, targets}, frame_slots_per_s, per_stage_frame_slots_per_s, res_m,
                   rounds, check); a one-line summary goes to stdout.
    --check        compare with the Rust tables and exit 1 when the agreement is poor.
    --max-frames N only the first N frames (in shard order), for quick runs.
    --rounds R     timed passes per shard (default 3, see below).

What is timed
    Stages 3-6 only, each with time.perf_counter over whole shards (as `cofls bench` times the
    Rust stages shard by shard, in memory, after ingest and expansion). Parquet reading, the
    navmesh OBJ parse and the depth PNG decode (Pillow) happen before a shard's stages are
    timed; the comparison with the Rust tables (--check) happens after, untimed. Like
    `cofls bench`, each shard's stages run --rounds times (default 3) and each stage counts
    with its fastest pass; the outputs of every pass are identical. Each stage
    consumes this implementation's own upstream outputs. Single thread: the BLAS/OpenMP thread
    counts are pinned to 1 before NumPy is imported.

How to run
    /work/main/target/ci-venv/bin/python tools/reference/stages_ref.py \\
        --bundle /tmp/bench/bundle-37ep-scale2 --dataset /tmp/bench/build-res0.1-t1 \\
        --json /tmp/ref/report.json --check [--rounds 3] [--max-frames N]

Numerics (why the check tolerates what it tolerates)
    Everything the Rust computes in f32 is computed here in f32 with the same operation order
    (cost map, edge weights, gradients, stored fields), and everything it computes in f64 in
    f64, so most outputs agree bit for bit. Two differences are inherent: SciPy's Dijkstra sums
    edge weights in f64 where the Rust sums them in f32 (D_w and D_m then differ by a few f32
    ulps, and equal-cost predecessors may be chosen differently), and SciPy's EDT may break ties
    between equidistant nearest sites differently from the Rust's documented rule (smallest
    column, then row; on the bench data it never did). The check counts both separately
    instead of hiding them, and checks the field and targets stages a second time on the Rust's
    own geodesic rows ("isolated"), where they must agree exactly.

    The equal-cost predecessors matter downstream: on open floor (cost 1) an 8-connected
    shortest path is far from unique, the Rust's f32 sums and SciPy's f64 sums break those ties
    by rounding noise, and about half of the slots backtrack a different (equally short) cell
    chain from the agent, so their trajectories differ (by up to ~1.5 m) and about a fifth of
    the bucketed (FORWARD / TURN) actions too. The check therefore requires that both predecessor
    maps are shortest-path trees of both D_w fields, that slots with the same chain get the same
    trajectory and action, and that the targets stage is exact on the Rust's own predecessors;
    the end-to-end agreement of trajectories and actions is reported, not required.
"""

import os

# Single thread, set before NumPy/SciPy load their threading runtimes.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import glob  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402

import numpy as np  # noqa: E402
import pyarrow as pa  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402
from PIL import Image  # noqa: E402
from scipy import ndimage, sparse  # noqa: E402
from scipy.sparse import csgraph  # noqa: E402

F32 = np.float32
SQRT2_F32 = F32(math.sqrt(2.0))  # std::f32::consts::SQRT_2
PRED_NONE = 255
# Predecessor codes (SPEC 5.4, schemas PRED_STEPS): code k means "my predecessor is at
# (r + STEPS[k][0], c + STEPS[k][1])".
STEPS = np.array([(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)], dtype=np.int64)
# (dr + 1) * 3 + (dc + 1) -> code.
CODE_OF_DELTA = np.full(9, PRED_NONE, dtype=np.uint8)
for _k, (_dr, _dc) in enumerate(STEPS):
    CODE_OF_DELTA[(_dr + 1) * 3 + (_dc + 1)] = _k
EIGHT = np.ones((3, 3), dtype=bool)  # 8-connectivity structuring element

ANCHOR, TOWARD_OBJECT, TERMINAL = "anchor", "toward_object", "terminal"
STOP, FORWARD, TURN_LEFT, TURN_RIGHT = 0, 1, 2, 3


# =============================================================================================
# Geometry and configuration (SPEC section 4)


@dataclass
class Raster:
    """The BEV raster (SPEC 4): K = round(x_max / res), H = K + 1 rows (x_fwd = r res), W = 2K + 1
    columns (y_lft = (c - K) res), the agent's foot at the centre of (0, K)."""

    x_max: float
    res: float
    k: int
    rows: int
    cols: int
    hfov: float
    v_norm: float

    @property
    def cells(self):
        return self.rows * self.cols


@dataclass
class Camera:
    """The bundle's depth camera (stages/camera.rs): pinhole, focal (W/2) / tan(hfov/2)."""

    width: int
    height: int
    focal: float
    hfov: float
    depth_min: float


@dataclass
class Config:
    raster: Raster
    camera: Camera
    bev: dict
    geodesic: dict
    field: dict
    targets: dict
    k_slots: int


def load_config(dataset_dir, bundle_dir):
    """Resolved stage parameters from the dataset's manifest, sensor from the bundle."""
    with open(os.path.join(dataset_dir, "manifest.json")) as f:
        manifest = json.load(f)
    with open(os.path.join(bundle_dir, "bundle.json")) as f:
        bundle = json.load(f)
    cfg = manifest["config"]
    r = manifest["raster"]
    raster = Raster(float(r["x_max_m"]), float(r["res_m"]), int(r["k"]), int(r["rows"]), int(r["cols"]),
                    float(r["hfov_rad"]), float(r["v_norm"]))
    # The geometry in the manifest is what the Rust used; recompute it to make sure we agree.
    assert raster.k == round(cfg["bev"]["x_max_m"] / cfg["bev"]["res_m"]) and raster.res == cfg["bev"]["res_m"]
    s = bundle["sensor"]
    hfov = math.radians(s["hfov_deg"])
    w, h = s["depth"]
    camera = Camera(int(w), int(h), 0.5 * w / math.tan(0.5 * hfov), hfov, float(s["depth_min_m"]))
    return Config(raster, camera, cfg["bev"], cfg["geodesic"], cfg["field"], cfg["targets"], int(cfg["expand"]["k_slots"]))


# =============================================================================================
# Loading (untimed)


def raster_values(column, dtype, n_values=None):
    """A raster column (arrow.fixed_shape_tensor over a fixed-size list, one row-major raster per
    row) as an (rows, n) array of dtype; n is checked when given."""
    arr = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
    if isinstance(arr, pa.ExtensionArray):
        arr = arr.storage
    flat = arr.flatten().to_numpy(zero_copy_only=False)
    assert flat.dtype == np.dtype(dtype), (flat.dtype, dtype)
    out = flat.reshape(len(arr), -1)
    assert n_values is None or out.shape[1] == n_values, (out.shape, n_values)
    return out


def read_navmesh(path):
    """Triangles (T, 3, 3) f64 of a navmesh OBJ. Like the Rust reader (bundle/navmesh.rs):
    coordinates parsed as f32, polygons fan-triangulated, vertices welded by bit-identical
    position (so triangles with a repeated vertex, zero-area by construction, are dropped)."""
    verts, faces = [], []
    with open(path) as f:
        for line in f:
            parts = line.split()
            if not parts:
                continue
            if parts[0] == "v":
                verts.append([float(x) for x in parts[1:4]])
            elif parts[0] == "f":
                idx = [int(p.split("/")[0]) for p in parts[1:]]
                idx = [i - 1 if i > 0 else len(verts) + i for i in idx]
                faces.extend([idx[0], idx[j], idx[j + 1]] for j in range(1, len(idx) - 1))
    v = np.array(verts, dtype=np.float32).reshape(-1, 3)
    t = np.array(faces, dtype=np.int64).reshape(-1, 3)
    key = np.where(v == 0, F32(0), v).view(np.uint32)  # -0.0 welds with 0.0
    _, weld = np.unique(key, axis=0, return_inverse=True)
    wt = weld.reshape(-1)[t]
    keep = (wt[:, 0] != wt[:, 1]) & (wt[:, 1] != wt[:, 2]) & (wt[:, 0] != wt[:, 2])
    return v.astype(np.float64)[t[keep]]


def decode_depth(png_bytes, cam):
    """16-bit grayscale PNG (millimetres, 0 = invalid) to a (H, W) uint16 array."""
    img = Image.open(io.BytesIO(png_bytes))
    a = np.asarray(img)
    if a.dtype != np.uint16:
        a = np.array(img, dtype=np.uint16)
    assert a.shape == (cam.height, cam.width), a.shape
    return a


@dataclass
class Frame:
    episode_id: str
    frame_idx: int
    scene: str
    position: np.ndarray  # f64 from f32
    yaw: float  # f64 from f32
    action: int
    depth: np.ndarray = None


@dataclass
class Candidate:
    candidate: int
    family: str
    goal_ego: tuple
    stop_snap: bool
    is_backup: bool
    subpath_ego: np.ndarray  # (n, 2) f64 from f32


def shard_files(dataset_dir):
    return sorted(glob.glob(os.path.join(dataset_dir, "data", "frames", "part-*.parquet")))


def load_shard(dataset_dir, part, cam):
    """The frames (with decoded depth) and candidate pools of one shard."""
    t = pq.read_table(os.path.join(dataset_dir, "data", "frames", part),
                      columns=["episode_id", "frame_idx", "scene", "position", "yaw_rad", "action", "depth_png"])
    pos = np.array(t.column("position").to_pylist(), dtype=np.float32).astype(np.float64)
    yaw = t.column("yaw_rad").to_numpy().astype(np.float32).astype(np.float64)
    frames = []
    for i, (e, fi, sc, act, png) in enumerate(zip(t.column("episode_id").to_pylist(), t.column("frame_idx").to_pylist(),
                                                   t.column("scene").to_pylist(), t.column("action").to_pylist(),
                                                   t.column("depth_png").to_pylist())):
        frames.append(Frame(e, fi, sc, pos[i], float(yaw[i]), act, decode_depth(png, cam)))
    s = pq.read_table(os.path.join(dataset_dir, "data", "slots", part),
                      columns=["episode_id", "frame_idx", "candidate", "family", "goal_ego", "stop_snap", "is_backup", "subpath_ego"])
    pools = {}
    for e, fi, cand, fam, goal, ss, bk, sub in zip(*(s.column(c).to_pylist() for c in s.column_names)):
        sub = np.array(sub, dtype=np.float32).reshape(-1, 2).astype(np.float64)
        goal = tuple(float(x) for x in np.array(goal, dtype=np.float32).astype(np.float64))
        pools.setdefault((e, fi), []).append(Candidate(cand, fam, goal, ss, bk, sub))
    for pool in pools.values():
        pool.sort(key=lambda c: c.candidate)  # the Rust walks the pool in candidate (rank) order
    return frames, pools


# =============================================================================================
# Stage 3: bev (SPEC 5.3)


class BevContext:
    """Per-run constants of the BEV (the Rust BevContext): which cells lie in the sensor sector,
    each cell's range (stored as f32, as the Rust does) and the image column that sees it; the
    per-column range factor; the agent-cell search window. Computed once, untimed. The bearings
    and columns use the C library's atan2/tan through `math` (as the Rust std does) so that a
    cell exactly on a column boundary lands in the same column."""

    def __init__(self, cfg: Config):
        g, cam, b = cfg.raster, cfg.camera, cfg.bev
        self.g, self.cam = g, cam
        r, c = np.meshgrid(np.arange(g.rows), np.arange(g.cols), indexing="ij")
        x = r.astype(np.float64) * g.res
        y = (c.astype(np.float64) - g.k) * g.res
        self.cx, self.cy = x.ravel(), y.ravel()  # cell centres, row-major
        rng = np.hypot(x, y)
        theta = np.vectorize(math.atan2)(y, x)
        theta[rng == 0] = 0.0
        half = 0.5 * cam.hfov
        self.in_sector = ((x >= 0) & (np.abs(theta) <= half + 1e-9) & (rng <= g.x_max + 1e-9)).ravel()
        self.range_f32 = rng.astype(np.float32).astype(np.float64).ravel()
        u = 0.5 * cam.width - cam.focal * np.vectorize(math.tan)(theta)
        self.column = np.clip(np.floor(u), 0, cam.width - 1).astype(np.int64).ravel()
        ray_x = (np.arange(cam.width) + 0.5 - 0.5 * cam.width) / cam.focal
        self.range_factor = np.sqrt(1.0 + ray_x * ray_x)
        h = cam.height
        half_rows = max(int(b["horizon_band_min_rows"]), h // int(b["horizon_band_divisor"]))
        self.band = (max(h // 2 - half_rows, 0), min(h // 2 + half_rows, h))
        self.min_valid_mm = int(max(math.ceil(cam.depth_min * 1000.0), 1.0))
        self.tol = float(b["height_tolerance_m"])
        self.margin = float(b["visibility_margin_m"])
        self.dilation = int(b["visibility_dilation_cells"])
        search = float(b["agent_cell_search_m"])
        reach = int(math.floor(search / g.res + 1e-9))
        reach2 = (search / g.res + 1e-9) ** 2
        wr, wc = np.meshgrid(np.arange(0, min(reach, g.rows - 1) + 1),
                             np.arange(max(g.k - reach, 0), min(g.k + reach, g.cols - 1) + 1), indexing="ij")
        d2 = wr ** 2 + (wc - g.k) ** 2
        inside = d2.astype(np.float64) <= reach2
        # The window's cells in the Rust scan order (row-major), with their squared distance.
        self.search_idx = (wr * g.cols + wc)[inside]
        self.search_d2 = d2[inside]


@dataclass
class BevResult:
    free: np.ndarray  # (H, W) bool
    vis: np.ndarray
    eff: np.ndarray
    d_free: np.ndarray  # (H, W) f32, metres
    d_obs: np.ndarray
    agent: tuple  # (row, col)


def rasterize_free(tris, frame, ctx: BevContext):
    """M_free (SPEC 5.3): cells whose centre lies in a navmesh triangle whose height there is
    within the tolerance of the agent's floor. Vectorised over all (triangle, row) pairs and then
    over the candidate cells of each pair, with the Rust's exact f64 point predicate
    (kernels/raster.rs): closed triangle, each edge line evaluated from its lexicographically
    smaller endpoint, so a centre on an edge shared by two triangles is decided identically in
    both. Triangles need no spatial index here: a scene's few hundred are transformed at once and
    the ones off the raster get empty row ranges."""
    g = ctx.g
    free = np.zeros(g.cells, dtype=bool)
    if len(tris) == 0:
        return free.reshape(g.rows, g.cols)
    px, py, pz = frame.position
    sin, cos = math.sin(frame.yaw), math.cos(frame.yaw)
    # Ego (x_fwd, y_lft) of the vertices (stages/pose.rs), then continuous cell coordinates.
    dx, dz = tris[:, :, 0] - px, tris[:, :, 2] - pz
    e_fwd = dx * -sin + dz * -cos
    e_lft = dx * -cos + dz * sin
    inv_res = 1.0 / g.res
    vr, vc = e_fwd * inv_res, e_lft * inv_res + g.k  # (T, 3)
    h = tris[:, :, 1] - py
    tol = ctx.tol
    keep = ~((h > tol).all(1) | (h < -tol).all(1))
    # Edge functions E_i(p) = dr (p.c - c0) - dc (p.r - r0) from the canonical endpoint.
    edges = []
    orient = []
    for i in range(3):
        j, o = (i + 1) % 3, (i + 2) % 3
        swap = (vr[:, i] > vr[:, j]) | ((vr[:, i] == vr[:, j]) & (vc[:, i] > vc[:, j]))
        r0 = np.where(swap, vr[:, j], vr[:, i])
        c0 = np.where(swap, vc[:, j], vc[:, i])
        dr = np.where(swap, vr[:, i], vr[:, j]) - r0
        dc = np.where(swap, vc[:, i], vc[:, j]) - c0
        trav = np.where(swap, -1.0, 1.0)
        edges.append((r0, c0, dr, dc, trav))
        orient.append(trav * (dr * (vc[:, o] - c0) - dc * (vr[:, o] - r0)))
    orient = np.stack(orient, 1)
    sign = np.where((orient > 0).all(1), 1.0, np.where((orient < 0).all(1), -1.0, 0.0))
    keep &= sign != 0
    # Scanline candidates: per (triangle, row of its bounding box) the columns between the
    # edges' analytic crossings, widened by one column on each side (the crossings are exact to
    # far better than a column), then the exact predicate on those cells only.
    tri_ids = np.flatnonzero(keep)
    r_lo = np.maximum(np.ceil(vr.min(1)), 0)[tri_ids]
    r_hi = np.minimum(np.floor(vr.max(1)), g.rows - 1)[tri_ids]
    c_lo = np.maximum(np.ceil(vc.min(1)), 0)[tri_ids]
    c_hi = np.minimum(np.floor(vc.max(1)), g.cols - 1)[tri_ids]
    n_rows = (r_hi - r_lo + 1).clip(0).astype(np.int64)
    tr = np.repeat(tri_ids, n_rows)
    if len(tr) == 0:
        return free.reshape(g.rows, g.cols)
    row = np.repeat(r_lo, n_rows) + (np.arange(len(tr)) - np.repeat(np.cumsum(n_rows) - n_rows, n_rows))
    lo, hi = np.repeat(c_lo, n_rows), np.repeat(c_hi, n_rows)
    for (r0, c0, dr, dc, trav) in edges:
        d_r, d_c = dr[tr], dc[tr]
        with np.errstate(divide="ignore", invalid="ignore"):
            x = c0[tr] + (row - r0[tr]) * (d_c / d_r)
        rising = (trav[tr] * sign[tr]) * d_r > 0  # inside is c >= x, else c <= x
        ok = (d_r != 0) & np.isfinite(x)
        lo = np.where(ok & rising, np.maximum(lo, np.ceil(x) - 1), lo)
        hi = np.where(ok & ~rising, np.minimum(hi, np.floor(x) + 1), hi)
    count = (hi - lo + 1).clip(0).astype(np.int64)
    total = int(count.sum())
    if total == 0:
        return free.reshape(g.rows, g.cols)
    tri = np.repeat(tr, count)
    r = np.repeat(row, count)
    c = np.repeat(lo, count) + (np.arange(total) - np.repeat(np.cumsum(count) - count, count))
    inside = (r >= vr.min(1)[tri]) & (r <= vr.max(1)[tri]) & (c >= vc.min(1)[tri]) & (c <= vc.max(1)[tri])
    for (r0, c0, dr, dc, trav) in edges:
        value = dr[tri] * (c - c0[tri]) - dc[tri] * (r - r0[tri])
        inside &= (trav[tri] * sign[tri]) * value >= 0.0
    # Triangles not flat within the tolerance: the height plane in cell coordinates per cell
    # (the Rust HeightPlane, same operation order).
    flat = (np.abs(h) <= tol).all(1)
    ur, uc, uh = vr[:, 1] - vr[:, 0], vc[:, 1] - vc[:, 0], h[:, 1] - h[:, 0]
    wr_, wc_, wh = vr[:, 2] - vr[:, 0], vc[:, 2] - vc[:, 0], h[:, 2] - h[:, 0]
    det = ur * wc_ - uc * wr_
    with np.errstate(divide="ignore", invalid="ignore"):
        dh_dr = (uh * wc_ - uc * wh) / det
        dh_dc = (ur * wh - uh * wr_) / det
    sloped = ~flat[tri]
    if sloped.any():
        t = tri[sloped]
        height = h[t, 0] + dh_dr[t] * (r[sloped] - vr[t, 0]) + dh_dc[t] * (c[sloped] - vc[t, 0])
        inside[sloped] &= (det[t] != 0) & (np.abs(height) <= tol)
    free[(r[inside] * g.cols + c[inside]).astype(np.int64)] = True
    return free.reshape(g.rows, g.cols)


def column_free_ranges(depth, ctx: BevContext):
    """SPEC 5.3. Per image column: the minimum valid horizontal range over the horizon band (invalid:
    0 or below the sensor minimum), z_max where the column has none."""
    top, bottom = ctx.band
    band = depth[top:bottom]
    mm = np.where(band >= ctx.min_valid_mm, band, np.uint16(65535)).min(axis=0)
    z = mm.astype(np.float64) * 1e-3
    valid = (mm != 65535) & (mm > 0) & (z >= ctx.cam.depth_min)
    return np.where(valid, z * ctx.range_factor, ctx.g.x_max)


def mark_visible(free_range, ctx: BevContext):
    """M_vis (SPEC 5.3): in-sector cells no farther than their column's free range plus the margin,
    dilated 8-connected (cells outside the raster do not exist)."""
    g = ctx.g
    limits = free_range + ctx.margin
    vis = (ctx.in_sector & (ctx.range_f32 <= limits[ctx.column])).reshape(g.rows, g.cols)
    if ctx.dilation > 0:
        vis = ndimage.binary_dilation(vis, structure=EIGHT, iterations=ctx.dilation)
    return vis


def agent_cell(eff, ctx: BevContext):
    """The agent cell (SPEC 5.3): (0, K) if it is in M_eff, else the nearest M_eff cell within the search radius (ties:
    lowest row, then column); None when there is none."""
    g = ctx.g
    flat = eff.ravel()
    if flat[g.k]:
        return (0, g.k)
    ok = flat[ctx.search_idx]
    if not ok.any():
        return None
    d2 = np.where(ok, ctx.search_d2, np.iinfo(np.int64).max)
    i = int(ctx.search_idx[np.argmin(d2)])
    return (i // g.cols, i % g.cols)


def bev_frame(frame, tris, ctx: BevContext):
    """SPEC 5.3 for one frame: M_free, M_vis, M_eff, D_free, D_obs (metres, f32) and the agent
    cell, or None for a frame rejected for insufficient local BEV support."""
    g = ctx.g
    free = rasterize_free(tris, frame, ctx)
    vis = mark_visible(column_free_ranges(frame.depth, ctx), ctx)
    eff = free & vis
    agent = agent_cell(eff, ctx)
    if agent is None:
        return None
    res = F32(g.res)
    # EDT in cells, as f32 of the f64 square root of the exact squared distance (the Rust's
    # documented rounding), then scaled to metres in f32.
    if eff.all():
        d_free = np.full(eff.shape, np.inf, dtype=np.float32)  # no site: infinite, as the Rust
    else:
        d_free = ndimage.distance_transform_edt(eff).astype(np.float32) * res
    d_obs = ndimage.distance_transform_edt(~eff).astype(np.float32) * res
    return BevResult(free, vis, eff, d_free, d_obs, agent)


def run_bev(frames, navs, ctx):
    """Stage 3 (SPEC 5.3) over a shard's frames: {(episode, frame): BevResult, or None if rejected}."""
    out = {}
    for f in frames:
        out[(f.episode_id, f.frame_idx)] = bev_frame(f, navs[f.scene], ctx)
    return out


# =============================================================================================
# Stage 4: geodesic (SPEC 5.4)


@dataclass
class SlotGeo:
    slot: int
    candidate: int
    family: str
    goal: int  # raster index
    stop_snapped: bool
    agent_d_w: float
    agent_d_m: float
    b_obs: float
    w_g: float


@dataclass
class FrameGeo:
    """The geodesic rows of a frame: its reachable cells (ascending raster indices, shared by
    its slots, as the Rust CellSet) and per slot D_w, D_m (f32) and predecessor codes on them."""

    agent: tuple
    cells: np.ndarray
    slots: list
    d_w: np.ndarray  # (m, n) f32
    d_m: np.ndarray  # (m, n) f32
    pred: np.ndarray  # (m, n) u8
    rejects: list = field(default_factory=list)  # candidate numbers


def round_half_away(x):
    """f64::round (half away from zero); np.round rounds half to even."""
    t = np.trunc(x)
    return t + np.where(np.abs(x - t) >= 0.5, np.sign(x), 0.0)


def cell_index(p, g):
    """Raster index of the cell nearest to ego points p (n, 2), -1 outside the raster."""
    r = round_half_away(p[:, 0] / g.res)
    c = round_half_away(p[:, 1] / g.res) + g.k
    ok = (r >= 0) & (c >= 0) & (r < g.rows) & (c < g.cols)
    return np.where(ok, r * g.cols + c, -1).astype(np.int64)


def nearest_reachable(p, g, cx, cy):
    """Position (in the reachable set) of the reachable cell nearest to p, and its distance;
    ties go to the lowest raster index (the cells are ascending), as the Rust row-major scan."""
    d2 = (cx - p[0]) ** 2 + (cy - p[1]) ** 2
    i = int(np.argmin(d2))
    return i, math.sqrt(d2[i])


def anchor_goal(cand, g, reach_flat, pos_of, cx, cy):
    """The anchor's goal (SPEC 5.4): along the remaining sub-path sampled every res, the last sample whose
    cell is reachable before the first that is not; else the reachable cell nearest the sub-goal."""
    path = cand.subpath_ego if len(cand.subpath_ego) else np.array([cand.goal_ego], dtype=np.float64)
    if len(path) == 1:
        samples = path
    else:
        a, b = path[:-1], path[1:]
        seg_len = np.hypot(b[:, 0] - a[:, 0], b[:, 1] - a[:, 1])
        steps = np.maximum(np.ceil(seg_len / g.res), 1.0).astype(np.int64)
        first = (np.arange(len(a)) > 0).astype(np.int64)  # later segments skip their start
        n = steps + 1 - first
        seg = np.repeat(np.arange(len(a)), n)
        j = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n) + first[seg]
        t = j / steps[seg]
        samples = np.stack([a[seg, 0] + t * (b[seg, 0] - a[seg, 0]), a[seg, 1] + t * (b[seg, 1] - a[seg, 1])], 1)
    idx = cell_index(samples, g)
    ok = np.zeros(len(idx), dtype=bool)
    ok[idx >= 0] = reach_flat[idx[idx >= 0]]
    first_out = int(np.argmin(ok)) if not ok.all() else len(ok)
    if first_out > 0:
        return pos_of[idx[first_out - 1]]
    return nearest_reachable(path[-1], g, cx, cy)[0]


def tree_lengths(pred_nodes, rows, cols):
    """D_pix of every node of every run: the length in cells (1 or sqrt 2 per step, f32 steps)
    of its predecessor chain, by pointer doubling over the (runs x nodes) predecessor forest."""
    m, n = pred_nodes.shape
    own = np.arange(n)
    p = np.where(pred_nodes < 0, own[None, :], pred_nodes)
    diagonal = (rows[p] != rows[None, :]) & (cols[p] != cols[None, :])
    acc = np.where(p == own[None, :], 0.0, np.where(diagonal, float(SQRT2_F32), 1.0)).ravel()
    ptr = (p + (np.arange(m) * n)[:, None]).ravel()
    while True:
        nxt = ptr[ptr]
        acc = acc + acc[ptr]
        if np.array_equal(nxt, ptr):
            break
        ptr = nxt
    return acc.reshape(m, n)


def solve(graph, sources, node_rows, node_cols, res32):
    """Dijkstra from each source over the frame's graph: D_w (f32), D_m = res D_pix (f32) and
    the predecessor codes (toward the source)."""
    dist, pred = csgraph.dijkstra(graph, directed=True, indices=sources, return_predecessors=True)
    d_w = dist.astype(np.float32)
    d_m = tree_lengths(pred, node_rows, node_cols).astype(np.float32) * res32
    own = np.arange(pred.shape[1])
    p = np.where(pred < 0, own[None, :], pred)
    delta = (node_rows[p] - node_rows[None, :] + 1) * 3 + (node_cols[p] - node_cols[None, :] + 1)
    codes = np.where(pred < 0, np.uint8(PRED_NONE), CODE_OF_DELTA[delta])
    return d_w, d_m, codes


def frame_graph(reach, cost, g):
    """The 8-connected graph over the reachable cells, both directions explicit, weights as the
    Rust edge_weight in f32: step (res or res * SQRT_2, rounded) times (C_a + C_b) * 0.5."""
    node_of = np.full(reach.shape, -1, dtype=np.int64)
    cells = np.flatnonzero(reach)
    node_of.ravel()[cells] = np.arange(len(cells))
    res32 = F32(g.res)
    src, dst, w = [], [], []
    H, W = reach.shape
    for dr, dc in ((0, 1), (1, -1), (1, 0), (1, 1)):
        a = (slice(0, H - dr), slice(max(-dc, 0), W - max(dc, 0)))
        b = (slice(dr, H), slice(max(dc, 0), W + min(dc, 0)))
        both = reach[a] & reach[b]
        na, nb = node_of[a][both], node_of[b][both]
        step = res32 * SQRT2_F32 if dr != 0 and dc != 0 else res32
        wt = step * ((cost[a][both] + cost[b][both]) * F32(0.5))
        src += [na, nb]
        dst += [nb, na]
        w += [wt, wt]
    src, dst, w = np.concatenate(src), np.concatenate(dst), np.concatenate(w).astype(np.float64)
    n = len(cells)
    graph = sparse.csr_matrix((w, (src, dst)), shape=(n, n))
    return graph, cells, node_of


def geodesic_frame(bev: BevResult, pool, cfg: Config):
    """SPEC 5.4 for one frame: the safety cost map, the agent's reachable set, goal grounding
    and slot filling (anchor in slot 0, then the first K-1 alternatives whose goals ground, in
    candidate order), Dijkstra from every slot's goal (one batched call), stop-snap (a second
    call from the agent cell for the slots that snap), D_w, D_m, the predecessor codes, b_obs."""
    g, gc = cfg.raster, cfg.geodesic
    rho, lam = F32(gc["rho_safe_m"]), F32(gc["lambda_safe_per_m"])
    inside = rho - bev.d_free
    cost = F32(1.0) + lam * np.where(inside > 0, inside, F32(0))
    # The agent's 8-connected component of M_eff: the cells every slot's rasters hold.
    labels, _ = ndimage.label(bev.eff, structure=EIGHT)
    ar, ac = bev.agent
    reach = labels == labels[ar, ac]
    graph, cells, node_of = frame_graph(reach, cost, g)
    reach_flat = reach.ravel()
    pos_of = node_of.ravel()
    node_rows, node_cols = cells // g.cols, cells % g.cols
    cx = node_rows * g.res
    cy = (node_cols - g.k) * g.res
    agent_node = int(pos_of[ar * g.cols + ac])
    # Slot filling: grounding depends only on the reachable set, so all goals are known before
    # any shortest path is computed.
    chosen, rejects = [], []
    limit = float(gc["alternative_snap_radius_m"]) + 1e-9
    for cand in pool:
        if len(chosen) >= cfg.k_slots:
            break
        is_anchor = cand.family == ANCHOR
        if is_anchor != (len(chosen) == 0):
            continue  # slot 0 must be the anchor
        if is_anchor:
            goal = anchor_goal(cand, g, reach_flat, pos_of, cx, cy)
        else:
            goal, d = nearest_reachable(np.array(cand.goal_ego), g, cx, cy)
            if not d <= limit:
                rejects.append(cand.candidate)
                continue
        chosen.append((cand, goal))
    m = len(chosen)
    if m == 0:
        return FrameGeo(bev.agent, cells, [], np.zeros((0, len(cells)), F32), np.zeros((0, len(cells)), F32),
                        np.zeros((0, len(cells)), np.uint8), rejects)
    res32 = F32(g.res)
    goals = np.array([goal for _, goal in chosen])
    d_w, d_m, pred = solve(graph, goals, node_rows, node_cols, res32)
    radius = float(gc["stop_snap_radius_m"])
    snapped = np.array([cand.stop_snap and float(d_m[i, agent_node]) <= radius for i, (cand, _) in enumerate(chosen)])
    resolve = snapped & (goals != agent_node)
    if resolve.any():
        a_w, a_m, a_p = solve(graph, [agent_node], node_rows, node_cols, res32)
        d_w[resolve], d_m[resolve], pred[resolve] = a_w[0], a_m[0], a_p[0]
        goals = np.where(snapped, agent_node, goals)
    w_g = F32(gc["w_g"])
    b_obs = w_g * d_w.max(axis=1) + F32(1.0)  # every reachable cell is finite
    slots = [SlotGeo(i, cand.candidate, cand.family, int(cells[goals[i]]), bool(snapped[i]), float(d_w[i, agent_node]),
                     float(d_m[i, agent_node]), float(b_obs[i]), float(w_g)) for i, (cand, _) in enumerate(chosen)]
    return FrameGeo(bev.agent, cells, slots, d_w, d_m, pred, rejects)


def run_geodesic(frames, bevs, pools, cfg):
    """Stage 4 (SPEC 5.4) over a shard's non-rejected frames: {(episode, frame): FrameGeo}."""
    out = {}
    for f in frames:
        key = (f.episode_id, f.frame_idx)
        b = bevs.get(key)
        if b is not None:
            out[key] = geodesic_frame(b, pools.get(key, []), cfg)
    return out


# =============================================================================================
# Stage 5: field (SPEC 5.5)


@dataclass
class FrameField:
    """The fields of a frame's slots as the Rust holds them: the escape field (shared, f16,
    (H, W, 2)) and each slot's values on the reachable cells ((m, n, 2), f16)."""

    escape: np.ndarray
    values: np.ndarray
    sites: np.ndarray  # nearest reachable raster index of every cell (for the tie analysis)


# Unit step toward the predecessor per code, f32 (zero for PRED_NONE), as (v_fwd, v_lft).
PRED_DIR = np.zeros((256, 2), dtype=np.float32)
for _k, (_dr, _dc) in enumerate(STEPS):
    _n = np.sqrt(F32(_dr * _dr + _dc * _dc))
    PRED_DIR[_k] = (F32(_dr) / _n, F32(_dc) / _n)


def field_frame(geo: FrameGeo, g: Raster, fcfg: dict, want_sites=False):
    """SPEC 5.5 for the slots of one frame. On reachable cells u = -grad Phi / (|grad Phi| + eps),
    Phi = w_g D_w, from reachable values only (central, one-sided, else the predecessor
    direction), V = D_m u / v_norm; elsewhere V = s_esc times the unit vector to the nearest
    reachable cell (the EDT of the unreachable set with its feature transform). f32, stored f16."""
    H, W = g.rows, g.cols
    cells = geo.cells
    reach = np.zeros(H * W, dtype=bool)
    reach[cells] = True
    reach = reach.reshape(H, W)
    esc32 = F32(fcfg["escape_speed"])
    # Escape field (shared by the slots): nearest reachable cell per cell.
    dist, (sr, sc) = ndimage.distance_transform_edt(~reach, return_indices=True)
    rr, cc = np.meshgrid(np.arange(H), np.arange(W), indexing="ij")
    with np.errstate(divide="ignore"):
        inv_d = F32(1.0) / dist.astype(np.float32)
    escape = np.zeros((H, W, 2), dtype=np.float32)
    off = ~reach
    escape[..., 0][off] = esc32 * ((sr - rr).astype(np.float32)[off] * inv_d[off])
    escape[..., 1][off] = esc32 * ((sc - cc).astype(np.float32)[off] * inv_d[off])
    # Stencils of the reachable cells (positions in the set; a missing neighbour is the cell).
    node_of = np.full((H + 2, W + 2), -1, dtype=np.int64)  # padded: no neighbours off the raster
    r, c = cells // W, cells % W
    node_of[r + 1, c + 1] = np.arange(len(cells))
    own = np.arange(len(cells))
    inv_res = F32(1.0 / g.res)

    def axis(prev, nxt):
        hp, hn = prev >= 0, nxt >= 0
        scale = np.where(hp & hn, F32(0.5) * inv_res, np.where(hp | hn, inv_res, F32(0))).astype(np.float32)
        return np.where(hp, prev, own), np.where(hn, nxt, own), scale

    ra, rb, rs = axis(node_of[r, c + 1], node_of[r + 2, c + 1])
    ca, cb, cs = axis(node_of[r + 1, c], node_of[r + 1, c + 2])
    w_g = np.array([s.w_g for s in geo.slots], dtype=np.float32)[:, None]
    d_w = geo.d_w
    gx = w_g * ((d_w[:, rb] - d_w[:, ra]) * rs)
    gy = w_g * ((d_w[:, cb] - d_w[:, ca]) * cs)
    norm = np.sqrt(gx * gx + gy * gy)
    eps = F32(fcfg["epsilon"])
    use_pred = (rs == 0)[None, :] | (cs == 0)[None, :] | (norm <= eps)
    inv = F32(-1.0) / (norm + eps)
    pdir = PRED_DIR[geo.pred]
    u0 = np.where(use_pred, pdir[..., 0], gx * inv)
    u1 = np.where(use_pred, pdir[..., 1], gy * inv)
    scale = geo.d_m * F32(1.0 / fcfg["v_norm"])
    values = np.stack([scale * u0, scale * u1], axis=-1)
    dtype = np.float16 if fcfg["dtype"] == "f16" else np.float32
    sites = (sr * W + sc).ravel() if want_sites else None
    return FrameField(escape.astype(dtype), values.astype(dtype), sites)


def run_field(geos, cfg, want_sites=False):
    """Stage 5 (SPEC 5.5) over a shard: {(episode, frame): FrameField}."""
    return {key: field_frame(geo, cfg.raster, cfg.field, want_sites) for key, geo in geos.items() if geo.slots}


# =============================================================================================
# Stage 6: targets (SPEC 5.6)


@dataclass
class SlotTargets:
    """Per slot of a shard, in the order of `keys`: (episode, frame, slot)."""

    keys: list
    trajectory: np.ndarray  # (S, N, 2) f32
    path_length: np.ndarray  # (S,) f32
    action: np.ndarray  # (S,) int, -1 = null
    eligible: np.ndarray  # (S,) bool
    theta: np.ndarray  # (S,) f32, nan = null
    chain: np.ndarray  # (S, T) raster indices of the backtracked cells, -1 padded


def run_targets(geos, actions, g: Raster, tcfg: dict):
    """SPEC 5.6 for every slot of a shard at once: backtrack the predecessor codes from the agent
    cell (one vectorised step for all slots per iteration), cell centres from the exact origin,
    resample to N points uniform in arc length, Gaussian smoothing (edges held, endpoints pinned),
    the raw length, and the action rules."""
    keys, agents, codes_dense, families, snapped, official = [], [], [], [], [], []
    n_cells = g.cells
    for key, geo in geos.items():
        m = len(geo.slots)
        if m == 0:
            continue
        dense = np.full((m, n_cells), PRED_NONE, dtype=np.uint8)
        dense[:, geo.cells] = geo.pred
        codes_dense.append(dense)
        for s in geo.slots:
            keys.append((key[0], key[1], s.slot))
            families.append(s.family)
            snapped.append(s.stop_snapped)
            official.append(actions[key])
        agents += [geo.agent[0] * g.cols + geo.agent[1]] * m
    S = len(keys)
    n_pts = int(tcfg["trajectory_points"])
    if S == 0:
        z = np.zeros(0)
        return SlotTargets([], np.zeros((0, n_pts, 2), F32), z.astype(F32), z.astype(int), z.astype(bool), z.astype(F32),
                           np.zeros((0, 1), int))
    codes = np.concatenate(codes_dense)
    # Raster index offset of each code's step (PRED_NONE: stay).
    step_offset = np.zeros(256, dtype=np.int64)
    step_offset[:8] = STEPS[:, 0] * g.cols + STEPS[:, 1]
    # Backtrack: all chains advance together until every one has reached its goal.
    cur = np.array(agents, dtype=np.int64)
    rows_idx = np.arange(S)
    chain = [cur]
    alive = np.ones(S, dtype=bool)
    for _ in range(n_cells):
        k = codes[rows_idx, cur]
        alive &= k != PRED_NONE
        if not alive.any():
            break
        cur = cur + step_offset[k]
        chain.append(np.where(alive, cur, -1))
    chain = np.stack(chain, 1)  # (S, T), -1 after the goal
    # Points: the exact origin, then the cell centres (a repeated point adds a zero-length
    # segment, which changes neither the arc length nor the resampling).
    valid = chain >= 0
    last = np.where(valid, chain, chain[rows_idx, valid.sum(1) - 1][:, None])  # pad with the goal
    px = (last // g.cols).astype(np.float64) * g.res
    py = ((last % g.cols).astype(np.float64) - g.k) * g.res
    P = np.stack([np.concatenate([np.zeros((S, 1)), px], 1), np.concatenate([np.zeros((S, 1)), py], 1)], -1)
    seg_len = np.hypot(P[:, 1:, 0] - P[:, :-1, 0], P[:, 1:, 1] - P[:, :-1, 1])
    cum_end = np.cumsum(seg_len, axis=1)
    total = cum_end[:, -1]
    n_seg = valid.sum(1)  # real segments: origin -> agent, then one per step
    s = total[:, None] * np.arange(n_pts)[None, :] / (n_pts - 1)
    seg = (cum_end[:, None, :] < s[:, :, None]).sum(-1)  # first segment that reaches s
    seg = np.minimum(seg, (n_seg - 1)[:, None])
    cum_start = np.concatenate([np.zeros((S, 1)), cum_end[:, :-1]], 1)
    L = np.take_along_axis(seg_len, seg, 1)
    s0 = np.take_along_axis(cum_start, seg, 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(L > 0, np.clip((s - s0) / L, 0.0, 1.0), 0.0)
    a = np.take_along_axis(P, seg[..., None], 1)
    b = np.take_along_axis(P, (seg + 1)[..., None], 1)
    traj = a + t[..., None] * (b - a)
    traj[:, -1] = P[rows_idx, n_seg]
    traj[total == 0] = 0.0  # a zero-length path: every point is the origin
    sigma = float(tcfg["smoothing_sigma_samples"])
    if sigma > 0 and n_pts >= 3:
        ends = traj[:, [0, -1]].copy()
        # Rust kernel: radius ceil(4 sigma), normalised, edges replicated.
        traj = ndimage.gaussian_filter1d(traj, sigma, axis=1, mode="nearest", truncate=math.ceil(4 * sigma) / sigma)
        traj[:, [0, -1]] = ends
    # Actions.
    families = np.array(families)
    snapped = np.array(snapped)
    short = total < float(tcfg["stop_path_length_m"])
    radius = np.hypot(traj[..., 0], traj[..., 1])
    reached = radius >= float(tcfg["lookahead_m"])
    farthest = n_pts - 1 - np.argmax(radius[:, ::-1], axis=1)  # the last of equal maxima
    look = np.where(reached.any(1), np.argmax(reached, axis=1), farthest)
    lp = traj[rows_idx, look]
    theta = np.arctan2(lp[:, 1], lp[:, 0])
    bucket = np.where(np.abs(theta) <= math.radians(float(tcfg["forward_threshold_deg"])), FORWARD,
                      np.where(theta > 0, TURN_LEFT, TURN_RIGHT))
    is_anchor, is_terminal, is_toward = families == ANCHOR, families == TERMINAL, families == TOWARD_OBJECT
    toward_stop = is_toward & (short | snapped)
    rest = ~(is_anchor | is_terminal | toward_stop)
    action = np.where(is_anchor, np.array(official), np.where(is_terminal | toward_stop, STOP, np.where(short, -1, bucket)))
    eligible = np.where(is_anchor, snapped | ~short, np.where(rest, ~short, True))
    theta_out = np.where(rest & ~short, theta, np.nan).astype(np.float32)
    return SlotTargets(keys, traj.astype(np.float32), total.astype(np.float32), action.astype(int), eligible, theta_out, chain)


# =============================================================================================
# Cross-check against the Rust tables (untimed)


class Stats:
    """Accumulates counts and maxima over shards."""

    def __init__(self):
        self.v = {}

    def add(self, k, x):
        self.v[k] = self.v.get(k, 0) + int(x)

    def max(self, k, x):
        x = float(x)
        if not math.isnan(x):
            self.v[k] = max(self.v.get(k, 0.0), x)

    def get(self, k, default=0):
        return self.v.get(k, default)


def read_table(dataset_dir, table, part, columns=None):
    path = os.path.join(dataset_dir, "data", table, part)
    return pq.read_table(path, columns=columns) if os.path.exists(path) else None


def rust_geodesic_frames(t, g):
    """Rust `geodesic` rows grouped by frame as FrameGeo (reachable set = finite D_w)."""
    n = g.cells
    d_w, d_m = raster_values(t.column("d_w"), "<f4", n), raster_values(t.column("d_m"), "<f4", n)
    pred = raster_values(t.column("pred"), "u1", n)
    cols = {c: t.column(c).to_pylist() for c in ["episode_id", "frame_idx", "slot", "candidate", "family", "agent_row",
                                                 "agent_col", "goal_row", "goal_col", "stop_snapped", "agent_d_w",
                                                 "agent_d_m", "b_obs", "w_g"]}
    groups = {}
    for i in range(t.num_rows):
        groups.setdefault((cols["episode_id"][i], cols["frame_idx"][i]), []).append(i)
    out = {}
    for key, rows in groups.items():
        cells = np.flatnonzero(np.isfinite(d_w[rows[0]]))
        slots = [SlotGeo(cols["slot"][i], cols["candidate"][i], cols["family"][i], cols["goal_row"][i] * g.cols + cols["goal_col"][i],
                         cols["stop_snapped"][i], cols["agent_d_w"][i], cols["agent_d_m"][i], cols["b_obs"][i], cols["w_g"][i])
                 for i in rows]
        i0 = rows[0]
        out[key] = FrameGeo((cols["agent_row"][i0], cols["agent_col"][i0]), cells, slots, d_w[rows][:, cells].copy(),
                            d_m[rows][:, cells].copy(), pred[rows][:, cells].copy())
    return out


def rel_diff(a, b):
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return np.abs(a - b) / np.maximum(np.abs(b), 1e-12)


def check_bev(frames, bevs, dataset_dir, part, g, st):
    t = read_table(dataset_dir, "bev", part)
    n = g.cells
    mask = raster_values(t.column("mask"), "u1", n)
    d_free = raster_values(t.column("d_free"), "<f4", n)
    d_obs = raster_values(t.column("d_obs"), "<f4", n)
    ep, fi = t.column("episode_id").to_pylist(), t.column("frame_idx").to_pylist()
    ar, ac = t.column("agent_row").to_pylist(), t.column("agent_col").to_pylist()
    rust_rows = {(e, f): i for i, (e, f) in enumerate(zip(ep, fi))}
    rj = read_table(dataset_dir, "rejects/bev", part)
    rust_rejects = set(zip(rj.column("episode_id").to_pylist(), rj.column("frame_idx").to_pylist())) if rj is not None else set()
    mismatches = []
    for f in frames:
        key = (f.episode_id, f.frame_idx)
        mine = bevs[key]
        st.add("bev.frames", 1)
        if mine is None or key not in rust_rows:
            ok = mine is None and key in rust_rejects and key not in rust_rows
            st.add("bev.rows_matched", ok)
            st.add("bev.reject_disagreements", not ok)
            continue
        i = rust_rows[key]
        m = mask[i]
        mine_mask = (mine.free.ravel() * 1 + mine.vis.ravel() * 2 + mine.eff.ravel() * 4).astype(np.uint8)
        bits = {"free": 1, "vis": 2, "eff": 4}
        same = True
        for name, bit in bits.items():
            diff = int(np.count_nonzero(((m & bit) != 0) != ((mine_mask & bit) != 0)))
            st.add(f"bev.{name}_cells_differing", diff)
            same &= diff == 0
        agent_ok = (ar[i], ac[i]) == mine.agent
        st.add("bev.agent_equal", agent_ok)
        st.add("bev.masks_equal", same)
        if same:
            st.max("bev.d_free_max_abs", np.max(np.abs(np.where(np.isfinite(d_free[i]), d_free[i] - mine.d_free.ravel(), 0))))
            st.max("bev.d_obs_max_abs", np.max(np.abs(d_obs[i] - mine.d_obs.ravel())))
        st.add("bev.rows_matched", same and agent_ok)
        if not (same and agent_ok) and len(mismatches) < 5:
            mismatches.append(f"{key[0]}/{key[1]}")
    if mismatches:
        st.v.setdefault("bev.examples", []).extend(mismatches)


def pred_excess(codes, cells, d_w, cost, g):
    """How far each cell's predecessor is from optimal under the distance field d_w:
    (d_w[pred] + w(pred, cell) - d_w[cell]) / d_w[cell] (0 for a shortest-path tree, up to
    rounding), and the number of predecessors that leave the reachable set."""
    node_of = np.full(g.cells, -1, dtype=np.int64)
    node_of[cells] = np.arange(len(cells))
    has = codes != PRED_NONE
    k = np.where(has, codes, 0).astype(np.int64)
    p_cell = np.clip(cells[None, :] + (STEPS[k, 0] * g.cols + STEPS[k, 1]), 0, g.cells - 1)
    p_node = node_of[p_cell]
    bad = has & (p_node < 0)
    res32 = F32(g.res)
    step = np.where(k % 2 == 1, res32 * SQRT2_F32, res32).astype(np.float32)
    cost = cost.ravel()
    w = step * ((cost[cells][None, :] + cost[p_cell]) * F32(0.5))
    d = d_w.astype(np.float64)
    via = np.take_along_axis(d, np.maximum(p_node, 0), 1) + w
    with np.errstate(divide="ignore", invalid="ignore"):
        excess = np.where(has & ~bad, np.abs(via - d) / d, 0.0)
    return float(excess.max()) if excess.size else 0.0, int(bad.sum())


def check_geodesic(frames, geos, rust, bevs, cfg, dataset_dir, part, st):
    g = cfg.raster
    rj = read_table(dataset_dir, "rejects/geodesic", part)
    rust_rejects = {}
    if rj is not None:
        for e, f, c in zip(rj.column("episode_id").to_pylist(), rj.column("frame_idx").to_pylist(), rj.column("candidate").to_pylist()):
            rust_rejects.setdefault((e, f), set()).add(c)
    for f in frames:
        key = (f.episode_id, f.frame_idx)
        mine, theirs = geos.get(key), rust.get(key)
        my_rej = set(mine.rejects) if mine is not None else set()
        st.add("geodesic.reject_frames_equal", my_rej == rust_rejects.get(key, set()))
        st.add("geodesic.frames", 1)
        my_slots = [(s.slot, s.candidate) for s in mine.slots] if mine is not None else []
        rust_slots = [(s.slot, s.candidate) for s in theirs.slots] if theirs is not None else []
        st.add("geodesic.slots_ref", len(my_slots))
        st.add("geodesic.slots_rust", len(rust_slots))
        if my_slots != rust_slots:
            st.add("geodesic.slot_set_mismatch_frames", 1)
            if len(st.v.setdefault("geodesic.examples", [])) < 5:
                st.v["geodesic.examples"].append(f"{key[0]}/{key[1]}: ref {my_slots} rust {rust_slots}")
            continue
        st.add("geodesic.slot_set_equal_frames", 1)
        if not my_slots:
            continue
        same_cells = np.array_equal(mine.cells, theirs.cells)
        st.add("geodesic.reachable_set_equal_frames", same_cells)
        for a, b in zip(mine.slots, theirs.slots):
            goal_ok = a.goal == b.goal and a.stop_snapped == b.stop_snapped
            st.add("geodesic.goal_equal_slots", goal_ok)
            if not goal_ok and len(st.v.setdefault("geodesic.goal_examples", [])) < 5:
                st.v["geodesic.goal_examples"].append(f"{key[0]}/{key[1]} slot {a.slot}: ref goal {divmod(a.goal, g.cols)} "
                                                      f"snap {a.stop_snapped}, rust {divmod(b.goal, g.cols)} snap {b.stop_snapped}")
            st.max("geodesic.agent_d_w_max_rel", rel_diff(a.agent_d_w, b.agent_d_w))
            st.max("geodesic.b_obs_max_rel", rel_diff(a.b_obs, b.b_obs))
        if not same_cells:
            continue
        goal_eq = np.array([a.goal == b.goal for a, b in zip(mine.slots, theirs.slots)])
        dw_rel = rel_diff(mine.d_w[goal_eq], theirs.d_w[goal_eq])
        dm_rel = rel_diff(mine.d_m[goal_eq], theirs.d_m[goal_eq])
        nz_w = theirs.d_w[goal_eq] > 0
        st.max("geodesic.d_w_max_rel", dw_rel[nz_w].max() if nz_w.any() else 0)
        st.max("geodesic.d_w_max_abs_at_goal", np.abs(mine.d_w[goal_eq][~nz_w]).max() if (~nz_w).any() else 0)
        nz_m = theirs.d_m[goal_eq] > 0
        st.max("geodesic.d_m_max_rel", dm_rel[nz_m].max() if nz_m.any() else 0)
        st.add("geodesic.d_m_cells_rel_gt_1e-4", (dm_rel[nz_m] > 1e-4).sum())
        st.add("geodesic.cells_compared", goal_eq.sum() * len(mine.cells))
        st.add("geodesic.pred_codes_differing", (mine.pred[goal_eq] != theirs.pred[goal_eq]).sum())
        # Both predecessor maps must be shortest-path trees of both distance fields (equal-cost
        # predecessors are a tie that the two Dijkstras may break differently).
        b = bevs[key]
        inside = F32(cfg.geodesic["rho_safe_m"]) - b.d_free
        cost = F32(1.0) + F32(cfg.geodesic["lambda_safe_per_m"]) * np.where(inside > 0, inside, F32(0))
        for name, codes in (("rust", theirs.pred[goal_eq]), ("ref", mine.pred[goal_eq])):
            for dname, dw in (("rust", theirs.d_w[goal_eq]), ("ref", mine.d_w[goal_eq])):
                ex, bad = pred_excess(codes, mine.cells, dw, cost, g)
                st.max(f"geodesic.{name}_pred_excess_under_{dname}_d_w", ex)
                st.add("geodesic.pred_leaving_reachable", bad)


def dense_field(ff: FrameField, geo: FrameGeo, i):
    v = ff.escape.copy().reshape(-1, 2)
    v[geo.cells] = ff.values[i]
    return v


def check_fields(frames, geos, fields, rust_geo, fields_iso, dataset_dir, part, cfg, st):
    g = cfg.raster
    t = read_table(dataset_dir, "fields", part)
    dtype = "<f2" if cfg.field["dtype"] == "f16" else "<f4"
    raw = raster_values(t.column("field"), dtype, 2 * g.cells).reshape(t.num_rows, -1, 2)
    idx = {(e, f, s): i for i, (e, f, s) in enumerate(zip(t.column("episode_id").to_pylist(), t.column("frame_idx").to_pylist(),
                                                             t.column("slot").to_pylist()))}
    esc = float(cfg.field["escape_speed"])
    for f in frames:
        key = (f.episode_id, f.frame_idx)
        for mode, gmap, fmap in (("field", geos, fields), ("field_isolated", rust_geo, fields_iso)):
            geo, ff, rg = gmap.get(key), fmap.get(key), rust_geo.get(key)
            if geo is None or ff is None or rg is None:
                continue
            for i, s in enumerate(geo.slots):
                j = idx.get((key[0], key[1], s.slot))
                if j is None or i >= len(rg.slots) or rg.slots[i].candidate != s.candidate:
                    st.add(f"{mode}.rows_unmatched", 1)
                    continue
                theirs = raw[j].astype(np.float32)
                mine = dense_field(ff, geo, i).astype(np.float32)
                st.add(f"{mode}.rows", 1)
                reach = np.zeros(g.cells, dtype=bool)
                reach[geo.cells] = True
                same_reach = np.array_equal(geo.cells, rg.cells)
                if not same_reach:
                    st.add(f"{mode}.rows_with_other_reachable_set", 1)
                    continue
                diff = np.abs(mine - theirs).max(axis=1)
                # Reachable cells, split by whether the two predecessor codes agree there (they
                # decide the direction where an axis has no reachable neighbour) and D_m does
                # (it is the length of the cell's chain, which tie-breaking may change).
                pred_same = np.zeros(g.cells, dtype=bool)
                with np.errstate(divide="ignore", invalid="ignore"):
                    dm_same = np.abs(geo.d_m[i].astype(np.float64) - rg.d_m[i]) <= 1e-4 * np.abs(rg.d_m[i])
                pred_same[geo.cells] = (geo.pred[i] == rg.pred[i]) & dm_same
                st.max(f"{mode}.reachable_max_abs", diff[reach].max())
                st.max(f"{mode}.reachable_same_pred_max_abs", diff[reach & pred_same].max() if (reach & pred_same).any() else 0)
                st.add(f"{mode}.reachable_cells", reach.sum())
                st.add(f"{mode}.reachable_cells_gt_2e-3", (diff[reach] > 2e-3).sum())
                # Escape cells: the Rust's nearest site, reconstructed from its unit vector and
                # the (identical) exact distance; a different site at the same distance is a tie.
                off = ~reach
                if esc > 0 and off.any():
                    cells = np.flatnonzero(off)
                    r, c = cells // g.cols, cells % g.cols
                    my_site = ff.sites[cells]
                    d = np.hypot(my_site // g.cols - r, my_site % g.cols - c)
                    rs = np.rint(r + theirs[cells, 0] * d / esc).astype(np.int64)
                    cs = np.rint(c + theirs[cells, 1] * d / esc).astype(np.int64)
                    inside = (rs >= 0) & (rs < g.rows) & (cs >= 0) & (cs < g.cols)
                    rsite = np.where(inside, rs * g.cols + cs, 0)
                    tie = (rsite != my_site) & inside & reach[rsite] & \
                        ((rs - r) ** 2 + (cs - c) ** 2 == (my_site // g.cols - r) ** 2 + (my_site % g.cols - c) ** 2)
                    st.add(f"{mode}.escape_cells", len(cells))
                    st.add(f"{mode}.escape_tie_cells", tie.sum())
                    st.max(f"{mode}.escape_max_abs_excl_ties", diff[cells][~tie].max() if (~tie).any() else 0)
                    st.max(f"{mode}.escape_max_abs", diff[cells].max())
                    st.add(f"{mode}.escape_cells_gt_2e-3_excl_ties", (diff[cells][~tie] > 2e-3).sum())


def check_targets(tg: SlotTargets, tg_iso: SlotTargets, dataset_dir, part, st):
    t = read_table(dataset_dir, "targets", part)
    keys = list(zip(t.column("episode_id").to_pylist(), t.column("frame_idx").to_pylist(), t.column("slot").to_pylist()))
    idx = {k: i for i, k in enumerate(keys)}
    traj = raster_values(t.column("trajectory"), "<f4").reshape(t.num_rows, -1, 2) if t.num_rows else np.zeros((0, 1, 2))
    plen = t.column("path_length_m").to_numpy()
    act = np.array([-1 if a is None else a for a in t.column("action").to_pylist()])
    elig = np.array(t.column("training_eligible").to_pylist(), dtype=bool)
    theta = np.array([np.nan if x is None else x for x in t.column("lookahead_theta_rad").to_pylist()], dtype=np.float64)
    iso_chain = {k: tg_iso.chain[i] for i, k in enumerate(tg_iso.keys)}
    for mode, tt in (("targets", tg), ("targets_isolated", tg_iso)):
        for i, k in enumerate(tt.keys):
            j = idx.get(k)
            if j is None:
                st.add(f"{mode}.rows_unmatched", 1)
                continue
            st.add(f"{mode}.rows", 1)
            d = float(np.abs(tt.trajectory[i] - traj[j]).max())
            st.max(f"{mode}.trajectory_max_abs", d)
            st.add(f"{mode}.trajectory_equal_1e-5", d <= 1e-5)
            st.max(f"{mode}.path_length_max_abs", abs(float(tt.path_length[i]) - float(plen[j])))
            st.add(f"{mode}.action_equal", tt.action[i] == act[j])
            st.add(f"{mode}.eligible_equal", tt.eligible[i] == elig[j])
            both = not (math.isnan(theta[j]) or math.isnan(tt.theta[i]))
            st.add(f"{mode}.theta_null_equal", math.isnan(theta[j]) == math.isnan(tt.theta[i]))
            if both:
                st.max(f"{mode}.theta_max_abs", abs(float(tt.theta[i]) - theta[j]))
            if mode == "targets" and k in iso_chain:
                a, b = tt.chain[i], iso_chain[k]
                n = max(len(a), len(b))
                a = np.pad(a, (0, n - len(a)), constant_values=-1)
                b = np.pad(b, (0, n - len(b)), constant_values=-1)
                same = np.array_equal(a, b)
                st.add("targets.same_agent_chain", same)
                if same:
                    st.max("targets.same_chain_trajectory_max_abs", d)
                    st.add("targets.same_chain_action_equal", tt.action[i] == act[j])
                else:
                    st.add("targets.other_agent_chain", 1)
                    st.add("targets.other_chain_action_equal", tt.action[i] == act[j])


def summarize_check(st: Stats):
    """The check section of the report, with the pass/fail thresholds a correct implementation
    meets (see the module docstring for why they are not all zero)."""
    v = st.v
    frac = lambda a, b: (v.get(a, 0) / v[b]) if v.get(b) else 1.0  # noqa: E731
    out = {
        "bev": {
            "frames": v.get("bev.frames", 0),
            "rows_matched_fraction": frac("bev.rows_matched", "bev.frames"),
            "masks_equal": v.get("bev.masks_equal", 0),
            "agent_equal": v.get("bev.agent_equal", 0),
            "free_cells_differing": v.get("bev.free_cells_differing", 0),
            "vis_cells_differing": v.get("bev.vis_cells_differing", 0),
            "eff_cells_differing": v.get("bev.eff_cells_differing", 0),
            "reject_disagreements": v.get("bev.reject_disagreements", 0),
            "d_free_max_abs": v.get("bev.d_free_max_abs", 0.0),
            "d_obs_max_abs": v.get("bev.d_obs_max_abs", 0.0),
            "examples": v.get("bev.examples", []),
        },
        "geodesic": {
            "frames": v.get("geodesic.frames", 0),
            "slots_ref": v.get("geodesic.slots_ref", 0),
            "slots_rust": v.get("geodesic.slots_rust", 0),
            "slot_set_equal_fraction": frac("geodesic.slot_set_equal_frames", "geodesic.frames"),
            "rejects_equal_fraction": frac("geodesic.reject_frames_equal", "geodesic.frames"),
            "goal_equal_fraction": frac("geodesic.goal_equal_slots", "geodesic.slots_rust"),
            "reachable_set_equal_frames": v.get("geodesic.reachable_set_equal_frames", 0),
            "d_w_max_rel": v.get("geodesic.d_w_max_rel", 0.0),
            "d_m_max_rel": v.get("geodesic.d_m_max_rel", 0.0),
            "d_m_cells_rel_gt_1e-4_fraction": frac("geodesic.d_m_cells_rel_gt_1e-4", "geodesic.cells_compared"),
            "agent_d_w_max_rel": v.get("geodesic.agent_d_w_max_rel", 0.0),
            "b_obs_max_rel": v.get("geodesic.b_obs_max_rel", 0.0),
            "pred_codes_differing_fraction": frac("geodesic.pred_codes_differing", "geodesic.cells_compared"),
            "pred_leaving_reachable": v.get("geodesic.pred_leaving_reachable", 0),
            "pred_max_rel_excess": {f"{a}_pred_under_{b}_d_w": v.get(f"geodesic.{a}_pred_excess_under_{b}_d_w", 0.0)
                                    for a in ("rust", "ref") for b in ("rust", "ref")},
            "examples": v.get("geodesic.examples", []) + v.get("geodesic.goal_examples", []),
        },
    }
    for mode in ("field", "field_isolated"):
        out[mode] = {
            "rows": v.get(f"{mode}.rows", 0),
            "rows_unmatched": v.get(f"{mode}.rows_unmatched", 0),
            "reachable_max_abs": v.get(f"{mode}.reachable_max_abs", 0.0),
            "reachable_same_pred_and_d_m_max_abs": v.get(f"{mode}.reachable_same_pred_max_abs", 0.0),
            "reachable_cells_gt_2e-3_fraction": frac(f"{mode}.reachable_cells_gt_2e-3", f"{mode}.reachable_cells"),
            "escape_max_abs": v.get(f"{mode}.escape_max_abs", 0.0),
            "escape_max_abs_excl_ties": v.get(f"{mode}.escape_max_abs_excl_ties", 0.0),
            "escape_tie_fraction": frac(f"{mode}.escape_tie_cells", f"{mode}.escape_cells"),
            "escape_cells_gt_2e-3_excl_ties": v.get(f"{mode}.escape_cells_gt_2e-3_excl_ties", 0),
        }
    for mode in ("targets", "targets_isolated"):
        out[mode] = {
            "rows": v.get(f"{mode}.rows", 0),
            "rows_unmatched": v.get(f"{mode}.rows_unmatched", 0),
            "trajectory_max_abs": v.get(f"{mode}.trajectory_max_abs", 0.0),
            "trajectory_equal_fraction": frac(f"{mode}.trajectory_equal_1e-5", f"{mode}.rows"),
            "path_length_max_abs": v.get(f"{mode}.path_length_max_abs", 0.0),
            "action_equal_fraction": frac(f"{mode}.action_equal", f"{mode}.rows"),
            "eligible_equal_fraction": frac(f"{mode}.eligible_equal", f"{mode}.rows"),
            "theta_null_equal_fraction": frac(f"{mode}.theta_null_equal", f"{mode}.rows"),
            "theta_max_abs": v.get(f"{mode}.theta_max_abs", 0.0),
        }
    out["targets"]["same_agent_chain_fraction"] = frac("targets.same_agent_chain", "targets.rows")
    out["targets"]["same_chain_trajectory_max_abs"] = v.get("targets.same_chain_trajectory_max_abs", 0.0)
    out["targets"]["same_chain_action_equal_fraction"] = frac("targets.same_chain_action_equal", "targets.same_agent_chain")
    out["targets"]["other_chain_action_equal_fraction"] = frac("targets.other_chain_action_equal", "targets.other_agent_chain")
    b, gd, fe, fi, te, ti = out["bev"], out["geodesic"], out["field"], out["field_isolated"], out["targets"], out["targets_isolated"]
    pe = gd["pred_max_rel_excess"]
    tests = {
        "bev rows (masks, agent cell, rejects) equal on >= 99.9 % of frames": b["rows_matched_fraction"] >= 0.999,
        "bev D_free / D_obs max abs diff <= 1e-6 m": max(b["d_free_max_abs"], b["d_obs_max_abs"]) <= 1e-6,
        "geodesic retained slots equal on >= 99.9 % of frames": gd["slot_set_equal_fraction"] >= 0.999,
        "geodesic rejects equal on >= 99.9 % of frames": gd["rejects_equal_fraction"] >= 0.999,
        "geodesic goal cells and stop-snap equal on >= 99.9 % of slots": gd["goal_equal_fraction"] >= 0.999,
        "geodesic D_w max rel diff <= 1e-4": gd["d_w_max_rel"] <= 1e-4,
        "geodesic D_m rel diff <= 1e-4 on >= 99.9 % of cells": gd["d_m_cells_rel_gt_1e-4_fraction"] <= 1e-3,
        "geodesic: both predecessor maps are shortest-path trees of both D_w (rel excess <= 1e-5)":
            max(pe.values()) <= 1e-5 and gd["pred_leaving_reachable"] == 0,
        "field (isolated: Rust geodesic in) equal on reachable cells": fi["reachable_max_abs"] <= 1e-6 and fi["rows_unmatched"] == 0,
        "field (isolated) equal on escape cells but EDT ties": fi["escape_max_abs_excl_ties"] <= 1e-6,
        "field escape cells equal but EDT ties": fe["escape_max_abs_excl_ties"] <= 1e-6,
        "field within 2e-3 on reachable cells whose predecessor code and D_m agree": fe["reachable_same_pred_and_d_m_max_abs"] <= 2e-3,
        "field within 2e-3 on >= 99.9 % of reachable cells": fe["reachable_cells_gt_2e-3_fraction"] <= 1e-3,
        "targets (isolated: Rust geodesic in) trajectories within 1e-5 m, path lengths, actions, eligibility equal":
            ti["trajectory_max_abs"] <= 1e-5 and ti["path_length_max_abs"] <= 1e-5 and ti["action_equal_fraction"] == 1.0
            and ti["eligible_equal_fraction"] == 1.0 and ti["rows_unmatched"] == 0,
        "targets with the same agent chain: trajectories within 1e-4 m, actions equal": te["same_chain_trajectory_max_abs"] <= 1e-4
            and te["same_chain_action_equal_fraction"] == 1.0,
        "targets eligibility equal on >= 99.9 % of slots": te["eligible_equal_fraction"] >= 0.999,
    }
    out["tests"] = tests
    out["passed"] = all(tests.values())
    return out


# =============================================================================================
# Driver


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bundle", required=True)
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--json", required=True)
    ap.add_argument("--check", action="store_true")
    ap.add_argument("--max-frames", type=int, default=None)
    ap.add_argument("--rounds", type=int, default=3,
                    help="timed passes per shard, each stage counting its fastest (as `cofls bench --rounds`, default 3)")
    args = ap.parse_args(argv)

    cfg = load_config(args.dataset, args.bundle)
    g = cfg.raster
    ctx = BevContext(cfg)
    navs = {}
    seconds = {"bev": 0.0, "geodesic": 0.0, "field": 0.0, "targets": 0.0}
    n_frames, n_slots = 0, 0
    st = Stats()
    remaining = args.max_frames
    for path in shard_files(args.dataset):
        if remaining is not None and remaining <= 0:
            break
        part = os.path.basename(path)
        frames, pools = load_shard(args.dataset, part, cfg.camera)
        if remaining is not None:
            frames = frames[:remaining]
            remaining -= len(frames)
        for f in frames:
            if f.scene not in navs:
                navs[f.scene] = read_navmesh(os.path.join(args.bundle, "scenes", f.scene, "navmesh.obj"))
        actions = {(f.episode_id, f.frame_idx): f.action for f in frames}

        best = [math.inf] * 4
        for _ in range(max(args.rounds, 1)):
            t0 = time.perf_counter()
            bevs = run_bev(frames, navs, ctx)
            t1 = time.perf_counter()
            geos = run_geodesic(frames, bevs, pools, cfg)
            t2 = time.perf_counter()
            fields = run_field(geos, cfg)
            t3 = time.perf_counter()
            tg = run_targets(geos, actions, g, cfg.targets)
            t4 = time.perf_counter()
            best = [min(b, dt) for b, dt in zip(best, (t1 - t0, t2 - t1, t3 - t2, t4 - t3))]
        for k, dt in zip(seconds, best):
            seconds[k] += dt
        del fields  # timed only; the check recomputes them with the nearest sites kept
        n_frames += len(frames)
        n_slots += sum(len(geo.slots) for geo in geos.values())

        if args.check:
            check_bev(frames, bevs, args.dataset, part, g, st)
            rust_geo = rust_geodesic_frames(read_table(args.dataset, "geodesic", part), g)
            check_geodesic(frames, geos, rust_geo, bevs, cfg, args.dataset, part, st)
            wanted = {(f.episode_id, f.frame_idx) for f in frames}
            rust_geo = {k: v for k, v in rust_geo.items() if k in wanted}
            fields_sites = {k: field_frame(geo, g, cfg.field, want_sites=True) for k, geo in geos.items() if geo.slots}
            fields_iso = run_field(rust_geo, cfg, want_sites=True)
            check_fields(frames, geos, fields_sites, rust_geo, fields_iso, args.dataset, part, cfg, st)
            tg_iso = run_targets(rust_geo, actions, g, cfg.targets)
            check_targets(tg, tg_iso, args.dataset, part, st)
        print(f"shard {part}: {len(frames)} frames, {sum(seconds.values()):.2f} s so far", file=sys.stderr)

    total = sum(seconds.values())
    report = {
        "frames": n_frames,
        "frame_slots": n_slots,
        "seconds": seconds,
        "frame_slots_per_s": n_slots / total if total > 0 else 0.0,
        "per_stage_frame_slots_per_s": {k: (n_slots / s if s > 0 else 0.0) for k, s in seconds.items()},
        "res_m": g.res,
        "rounds": max(args.rounds, 1),
        "check": summarize_check(st) if args.check else None,
    }
    os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
    with open(args.json, "w") as f:
        json.dump(report, f, indent=1, sort_keys=True)
    per = report["per_stage_frame_slots_per_s"]
    line = (f"numpy reference res {g.res}: {n_frames} frames, {n_slots} frame-slots, {total:.2f} s, "
            f"{report['frame_slots_per_s']:.0f} frame-slots/s (bev {per['bev']:.0f}, geodesic {per['geodesic']:.0f}, "
            f"field {per['field']:.0f}, targets {per['targets']:.0f})")
    if args.check:
        failed = [name for name, ok in report["check"]["tests"].items() if not ok]
        line += "; check " + ("passed" if not failed else "FAILED")
        print(line)
        if failed:
            print("check failed: " + "; ".join(failed), file=sys.stderr)
            return 1
        return 0
    print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
