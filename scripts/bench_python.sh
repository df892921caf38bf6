#!/usr/bin/env bash
# Python-package benchmark (issue 9), on the synthetic 512x384 data of scripts/bench_reader.sh:
#   1. pairs per second per process delivered to Python (two images, both point grids, poses,
#      correspondences), one rayon thread: Reader.read_pairs, Reader.read_view_batch, and
#      PairDataset.__getitems__ + collate (DUSt3R view dicts, float32 images: what a torch
#      DataLoader with a batch sampler runs; and with img="uint8": the decoded bytes) and
#      per-item PairDataset[i] + collate, vs the
#      Rust batch reader run in the same process by the same build into one reused buffer
#      (target >= 0.9x; rounds interleaved, medians, per CPU second and per wall second) and
#      vs the DUSt3R-style per-pair Python loader (target >= 10x, per CPU second); the
#      separate bench_reader example's rates are printed too;
#   2. resident memory growth of DataLoader-like worker processes (fork) over an epoch
#      (target < 50 MB);
#   3. weighted RANSAC: a batch of 64 problems from Python vs a loop of 64 single calls vs
#      PoseLib called from Python on the same problems (no weights or prior: PoseLib has none).
# Usage: scripts/bench_python.sh [scenes] [frames] [batch] [rounds]
# Env: BENCH_DIR (default: a temp dir), BENCH_VENV (PIL venv of bench_reader.sh),
#      POSELIB_VENV (default ~/.cache/geloc/venv-bench, created with poselib if needed),
#      GELOC_VENV (default ~/.cache/geloc/venv): a release wheel of geloc is built and
#      installed into it (not editable: the benchmark is immune to later builds in the
#      tree); GELOC_BENCH_NO_INSTALL=1 uses the geloc it already imports (e.g. an older
#      build on PYTHONPATH, for before/after runs); CARGO_TARGET_DIR as usual.
set -euo pipefail
cd "$(dirname "$0")/.."
SCENES=${1:-4}
FRAMES=${2:-16}
BATCH=${3:-32}
ROUNDS=${4:-3}
DIR=${BENCH_DIR:-$(mktemp -d)}
VENV=${BENCH_VENV:-$HOME/.cache/geloc/venv-bench-reader}
PLVENV=${POSELIB_VENV:-$HOME/.cache/geloc/venv-bench}
GVENV="${GELOC_VENV:-$HOME/.cache/geloc/venv}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/geloc/target}"

if [ ! -x "$VENV/bin/python" ] || ! "$VENV/bin/python" -c "import numpy, PIL" 2>/dev/null; then
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install --quiet numpy pillow
fi
if [ ! -x "$PLVENV/bin/python" ] || ! "$PLVENV/bin/python" -c "import numpy, poselib" 2>/dev/null; then
    python3 -m venv "$PLVENV"
    "$PLVENV/bin/pip" install --quiet numpy poselib
fi
if [ "${GELOC_BENCH_NO_INSTALL:-0}" != 1 ]; then
    if [ ! -x "$GVENV/bin/python" ]; then
        python3 -m venv "$GVENV"
    fi
    "$GVENV/bin/python" -m pip install --quiet --disable-pip-version-check -r tests/python/requirements.txt
    WHEELS="$CARGO_TARGET_DIR/wheels"
    rm -f "$WHEELS"/geloc-*.whl
    VIRTUAL_ENV="$GVENV" "$GVENV/bin/maturin" build --quiet --release -m crates/py/Cargo.toml \
        -i "$GVENV/bin/python" -o "$WHEELS"
    "$GVENV/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps \
        --force-reinstall "$WHEELS"/geloc-*.whl
fi
echo "uptime before: $(uptime)" >&2

