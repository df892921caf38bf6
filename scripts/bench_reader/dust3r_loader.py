"""DUSt3R-style per-pair loader, the Python baseline of scripts/bench_reader.sh.

Reads the layout written by `cargo run --example bench_reader` (DIR/dust3r): per view a JPEG,
a 16-bit depth PNG (millimetres) and an npz with K and camera-to-world (this script writes the
npz files from cameras.json first, outside the timed loop). For every pair it does what a
DUSt3R-family dataset `__getitem__` does per view: open the JPEG, the depth PNG and the
npz, `_crop_resize_if_necessary` (principal-point crop, PIL LANCZOS resize to cover 512x384
with DUSt3R's `+ 1e-8` scale, centre crop; depth with NEAREST), unproject the full depth map
to camera-frame points (`depthmap_to_camera_coordinates`), then takes the stride-8 grid
(pixel 8c+4, 8r+4) and forms the ground-truth correspondences of view 1 in view 2 with the
stride-8 depth test (the same definition as the Rust reader). Prints pairs per second of one
process on one core (numpy threads pinned to 1 by the calling script): medians of `rounds`
rounds after a warm-up round, in wall time and in process CPU time.

`io` = cv2 (default, what DUSt3R does: `imread_cv2` for the JPEG and the depth PNG,
`cv2.resize` INTER_NEAREST for depth, PIL for the image crop/resize) or pil (PIL for all).

Usage: python dust3r_loader.py DIR [max_pairs] [rounds] [io]
"""

import json
import os
import sys
import time

import numpy as np
from PIL import Image

try:  # DUSt3R reads images and depth with OpenCV (imread_cv2) and resizes depth with it
    import cv2

    cv2.setNumThreads(1)
except ImportError:  # PIL-only variant still runs
    cv2 = None

RES = (512, 384)
IO = "cv2"  # set by main(): "cv2" (DUSt3R's choice) or "pil"


def write_npz(d):
    cams = json.load(open(os.path.join(d, "cameras.json")))
    for stem, c in cams.items():
        fx, fy, cx, cy = c["K"]
        K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], dtype=np.float32)
        pose = np.array(c["world_from_cam"], dtype=np.float32).reshape(4, 4)
        np.savez(os.path.join(d, stem + ".npz"), intrinsics=K, camera_pose=pose)


def crop_resize(img, depth, K, res=RES):
    """DUSt3R's _crop_resize_if_necessary (no augmentation), PIL + numpy."""
    W, H = img.size
    cx, cy = int(round(K[0, 2])), int(round(K[1, 2]))
    mx, my = min(cx, W - cx), min(cy, H - cy)
    l, t, r, b = cx - mx, cy - my, cx + mx, cy + my
    img = img.crop((l, t, r, b))
    depth = depth[t:b, l:r]
    K = K.copy()
    K[0, 2] -= l
    K[1, 2] -= t
    W, H = img.size
    tw, th = res if W >= H else res[::-1]
    s = max(tw / W, th / H) + 1e-8
    nw, nh = int(np.floor(W * s)), int(np.floor(H * s))
    img = img.resize((nw, nh), Image.LANCZOS if s < 1 else Image.BICUBIC)
    if IO == "cv2":  # cropping.rescale_image_depthmap
        depth = cv2.resize(depth, (nw, nh), fx=s, fy=s, interpolation=cv2.INTER_NEAREST)
    else:
        depth = np.asarray(Image.fromarray(depth).resize((nw, nh), Image.NEAREST))
    K[:2] *= s
    l, t = (nw - tw) // 2, (nh - th) // 2
    img = img.crop((l, t, l + tw, t + th))
    depth = depth[t:t + th, l:l + tw]
    K[0, 2] -= l
    K[1, 2] -= t
    return img, depth, K


def load_view(d, stem):
    if IO == "cv2":  # dust3r.utils.image.imread_cv2, then PIL as _crop_resize_if_necessary
        bgr = cv2.imread(os.path.join(d, stem + ".jpg"), cv2.IMREAD_COLOR)
        img = Image.fromarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
        raw = cv2.imread(os.path.join(d, stem + ".depth.png"), cv2.IMREAD_UNCHANGED)
    else:
        img = Image.open(os.path.join(d, stem + ".jpg")).convert("RGB")
        raw = np.asarray(Image.open(os.path.join(d, stem + ".depth.png")))
    depth = raw.astype(np.float32) / 1000.0
    cam = np.load(os.path.join(d, stem + ".npz"))
    K, pose = cam["intrinsics"], cam["camera_pose"]
    img, depth, K = crop_resize(img, depth, K)
    rgb = np.asarray(img)
    H, W = depth.shape
    u, v = np.meshgrid(np.arange(W, dtype=np.float32), np.arange(H, dtype=np.float32))
    z = depth
    pts = np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z], axis=-1)
    valid = z > 1e-3
    return rgb, pts, valid, K, pose


