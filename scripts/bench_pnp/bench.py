#!/usr/bin/env python3
"""Benchmark `geloc pnp` (robust and paper modes) against the PnP anchors on the same problems.

The problems and the anchor methods come from the shared harness (shared/bench/pnp: gen.py is
the PNPB generator/reader, run_anchors.py holds the OpenCV / PoseLib / NumPy-reference
runners); they are imported from --shared, never copied or written to.

Timing: geloc times are the wall time of each solve measured inside the Rust process
(`time_us` column of `geloc pnp`; no Python, no file parsing). Anchor times are the wall time
of the Python call (so they include binding and array conversion overhead), as in
run_anchors.py. Both single-threaded. The process wall time of `geloc pnp` divided by the
number of problems (which includes reading the PNPB file) is printed as well.
"""
from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import csv
import math
import subprocess
import sys
import time

import numpy as np

SUCC_ROT, SUCC_T = 5.0, 0.10
DEFAULT_ANCHORS = "poselib_50,poselib_50_prior,cv_magsac_50,poselib_50_prosac,ref_paper"


def load_geloc_csv(path):
    rows = {}
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            rows[int(r["seed"])] = r
    return rows


def geloc_pose(row):
    if row["status"] != "solved":
        return None, None
    R = np.array([float(row[f"r{a}{b}"]) for a in range(3) for b in range(3)]).reshape(3, 3)
    t = np.array([float(row[f"t{i}"]) for i in range(3)])
    return R, t


def summarize(errs, times):
    rot = np.array([e[0] for e in errs])
    tdir = np.array([e[1] for e in errs])
    cerr = np.array([e[3] for e in errs])
    succ = (rot < SUCC_ROT) & (cerr < SUCC_T)
    return {"succ": float(succ.mean()), "rot_med": float(np.median(rot)),
            "tdir_med": float(np.median(tdir)), "time_med_us": float(np.median(times))}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--shared", required=True, help="path of the shared directory")
    ap.add_argument("--geloc", required=True, help="path of the release geloc binary")
    ap.add_argument("--data", required=True, help="PNPB directory (generated if missing)")
    ap.add_argument("--out", required=True, help="output directory (CSV files, results.md)")
    ap.add_argument("--n", type=int, default=200, help="problems per setting")
    ap.add_argument("--seed", type=int, default=2024, help="base seed of gen.py")
    ap.add_argument("--outliers", default="0,0.3,0.6,0.8")
    ap.add_argument("--weights", default="uniform,informative")
    ap.add_argument("--anchors", default=DEFAULT_ANCHORS,
                    help="comma-separated run_anchors.py method names")
    args = ap.parse_args(argv)

    sys.path.insert(0, os.path.join(args.shared, "bench", "pnp"))
    import gen  # noqa: E402  (shared PNPB generator / reader)
    import run_anchors as ra  # noqa: E402  (shared anchor runners)

    os.makedirs(args.out, exist_ok=True)
    anchors = ra.build_methods([s for s in args.anchors.split(",") if s])
    settings = [(float(f), m) for f in args.outliers.split(",") for m in args.weights.split(",")]
    summary = {}
    for fr, mode in settings:
        setting = f"o{int(round(fr * 100)):02d}_{mode}"
        path = gen.set_filename(args.data, fr, mode)
        if not os.path.exists(path):
            os.makedirs(args.data, exist_ok=True)
            gen.main(["--out", args.data, "--n", str(args.n), "--seed", str(args.seed),
                      "--outliers", str(fr), "--weights", mode])
        probs = gen.read_problems(path)[: args.n]
        if len(probs) < args.n:
            sys.exit(f"{path} has {len(probs)} problems, fewer than --n {args.n}")
        # geloc_robust_noprior: the ablation without the prior hypothesis (like PoseLib-50,
        # which gets no prior); geloc_robust uses P_reg as PoseLib-50-prior does.
        for mname, mode_arg, extra in (("robust", "robust", []), ("paper", "paper", []),
                                       ("robust_noprior", "robust", ["--no-prior-hypothesis"])):
            out_csv = os.path.join(args.out, f"geloc_{mname}_{setting}.csv")
            t0 = time.perf_counter()
            subprocess.run([args.geloc, "pnp", "--input", path, "--mode", mode_arg,
                            "--threads", "1", "--out", out_csv] + extra, check=True,
                           stderr=subprocess.DEVNULL)
            wall = time.perf_counter() - t0
            rows = load_geloc_csv(out_csv)
            errs, times = [], []
            for p in probs:
                r = rows[int(p["seed"])]
                R, t = geloc_pose(r)
                errs.append(ra.pose_errors(R, t, p["R_gt"], p["t_gt"]))
                times.append(float(r["time_us"]))
            s = summarize(errs, times)
            s["proc_us"] = wall * 1e6 / max(1, len(rows))
            summary[(setting, f"geloc_{mname}")] = s
        for p in probs:
            p["_plcam"] = ra._poselib_cam(p)
            for key in ("X1", "x2"):
                p[key] = np.ascontiguousarray(p[key], dtype=np.float64)
        for name, fn in anchors.items():
            fn(probs[0])  # warm-up
            errs, times = [], []
            for p in probs:
                t0 = time.perf_counter_ns()
                R, t, _ = fn(p)
                times.append((time.perf_counter_ns() - t0) / 1e3)
                errs.append(ra.pose_errors(R, t, p["R_gt"], p["t_gt"]))
            summary[(setting, name)] = summarize(errs, times)
        print(f"done {setting}", file=sys.stderr, flush=True)

    methods = ["geloc_robust", "geloc_robust_noprior", "geloc_paper"] + list(anchors)
    set_names = [f"o{int(round(fr * 100)):02d}_{m}" for fr, m in settings]
    lines = [f"N = {args.n} problems per setting, 2 px, 50 iterations, 1 thread. "
             "Success = rotation < 5 deg and camera-centre error < 10 cm. geloc times: per "
             "solve inside Rust; anchor times: Python call incl. binding overhead.\n"]
    for s in set_names:
        base = summary.get((s, "poselib_50"), {}).get("time_med_us", math.nan)
        lines.append(f"\n### {s}\n")
        lines.append("| method | success % | median rot (deg) | median t-dir (deg) | "
                     "median time (us) | time / PoseLib-50 |")
        lines.append("|---|---|---|---|---|---|")
        for m in methods:
            v = summary.get((s, m))
            if v is None:
                continue
            extra = f" (process {v['proc_us']:.0f})" if "proc_us" in v else ""
            lines.append(f"| {m} | {v['succ'] * 100:.1f} | {v['rot_med']:.4f} | "
                         f"{v['tdir_med']:.4f} | {v['time_med_us']:.0f}{extra} | "
                         f"{v['time_med_us'] / base:.3f} |")
    md = "\n".join(lines) + "\n"
    with open(os.path.join(args.out, "results.md"), "w") as f:
        f.write(md)
    with open(os.path.join(args.out, "summary.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["setting", "method", "succ", "rot_med", "tdir_med", "time_med_us"])
        for (s, m), v in sorted(summary.items()):
            w.writerow([s, m, v["succ"], v["rot_med"], v["tdir_med"], v["time_med_us"]])
    print(md)


if __name__ == "__main__":
    sys.exit(main())