cargo build --release -p geloc-train --example bench_reader
BIN="$CARGO_TARGET_DIR/release/examples/bench_reader"
RUST_JSON=$("$BIN" "$DIR" "$SCENES" "$FRAMES" "$BATCH" "$ROUNDS")
ONE="OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 RAYON_NUM_THREADS=1"
DUST_JSON=$(env $ONE "$VENV/bin/python" scripts/bench_reader/dust3r_loader.py "$DIR/dust3r" 1000000 "$ROUNDS")

# geloc from Python, one rayon thread (per process), on the shards bench_reader built.
GELOC_JSON=$(env $ONE "$GVENV/bin/python" - "$DIR" "$BATCH" "$ROUNDS" <<'PY'
import json, multiprocessing as mp, os, sys, time
import numpy as np
import geloc

d, batch, rounds = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
manifest = os.path.join(d, "shards", "manifest.json")
stems = json.load(open(os.path.join(d, "dust3r", "pairs.json")))
keys = [(a.replace("__", "/"), b.replace("__", "/")) for a, b in stems]
reader = geloc.Reader(manifest)
ids = [(reader.find(a), reader.find(b)) for a, b in keys]
rng = np.random.default_rng(7)
order = [ids[i] for i in rng.permutation(len(ids))]
batches, pending = [], order
while pending:  # no view twice in a batch, as bench_reader (two decodes per pair)
    used, b, rest = set(), [], []
    for p in pending:
        if len(b) < batch and p[0] not in used and p[1] not in used:
            used.update(p); b.append(p)
        else:
            rest.append(p)
    batches.append(b); pending = rest

def median(v):
    v = sorted(v)
    return v[len(v) // 2] if len(v) % 2 else (v[len(v) // 2 - 1] + v[len(v) // 2]) / 2

class Pairs:
    """The bench's pair list as the plan interface PairDataset uses."""
    buckets = [384]
    def __init__(self, keys): self.keys = keys
    def __len__(self): return len(self.keys)
    def pair_keys(self, i):
        a, b = self.keys[i]
        ds, scene, _ = a.split("/", 2)
        return ds, scene, a, b

pair_index = {p: i for i, p in enumerate(ids)}
ds = geloc.PairDataset(geloc.Shards(manifest), Pairs(keys))
try:
    ds_u8 = geloc.PairDataset(geloc.Shards(manifest), Pairs(keys), img="uint8")
except TypeError:  # an older geloc without the uint8 image option
    ds_u8 = None
npairs = sum(len(b) for b in batches)

# The paths, each one epoch over `batches`. `rust_in_process` is the Rust batch reader into
# one reused PairBatch (geloc-train's bench_reader loop) run from this process by the same
# build, the reference of the ratios; the others deliver numpy arrays to Python.
paths = {}
if hasattr(geloc._geloc, "_rust_read_pairs_loop"):
    paths["rust_in_process"] = lambda: geloc._geloc._rust_read_pairs_loop(reader, batches, 384)
def read_pairs():
    for b in batches:
        reader.read_pairs(b, 384)
paths["py_read_pairs"] = read_pairs
if hasattr(reader, "read_view_batch"):
    def read_view_batch():
        for b in batches:
            reader.read_view_batch(b, 384)
    paths["py_read_view_batch"] = read_view_batch
if hasattr(ds, "__getitems__"):
    def getitems_collate():  # what a torch DataLoader with a batch sampler runs
        for b in batches:
            geloc.collate(ds.__getitems__([(pair_index[p], 384) for p in b]))
    paths["py_dataset_getitems_collate"] = getitems_collate
if ds_u8 is not None:
    def getitems_collate_u8():  # the same with uint8 (H, W, 3) images
        for b in batches:
            geloc.collate(ds_u8.__getitems__([(pair_index[p], 384) for p in b]))
    paths["py_dataset_getitems_collate_uint8"] = getitems_collate_u8
def items_collate():  # per-item __getitem__ + collate (DataLoader without __getitems__)
    for b in batches:
        geloc.collate([ds[(pair_index[p], 384)] for p in b])
paths["py_dataset_items_collate"] = items_collate

for f in paths.values():
    f()  # warm-up (page cache, buffer pool)
wall = {k: [] for k in paths}
cpu = {k: [] for k in paths}
for _ in range(rounds):  # interleaved: every path sees the same load drift
    for k, f in paths.items():
        t, c = time.perf_counter(), time.process_time()
        f()
        wall[k].append(npairs / (time.perf_counter() - t))
        cpu[k].append(npairs / max(time.process_time() - c, 1e-9))
out = {"py_pairs_per_epoch": npairs, "py_rounds": rounds,
       "py_rates_pairs_per_s_wall": {k: [round(x, 1) for x in v] for k, v in wall.items()},
       "py_rates_pairs_per_cpu_s": {k: [round(x, 1) for x in v] for k, v in cpu.items()},
       "py_median_pairs_per_s_wall": {k: round(median(v), 1) for k, v in wall.items()},
       "py_median_pairs_per_cpu_s": {k: round(median(v), 1) for k, v in cpu.items()},
       "py_loadavg_end": " ".join(open("/proc/loadavg").read().split()[:3])}

def rss_mb():
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0

def worker(args):
    w, workers, epochs = args
    mine = [b for i, b in enumerate(batches) if i % workers == w]
    local = geloc.PairDataset(geloc.Shards(manifest), Pairs(keys))
    first, ends = None, []
    for e in range(epochs):
        for j, b in enumerate(mine):
            if hasattr(local, "__getitems__"):  # the DataLoader path
                geloc.collate(local.__getitems__([(pair_index[p], 384) for p in b]))
            else:
                geloc.collate([local[(pair_index[p], 384)] for p in b])
            if first is None:
                first = rss_mb()
        ends.append(rss_mb())
    return first, ends

_ = ds[(0, 384)]  # the parent has opened its maps, as a trainer would
with mp.get_context("fork").Pool(2) as pool:
    res = pool.map(worker, [(w, 2, rounds) for w in range(2)])
out["worker_rss_first_batch_mb"] = [round(a, 1) for a, _ in res]
out["worker_rss_epoch_end_mb"] = [[round(x, 1) for x in e] for _, e in res]
out["worker_rss_growth_mb_max"] = round(max(e[-1] - a for a, e in res), 1)
out["worker_rss_growth_after_epoch1_mb_max"] = round(max(e[-1] - e[0] for _, e in res), 1)
out["worker_epochs"] = rounds

# Weighted RANSAC: 64 problems of the PnP benchmark's kind (1500 correspondences, 30 %
# outliers, informative weights, a prior a few degrees off).
def rotation(axis, deg):
    a = np.deg2rad(deg); x, y, z = np.asarray(axis, float) / np.linalg.norm(axis)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c + x*x*(1-c), x*y*(1-c) - z*s, x*z*(1-c) + y*s],
                     [y*x*(1-c) + z*s, c + y*y*(1-c), y*z*(1-c) - x*s],
                     [z*x*(1-c) - y*s, z*y*(1-c) + x*s, c + z*z*(1-c)]])