def correspondences(pts1, valid1, K2, pts2, valid2, c21, rel_tol=0.05):
    g1 = pts1[4::8, 4::8].reshape(-1, 3).astype(np.float64)
    v1 = valid1[4::8, 4::8].reshape(-1)
    x2 = g1 @ c21[:3, :3].T + c21[:3, 3]
    z = x2[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K2[0, 0] * x2[:, 0] / z + K2[0, 2]
        v = K2[1, 1] * x2[:, 1] / z + K2[1, 2]
    H, W = pts2.shape[:2]
    inside = v1 & (z > 0) & (u >= -0.5) & (u < W - 0.5) & (v >= -0.5) & (v < H - 0.5)
    # Outside points (NaN where z2 = 0) get pixel 0; `inside` masks them below.
    pu = np.clip(np.floor(np.where(inside, u, 0) + 0.5), 0, W - 1).astype(np.int64)
    pv = np.clip(np.floor(np.where(inside, v, 0) + 0.5), 0, H - 1).astype(np.int64)
    g2 = pts2[4::8, 4::8]
    gv2 = valid2[4::8, 4::8]
    r2, c2 = np.minimum(pv // 8, g2.shape[0] - 1), np.minimum(pu // 8, g2.shape[1] - 1)
    d = g2[r2, c2, 2]
    ok = inside & gv2[r2, c2] & (np.abs(z - d) <= rel_tol * d)
    return np.stack([u, v], -1), inside, ok


def median(v):
    v = sorted(v)
    n = len(v)
    return v[n // 2] if n % 2 else (v[n // 2 - 1] + v[n // 2]) / 2


def timed(rounds, f):
    """Median (wall, CPU) rates of `rounds` runs of f (which returns how many pairs it did).

    CPU = process_time (user + system of this process): the per-core rate under load."""
    wall, cpu = [], []
    for _ in range(rounds):
        t, c = time.perf_counter(), time.process_time()
        n = f()
        wall.append(n / (time.perf_counter() - t))
        cpu.append(n / max(time.process_time() - c, 1e-9))
    return median(wall), median(cpu)


def main():
    d = sys.argv[1]
    max_pairs = int(sys.argv[2]) if len(sys.argv) > 2 else 10**9
    rounds = int(sys.argv[3]) if len(sys.argv) > 3 else 3
    global IO
    IO = sys.argv[4] if len(sys.argv) > 4 else ("cv2" if cv2 is not None else "pil")
    if IO not in ("cv2", "pil") or (IO == "cv2" and cv2 is None):
        sys.exit(f"io {IO!r}: expected cv2 (needs opencv-python-headless) or pil")
    write_npz(d)
    pairs = json.load(open(os.path.join(d, "pairs.json")))[:max_pairs]
    total = [0]

    def loader():
        for a, b in pairs:
            rgb1, p1, v1, K1, w1 = load_view(d, a)
            rgb2, p2, v2, K2, w2 = load_view(d, b)
            c21 = np.linalg.inv(w2.astype(np.float64)) @ w1.astype(np.float64)
            c12 = np.linalg.inv(c21)
            _, _, ok = correspondences(p1, v1, K2, p2, v2, c21)
            total[0] += int(ok.sum()) + int(c12[0, 0] > 2)
        return len(pairs)

    # Diagnostic, not the baseline: PIL (libjpeg-turbo) decoding only the two JPEGs of each
    # pair, to compare its decoder with the Rust reader's on the same files.
    def decode_only():
        for a, b in pairs:
            for stem in (a, b):
                with open(os.path.join(d, stem + ".jpg"), "rb") as f:
                    total[0] += int(np.asarray(Image.open(f).convert("RGB"))[100, 100, 0])
        return len(pairs)

    loader()  # warm-up (page cache, imports)
    py = timed(rounds, loader)
    pil = timed(rounds, decode_only)
    print(json.dumps({"python_io": IO, "python_pairs": len(pairs), "python_rounds": rounds,
                      "python_pairs_per_s_1core": round(py[0], 2),
                      "python_pairs_per_cpu_s_1core": round(py[1], 2),
                      "pil_jpeg_decode_only_pairs_per_cpu_s_1core": round(pil[1], 2),
                      "python_loadavg_end": " ".join(open("/proc/loadavg").read().split()[:3]),
                      "checksum": total[0]}))


if __name__ == "__main__":
    main()
