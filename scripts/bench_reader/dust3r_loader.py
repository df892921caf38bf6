"""DUSt3R-style per-pair loader, the Python baseline of scripts/bench_reader.sh.

Reads the layout written by `cargo run --example bench_reader` (DIR/dust3r): per view a JPEG,
a 16-bit depth PNG (millimetres) and an npz with K and camera-to-world (this script writes the
npz files from cameras.json first, outside the timed loop). For every pair it does what a
DUSt3R-family dataset `__getitem__` does per view: open the JPEG (PIL), the depth PNG and the
npz, `_crop_resize_if_necessary` (principal-point crop, PIL LANCZOS resize to cover 512x384
with DUSt3R's `+ 1e-8` scale, centre crop; depth with NEAREST), unproject the full depth map
to camera-frame points (`depthmap_to_camera_coordinates`), then takes the stride-8 grid
(pixel 8c+4, 8r+4) and forms the ground-truth correspondences of view 1 in view 2 with the
stride-8 depth test (the same definition as the Rust reader). Prints pairs per second of one
process on one core (numpy threads pinned to 1 by the calling script).

Usage: python dust3r_loader.py DIR [max_pairs] [rounds]
"""

import json
import os
import sys
import time

import numpy as np
from PIL import Image

RES = (512, 384)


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
    depth = np.asarray(Image.fromarray(depth).resize((nw, nh), Image.NEAREST))
    K[:2] *= s
    l, t = (nw - tw) // 2, (nh - th) // 2
    img = img.crop((l, t, l + tw, t + th))
    depth = depth[t:t + th, l:l + tw]
    K[0, 2] -= l
    K[1, 2] -= t
    return img, depth, K


def load_view(d, stem):
    img = Image.open(os.path.join(d, stem + ".jpg")).convert("RGB")
    depth = np.asarray(Image.open(os.path.join(d, stem + ".depth.png"))).astype(np.float32) / 1000.0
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


def main():
    d = sys.argv[1]
    max_pairs = int(sys.argv[2]) if len(sys.argv) > 2 else 10**9
    rounds = int(sys.argv[3]) if len(sys.argv) > 3 else 1
    write_npz(d)
    pairs = json.load(open(os.path.join(d, "pairs.json")))[:max_pairs]
    total = 0
    t = time.perf_counter()
    for _ in range(rounds):
        for a, b in pairs:
            rgb1, p1, v1, K1, w1 = load_view(d, a)
            rgb2, p2, v2, K2, w2 = load_view(d, b)
            c21 = np.linalg.inv(w2.astype(np.float64)) @ w1.astype(np.float64)
            c12 = np.linalg.inv(c21)
            _, _, ok = correspondences(p1, v1, K2, p2, v2, c21)
            total += int(ok.sum()) + int(c12[0, 0] > 2)
    dt = time.perf_counter() - t
    n = len(pairs) * rounds
    # Diagnostic, not the baseline: PIL (libjpeg-turbo) decoding only the two JPEGs of each
    # pair, to compare its decoder with the Rust reader's on the same files.
    t = time.perf_counter()
    for _ in range(rounds):
        for a, b in pairs:
            for stem in (a, b):
                with open(os.path.join(d, stem + ".jpg"), "rb") as f:
                    total += int(np.asarray(Image.open(f).convert("RGB"))[100, 100, 0])
    pil = n / (time.perf_counter() - t)
    print(json.dumps({"python_pairs": n, "python_pairs_per_s_1core": round(n / dt, 2),
                      "pil_jpeg_decode_only_pairs_per_s_1core": round(pil, 2), "checksum": total}))


if __name__ == "__main__":
    main()