K = np.array([[450.0, 0, 255.5], [0, 450.0, 191.5], [0, 0, 1]])
probs = []
for i in range(64):
    r = np.random.default_rng(1000 + i)
    R = rotation(r.normal(size=3), r.uniform(5, 30)); t = r.normal(size=3) * 0.5
    n = 1500
    X = np.column_stack([r.uniform(-3, 3, n), r.uniform(-2, 2, n), r.uniform(4, 12, n)])
    x2 = X @ R.T + t
    px = x2[:, :2] / x2[:, 2:] * 450.0 + [255.5, 191.5] + r.normal(0, 0.5, (n, 2))
    bad = r.random(n) < 0.3
    px[bad] = r.uniform([0, 0], [512, 384], (bad.sum(), 2))
    logit = np.where(bad, -1.0, 1.0) + r.normal(0, 1, n)
    w = np.exp(logit); w /= w.sum()
    P = np.eye(4); P[:3, :3] = rotation(r.normal(size=3), 3.0) @ R; P[:3, 3] = t + r.normal(0, 0.05, 3)
    probs.append((X, px, w, P))
np.savez(os.path.join(d, "pnp64.npz"), X=np.stack([p[0] for p in probs]),
         px=np.stack([p[1] for p in probs]), w=np.stack([p[2] for p in probs]),
         P=np.stack([p[3] for p in probs]), K=K)
for mode in ("paper", "robust"):
    args = ([p[0] for p in probs], [p[1] for p in probs], [K] * 64, [p[2] for p in probs],
            [p[3] for p in probs])
    geloc.weighted_ransac_pnp(*args, mode=mode, seed=1)
    t = time.perf_counter()
    for _ in range(rounds):
        res = geloc.weighted_ransac_pnp(*args, mode=mode, seed=1)
    batch_s = (time.perf_counter() - t) / rounds
    t = time.perf_counter()
    for _ in range(rounds):
        single = [geloc.weighted_ransac_pnp(p[0], p[1], K, p[2], p[3], mode=mode,
                                            seed=geloc.problem_seed(1, i))
                  for i, p in enumerate(probs)]
    loop_s = (time.perf_counter() - t) / rounds
    assert all(np.array_equal(a.pose, b.pose) for a, b in zip(res, single))
    out[f"ransac_{mode}_batch64_ms_1thread"] = round(batch_s * 1e3, 2)
    out[f"ransac_{mode}_loop64_ms"] = round(loop_s * 1e3, 2)
    out[f"ransac_{mode}_solved"] = sum(r.success for r in res)
print(json.dumps(out))
PY
)

# The Rust reader again after the Python runs (the machine's load drifts): the table uses the
# mean of the two runs and prints both.
RUST_JSON2=$("$BIN" "$DIR/again" "$SCENES" "$FRAMES" "$BATCH" "$ROUNDS")

# The batches again with all cores (rayon default), for scale.
GELOC_ALL_JSON=$("$GVENV/bin/python" - "$DIR" <<'PY'
import json, os, sys, time
import numpy as np
import geloc
z = np.load(os.path.join(sys.argv[1], "pnp64.npz"))
args = (list(z["X"]), list(z["px"]), [z["K"]] * 64, list(z["w"]), list(z["P"]))
out = {}
for mode in ("paper", "robust"):
    geloc.weighted_ransac_pnp(*args, mode=mode, seed=1)
    t = time.perf_counter()
    geloc.weighted_ransac_pnp(*args, mode=mode, seed=1)
    out[f"ransac_{mode}_batch64_ms_all_threads"] = round((time.perf_counter() - t) * 1e3, 2)
print(json.dumps(out))
PY
)

PL_JSON=$(env $ONE "$PLVENV/bin/python" - "$DIR" <<'PY'
import json, os, sys, time
import numpy as np
import poselib
z = np.load(os.path.join(sys.argv[1], "pnp64.npz"))
X, px, K = z["X"], z["px"], z["K"]
cam = {"model": "PINHOLE", "width": 512, "height": 384,
       "params": [K[0, 0], K[1, 1], K[0, 2], K[1, 2]]}
assert "max_reproj_error" in poselib.RansacOptions()
out = {}
for name, opt in (("fixed50", {"max_reproj_error": 2.0, "max_iterations": 50, "min_iterations": 50}),
                  ("default", {"max_reproj_error": 2.0})):
    t = time.perf_counter()
    for i in range(64):
        opt["seed"] = i
        poselib.estimate_absolute_pose(px[i], X[i], cam, opt, {})
    out[f"poselib_{name}_loop64_ms"] = round((time.perf_counter() - t) * 1e3, 2)
out["poselib_version"] = poselib.__version__
print(json.dumps(out))
PY
)

echo "uptime after: $(uptime)" >&2
"$GVENV/bin/python" - "$RUST_JSON" "$DUST_JSON" "$GELOC_JSON" "$GELOC_ALL_JSON" "$PL_JSON" "$RUST_JSON2" <<'PY'
import json, sys
r, d, g, ga, pl, r2 = (json.loads(a) for a in sys.argv[1:7])
out = {**r, **d, **g, **ga, **pl}
out["bench_reader_runs_pairs_per_s_1thread"] = [r["reader_pairs_per_s_1thread"], r2["reader_pairs_per_s_1thread"]]
if "reader_pairs_per_cpu_s_1thread" in r:
    out["bench_reader_runs_pairs_per_cpu_s_1thread"] = [r["reader_pairs_per_cpu_s_1thread"], r2["reader_pairs_per_cpu_s_1thread"]]
print(json.dumps(out, indent=2))
cpu, wall = g["py_median_pairs_per_cpu_s"], g["py_median_pairs_per_s_wall"]
dust = d.get("python_pairs_per_cpu_s_1core")
dust_wall = d["python_pairs_per_s_1core"]
ref = "rust_in_process" if "rust_in_process" in cpu else None
names = {
    "rust_in_process": "Rust batch reader, in process (reused PairBatch; reference)",
    "py_read_pairs": "geloc.Reader.read_pairs",
    "py_read_view_batch": "geloc.Reader.read_view_batch (DUSt3R dtypes)",
    "py_dataset_getitems_collate": "PairDataset.__getitems__ + collate (DataLoader path)",
    "py_dataset_getitems_collate_uint8": "the same, `img=\"uint8\"` (H, W, 3) images",
    "py_dataset_items_collate": "PairDataset[i] per item + collate",
}
print(f"\n{g['py_rounds']} interleaved rounds of {g['py_pairs_per_epoch']} pairs, medians; "
      f"load average at the end {g['py_loadavg_end']}")
print("\n| path (512x384 pairs, 1 thread) | pairs/CPU-s | / Rust (CPU) | pairs/s wall | / Rust (wall) | / DUSt3R loader (CPU) |")
print("|---|---|---|---|---|---|")
for k, name in names.items():
    if k not in cpu:
        continue
    rc = f"{cpu[k] / cpu[ref]:.2f}x" if ref else "-"
    rw = f"{wall[k] / wall[ref]:.2f}x" if ref else "-"
    dd = f"{cpu[k] / dust:.1f}x" if dust else "-"
    print(f"| {name} | {cpu[k]:.1f} | {rc} | {wall[k]:.1f} | {rw} | {dd} |")
print(f"| DUSt3R-style Python loader ({d.get('python_io', 'pil')}, 1 core) | {dust if dust else '-'} | | {dust_wall} | | 1.0x |")
rr = out["bench_reader_runs_pairs_per_s_1thread"]
rc = out.get("bench_reader_runs_pairs_per_cpu_s_1thread")
print(f"\nbench_reader example (separate process, before / after): {rr[0]} / {rr[1]} pairs/s wall"
      + (f", {rc[0]} / {rc[1]} pairs/CPU-s" if rc else ""))
print(f"\nworker RSS growth over {g['worker_epochs']} epochs (2 fork workers): "
      f"max {g['worker_rss_growth_mb_max']} MB from the first batch (target < 50), "
      f"{g['worker_rss_growth_after_epoch1_mb_max']} MB after epoch 1; first batch "
      f"{g['worker_rss_first_batch_mb']} MB, per-epoch ends {g['worker_rss_epoch_end_mb']} MB")
print("\n| weighted RANSAC, 64 problems x 1500 corr. | ms |")
print("|---|---|")
for k in ("ransac_paper_batch64_ms_1thread", "ransac_paper_loop64_ms", "ransac_robust_batch64_ms_1thread",
          "ransac_robust_loop64_ms", "ransac_paper_batch64_ms_all_threads",
          "ransac_robust_batch64_ms_all_threads",
          "poselib_fixed50_loop64_ms", "poselib_default_loop64_ms"):
    print(f"| {k} | {out[k]} |")
PY
