//! Waymo Open Dataset v1 (perception) writer: `<out>/training/<segment>.tfrecord`, one
//! TFRecord record per time step holding a `Frame` proto (datasets.md §5.1; field numbers
//! from waymo-open-dataset `dataset.proto`), encoded by [`super::waymo_pb`].
//!
//! Each frame carries the segment `Context` (five `CameraCalibration`s, two
//! `LaserCalibration`s), `timestamp_micros`, `pose` (vehicle→global at the lidar sweep), five
//! `CameraImage`s (JPEG, per-image vehicle→global `pose`, timing) and two `Laser`s with
//! zlib-compressed `MatrixFloat` range images `[H, W, 4]` (range m, intensity, elongation,
//! no-label-zone; range −1 = no return) for both returns. The TOP lidar
//! ([`top_shape`]) has 64 explicit, non-uniform `beam_inclinations` and a per-pixel pose image `[H, W, 6]` (roll, pitch, yaw,
//! x, y, z; vehicle→global, rotation `Rz(yaw) Ry(pitch) Rx(roll)`) that moves during the
//! sweep; the FRONT lidar uses the uniform `[min, max]` inclinations and `Frame.pose`.
//!
//! Forward conversions done here (from the Waymo documentation, not from geloc code):
//! * camera axes: Waymo x forward, y left, z up; `world_from_waymo_cam = world_from_cam *
//!   A` with `A = [[0,-1,0],[0,0,-1],[1,0,0]]` (OpenCV coordinates of a Waymo-axes vector);
//! * intrinsics: `c_u = cx + 0.5`, `c_v = cy + 0.5` (Waymo pixel 0 = left edge of the first
//!   pixel); `f_u = fx`, `f_v = fy`;
//! * range-image geometry (Waymo `range_image_utils`): column `j` of `W` has azimuth
//!   `((W - j - 0.5) / W * 2 - 1) π - atan2(E[1][0], E[0][0])`, row `i` of `H` the
//!   inclination `incl[H - 1 - i]` (`incl` ascending; uniform ones are
//!   `min + (k + 0.5) / H (max - min)`); the sensor-frame ray `(cos az cos inc, sin az cos inc,
//!   sin inc)` goes to the vehicle by the lidar extrinsic `E` and to the world by the pixel's
//!   vehicle pose. Ranges are cast exactly from those (f32-rounded) poses in the synthetic
//!   scene.
//!
//! The vehicle of time step `s` sits on the ground under the front camera facing its yaw;
//! extrinsics are taken at step 0 and each `CameraImage.pose` is the vehicle pose that makes
//! `pose * extrinsic` the camera's exact pose (the rig is rigid, so this equals the step's
//! vehicle pose up to rounding). The lidar sweep is centred 0.25 m ahead of the cameras'
//! vehicle pose, so mixing up `Frame.pose` and `CameraImage.pose` shows as depth errors.
//! Odd-numbered segments carry lens distortion: their JPEGs are the pinhole render warped
//! through the OpenCV model `[k1, k2, p1, p2, k3]`; even ones have zero distortion. Renders
//! are global-shutter (`rolling_shutter_direction = GLOBAL_SHUTTER`). Ground truth:
//! `_geloc_ground_truth/<scene key>.json` (K pixel-centre, `world_from_cam`, the exact dense
//! depth of the pinhole render per frame) and, for distorted segments, the pinhole render as
//! [`pinhole_png_path`].

use std::io::Write;
use std::path::{Path, PathBuf};

use geloc_synth::{Frame as SynthFrame, Rig, Scene, SceneSpec};
use nalgebra::{Matrix3, Matrix4, Point3, Vector3};

use super::common::{
    jpeg_rgb, k4, m4, png_rgb, scene_key, scene_seed, write, write_gt_depth, write_gt_scene,
    GtFrame, GtScene, GROUND_TRUTH_DIR,
};
use super::waymo_pb::{push_record, Msg};
use crate::{Layout, LayoutError, LayoutSpec, WriteSummary};

/// The Waymo writer.
#[derive(Debug, Clone, Copy, Default)]
pub struct Waymo;

/// Cameras per frame (FRONT, FRONT_LEFT, FRONT_RIGHT, SIDE_LEFT, SIDE_RIGHT = 1..=5, the
/// order of the Drive rig's cameras).
pub const CAMERAS: usize = 5;
/// TOP lidar beams (range image rows), as Waymo's.
pub const TOP_ROWS: usize = 64;

/// Columns of the release's TOP lidar range images.
pub const TOP_COLUMNS: usize = 2650;

/// TOP lidar range image rows and columns for camera images `width` pixels wide: Waymo's 64
/// beams, and its [`TOP_COLUMNS`] scaled from DUSt3R's 512-pixel processed width
/// (`ceil(2650 width / 512)`, at least 360), so that images up to DUSt3R's size get as many
/// lidar points per image pixel as DUSt3R's Waymo data; wider images (the release's cameras
/// are 1920 pixels wide) get the release's 2650 columns, as a real segment has, and no more.
pub fn top_shape(width: usize) -> (usize, usize) {
    (TOP_ROWS, (TOP_COLUMNS * width).div_ceil(512).clamp(360, TOP_COLUMNS))
}
/// FRONT lidar range image rows and columns.
pub const FRONT_SHAPE: (usize, usize) = (16, 240);
/// Maximum ranges (m) of the TOP and FRONT lidars.
pub const MAX_RANGE: (f64, f64) = (75.0, 20.0);
/// Distortion `[k1, k2, p1, p2, k3]` of odd-numbered segments.
pub const DISTORTION: [f64; 5] = [-0.3, 0.1, 0.001, -0.0008, 0.0];
/// How far (m, along the vehicle's forward axis) the lidar sweep centre is ahead of the
/// cameras' vehicle pose.
pub const LIDAR_LEAD: f64 = 0.25;

/// Segment name of scene `k` (the `.tfrecord` file stem).
pub fn segment_name(k: usize) -> String {
    format!("segment-{:019}_000_000_000_000_with_camera_labels", 1_000_000 + k)
}

/// Scene id the adapter gives scene `k`.
pub fn scene_id(k: usize) -> String {
    format!("training/{}", segment_name(k))
}

/// Number of Waymo frames (time steps) for a spec: `ceil(frames / 5)`, at least 1.
pub fn steps(spec: &LayoutSpec) -> usize {
    spec.frames.div_ceil(CAMERAS).max(1)
}

/// The synthetic scene spec of scene `k` (synth frame `5 s + c` = step `s`, camera `c`).
pub fn scene_spec(spec: &LayoutSpec, k: usize) -> SceneSpec {
    let (w, h) = (spec.width.unwrap_or(192), spec.height.unwrap_or(128));
    SceneSpec::new(Rig::Drive, steps(spec) * CAMERAS, w, h, scene_seed(spec.seed, k))
}

/// Frame id of step `s`, camera index `c` (0-based): DUSt3R's `{frame:05d}_{camera name}`.
pub fn frame_id(s: usize, c: usize) -> String {
    format!("{s:05}_{}", c + 1)
}

/// Where the pinhole (undistorted) render of a frame of a distorted segment `k` is written:
/// `<out>/_geloc_ground_truth/<scene key>/<frame id>_pinhole.png`.
pub fn pinhole_png_path(out: &Path, k: usize, frame_id: &str) -> PathBuf {
    out.join(GROUND_TRUTH_DIR).join(scene_key(&scene_id(k))).join(format!("{frame_id}_pinhole.png"))
}

/// `A`: OpenCV coordinates of a Waymo-camera-axes vector.
fn opencv_from_waymo() -> Matrix3<f64> {
    Matrix3::new(0.0, -1.0, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0)
}

fn rz(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

fn ry(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

fn rigid(r: &Matrix3<f64>, t: &Vector3<f64>) -> Matrix4<f64> {
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(r);
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(t);
    m
}

/// Inverse of a rigid 4x4 (`[R^T | -R^T t]`).
fn rigid_inv(m: &Matrix4<f64>) -> Matrix4<f64> {
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into();
    let t: Vector3<f64> = m.fixed_view::<3, 1>(0, 3).into();
    rigid(&r.transpose(), &(-(r.transpose() * t)))
}

fn row_major(m: &Matrix4<f64>) -> Vec<f64> {
    (0..16).map(|i| m[(i / 4, i % 4)]).collect()
}

fn transform_msg(m: &Matrix4<f64>) -> Msg {
    let mut t = Msg::new();
    t.doubles(1, &row_major(m));
    t
}

/// Camera pose with Waymo camera axes (`world_from_cam * A`).
fn waymo_cam_pose(f: &SynthFrame) -> Matrix4<f64> {
    let p = f.world_from_cam.matrix4();
    let r: Matrix3<f64> = p.fixed_view::<3, 3>(0, 0).into();
    let t: Vector3<f64> = p.fixed_view::<3, 1>(0, 3).into();
    rigid(&(r * opencv_from_waymo()), &t)
}

/// The vehicle at a time step: on the ground below the front camera, 1.5 m behind it,
/// facing the camera's yaw. Returns (pose, yaw).
fn vehicle_pose(front: &SynthFrame) -> (Matrix4<f64>, f64) {
    let p = front.world_from_cam.matrix4();
    let fwd = Vector3::new(p[(0, 2)], p[(1, 2)], p[(2, 2)]);
    let yaw = fwd.y.atan2(fwd.x);
    let t = Vector3::new(p[(0, 3)] - 1.5 * yaw.cos(), p[(1, 3)] - 1.5 * yaw.sin(), 0.0);
    (rigid(&rz(yaw), &t), yaw)
}

/// One lidar's calibration and range-image geometry.
struct Lidar {
    name: i64,
    shape: (usize, usize),
    max_range: f64,
    /// Inclinations, ascending (row `i` uses `incl[H - 1 - i]`).
    incl: Vec<f64>,
    /// Whether the calibration lists them (else only min/max are written).
    explicit: bool,
    extrinsic: Matrix4<f64>,
    /// Whether it has a per-pixel pose image (rolling sweep).
    pixel_pose: bool,
}

fn lidars(width: usize) -> [Lidar; 2] {
    let top = top_shape(width);
    let h = top.0;
    let top_incl: Vec<f64> =
        (0..h).map(|k| -0.31 + 0.35 * (k as f64 / (h - 1) as f64).powf(1.3)).collect();
    let (fh, _) = FRONT_SHAPE;
    let (lo, hi) = (-0.6f64, 0.5f64);
    let front_incl: Vec<f64> =
        (0..fh).map(|k| lo + (k as f64 + 0.5) / fh as f64 * (hi - lo)).collect();
    [
        Lidar {
            name: 1,
            shape: top,
            max_range: MAX_RANGE.0,
            incl: top_incl,
            explicit: true,
            extrinsic: rigid(&rz(0.1), &Vector3::new(1.2, 0.0, 2.3)),
            pixel_pose: true,
        },
        Lidar {
            name: 2,
            shape: FRONT_SHAPE,
            max_range: MAX_RANGE.1,
            incl: front_incl,
            explicit: false,
            extrinsic: rigid(&(rz(-0.05) * ry(0.02)), &Vector3::new(3.0, 0.0, 0.7)),
            pixel_pose: false,
        },
    ]
}

fn lidar_calibration(l: &Lidar) -> Msg {
    let mut m = Msg::new();
    m.int(1, l.name);
    if l.explicit {
        m.doubles(2, &l.incl);
    }
    let (lo, hi) = (l.incl[0], l.incl[l.incl.len() - 1]);
    if l.explicit {
        m.double(3, lo).double(4, hi);
    } else {
        // Uniform beams: recover the [min, max] whose cell centres are `incl`.
        let step = (hi - lo) / (l.incl.len() - 1).max(1) as f64;
        m.double(3, lo - step / 2.0).double(4, hi + step / 2.0);
    }
    m.msg(5, &transform_msg(&l.extrinsic));
    m
}

fn zlib(bytes: &[u8]) -> Result<Vec<u8>, LayoutError> {
    let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::new(6));
    let enc = |e: std::io::Error| LayoutError::Encode { what: "zlib", detail: e.to_string() };
    z.write_all(bytes).map_err(enc)?;
    z.finish().map_err(enc)
}

fn matrix_float(data: &[f32], dims: &[i64]) -> Result<Vec<u8>, LayoutError> {
    let mut shape = Msg::new();
    shape.ints(1, dims);
    let mut m = Msg::new();
    m.packed_floats(1, data).msg(2, &shape);
    zlib(&m.finish())
}

/// The per-column vehicle pose of a sweep: moving from `lead - 0.25` to `lead + 0.25` m and
/// turning by 0.01 rad, as f32 `[roll, pitch, yaw, x, y, z]`, and its exact f64 matrix.
fn sweep_pose(vehicle: &Matrix4<f64>, yaw: f64, frac: f64) -> ([f32; 6], Matrix4<f64>) {
    let ahead = LIDAR_LEAD + 0.5 * (frac - 0.5);
    let dy = 0.01 * (frac - 0.5);
    let t = vehicle.fixed_view::<3, 1>(0, 3) + Vector3::new(yaw.cos(), yaw.sin(), 0.0) * ahead;
    let v = [0.0f32, 0.0, (yaw + dy) as f32, t.x as f32, t.y as f32, t.z as f32];
    // roll = pitch = 0: R = Rz(yaw).
    let m = rigid(
        &rz(f64::from(v[2])),
        &Vector3::new(f64::from(v[3]), f64::from(v[4]), f64::from(v[5])),
    );
    (v, m)
}

/// Casts lidar `l` from `frame_pose` (or its per-column sweep poses) and returns the laser
/// message.
fn laser_msg(
    l: &Lidar,
    scene: &Scene,
    vehicle: &Matrix4<f64>,
    yaw: f64,
    frame_pose: &Matrix4<f64>,
) -> Result<Msg, LayoutError> {
    let (h, w) = l.shape;
    let az_corr = l.extrinsic[(1, 0)].atan2(l.extrinsic[(0, 0)]);
    let er: Matrix3<f64> = l.extrinsic.fixed_view::<3, 3>(0, 0).into();
    let et = Point3::from(Vector3::from(l.extrinsic.fixed_view::<3, 1>(0, 3)));
    let mut r1 = Vec::with_capacity(h * w * 4);
    let mut r2 = Vec::with_capacity(h * w * 4);
    let mut poses = Vec::with_capacity(if l.pixel_pose { h * w * 6 } else { 0 });
    let col_poses: Vec<([f32; 6], Matrix4<f64>)> =
        (0..w).map(|j| sweep_pose(vehicle, yaw, j as f64 / (w - 1).max(1) as f64)).collect();
    for i in 0..h {
        let inc = l.incl[h - 1 - i];
        for (j, (pv, pm)) in col_poses.iter().enumerate() {
            let az = ((w - j) as f64 - 0.5) / w as f64 * 2.0 * std::f64::consts::PI
                - std::f64::consts::PI
                - az_corr;
            let d_s = Vector3::new(az.cos() * inc.cos(), az.sin() * inc.cos(), inc.sin());
            let pose = if l.pixel_pose { pm } else { frame_pose };
            let pr: Matrix3<f64> = pose.fixed_view::<3, 3>(0, 0).into();
            let pt: Vector3<f64> = pose.fixed_view::<3, 1>(0, 3).into();
            let origin = Point3::from(pr * et.coords + pt);
            let dir = pr * (er * d_s);
            let ray = geloc_synth::primitives::Ray { origin, dir };
            let range = scene
                .cast(&ray)
                .filter(|s| !s.in_hole && s.hit.t < l.max_range)
                .map(|s| s.hit.t as f32);
            r1.extend_from_slice(&[range.unwrap_or(-1.0), 0.4, 0.0, -1.0]);
            // A decoy second return on every 7th cell: using it would give wrong depth.
            let second = range.filter(|_| (i * w + j) % 7 == 0).map(|r| r + 3.0);
            r2.extend_from_slice(&[second.unwrap_or(-1.0), 0.1, 0.0, -1.0]);
            if l.pixel_pose {
                poses.extend_from_slice(pv);
            }
        }
    }
    let dims = [h as i64, w as i64, 4];
    let mut ri1 = Msg::new();
    ri1.bytes(2, &matrix_float(&r1, &dims)?);
    if l.pixel_pose {
        ri1.bytes(4, &matrix_float(&poses, &[h as i64, w as i64, 6])?);
    }
    let mut ri2 = Msg::new();
    ri2.bytes(2, &matrix_float(&r2, &dims)?);
    let mut m = Msg::new();
    m.int(1, l.name).msg(2, &ri1).msg(3, &ri2);
    Ok(m)
}

/// Forward OpenCV distortion of normalised coordinates.
fn distort(d: &[f64; 5], x: f64, y: f64) -> (f64, f64) {
    let [k1, k2, p1, p2, k3] = *d;
    let r2 = x * x + y * y;
    let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
    (
        x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
        y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
    )
}

/// The distorted image of a pinhole render: pixel (u, v) of the output shows the render at
/// the undistorted position (fixed-point inversion of [`distort`], bilinear sampling).
fn distort_image(f: &SynthFrame, d: &[f64; 5]) -> Vec<u8> {
    let k = &f.intrinsics;
    let (w, h) = (f.width, f.height);
    let mut out = vec![0u8; w * h * 3];
    for v in 0..h {
        for u in 0..w {
            let (xd, yd) = ((u as f64 - k.cx) / k.fx, (v as f64 - k.cy) / k.fy);
            let (mut x, mut y) = (xd, yd);
            for _ in 0..30 {
                let (dx, dy) = distort(d, x, y);
                x -= dx - xd;
                y -= dy - yd;
            }
            let (su, sv) = (k.fx * x + k.cx, k.fy * y + k.cy);
            let (u0, v0) = (su.floor(), sv.floor());
            if u0 < 0.0 || v0 < 0.0 || u0 + 1.0 >= w as f64 || v0 + 1.0 >= h as f64 {
                continue;
            }
            let (a, b) = (su - u0, sv - v0);
            let (iu, iv) = (u0 as usize, v0 as usize);
            for c in 0..3 {
                let px = |uu: usize, vv: usize| f64::from(f.rgb[3 * (vv * w + uu) + c]);
                let val = (1.0 - a) * (1.0 - b) * px(iu, iv)
                    + a * (1.0 - b) * px(iu + 1, iv)
                    + (1.0 - a) * b * px(iu, iv + 1)
                    + a * b * px(iu + 1, iv + 1);
                out[3 * (v * w + u) + c] = val.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    out
}

/// Writes one segment; returns the number of Waymo frames.
fn write_segment(spec: &LayoutSpec, k: usize, out: &Path) -> Result<usize, LayoutError> {
    let sspec = scene_spec(spec, k);
    let scene = Scene::generate(&sspec)?;
    let frames = scene.render_all()?;
    let n_steps = frames.len() / CAMERAS;
    let distortion = if k % 2 == 1 { DISTORTION } else { [0.0; 5] };
    let lidars = lidars(frames[0].width);
    let (v0, _) = vehicle_pose(&frames[0]);
    let v0_inv = rigid_inv(&v0);
    let extrinsics: Vec<Matrix4<f64>> =
        (0..CAMERAS).map(|c| v0_inv * waymo_cam_pose(&frames[c])).collect();
    let mut ctx = Msg::new();
    ctx.bytes(1, segment_name(k).as_bytes());
    for (c, e) in extrinsics.iter().enumerate() {
        let f = &frames[c];
        let kk = &f.intrinsics;
        let intr = [
            kk.fx,
            kk.fy,
            kk.cx + 0.5,
            kk.cy + 0.5,
            distortion[0],
            distortion[1],
            distortion[2],
            distortion[3],
            distortion[4],
        ];
        let mut cal = Msg::new();
        cal.int(1, c as i64 + 1)
            .doubles(2, &intr)
            .msg(3, &transform_msg(e))
            .int(4, f.width as i64)
            .int(5, f.height as i64)
            .int(6, 5);
        ctx.msg(2, &cal);
    }
    for l in &lidars {
        ctx.msg(3, &lidar_calibration(l));
    }
    let scene_name = scene_id(k);
    let mut gt =
        GtScene { dataset: "waymo", scene: scene_name.clone(), metric: true, frames: vec![] };
    let mut file = Vec::new();
    for s in 0..n_steps {
        let t0 = 1_550_000_000.0 + 0.1 * s as f64;
        let (vehicle, yaw) = vehicle_pose(&frames[s * CAMERAS]);
        let lead = Vector3::new(yaw.cos(), yaw.sin(), 0.0) * LIDAR_LEAD;
        let frame_pose = rigid(&rz(yaw), &(vehicle.fixed_view::<3, 1>(0, 3) + lead));
        let mut fm = Msg::new();
        fm.msg(1, &ctx).int(2, (t0 * 1e6).round() as i64).msg(3, &transform_msg(&frame_pose));
        for (c, e) in extrinsics.iter().enumerate() {
            let f = &frames[s * CAMERAS + c];
            let pose = waymo_cam_pose(f) * rigid_inv(e);
            let rgb = if k % 2 == 1 { distort_image(f, &distortion) } else { f.rgb.clone() };
            let jpeg = jpeg_rgb(f.width, f.height, &rgb, 92)?;
            let mut img = Msg::new();
            img.int(1, c as i64 + 1)
                .bytes(2, &jpeg)
                .msg(3, &transform_msg(&pose))
                .double(5, t0 + 0.05)
                .double(6, 0.002)
                .double(7, t0 + 0.04)
                .double(8, t0 + 0.06);
            fm.msg(4, &img);
            if k % 2 == 1 {
                // The undistorted truth, for checking the adapter's undistortion.
                let png = png_rgb(f.width, f.height, &f.rgb)?;
                write(&pinhole_png_path(out, k, &frame_id(s, c)), &png)?;
            }
            let depth = write_gt_depth(out, &scene_name, s * CAMERAS + c, f.depth.data())?;
            gt.frames.push(GtFrame {
                frame_id: frame_id(s, c),
                width: f.width,
                height: f.height,
                k: k4(&f.intrinsics),
                world_from_cam: m4(&f.world_from_cam),
                depth_f32: Some(depth),
                depth_tolerance: "lidar",
            });
        }
        for l in &lidars {
            fm.msg(5, &laser_msg(l, &scene, &vehicle, yaw, &frame_pose)?);
        }
        push_record(&mut file, &fm.finish());
    }
    write(&out.join("training").join(format!("{}.tfrecord", segment_name(k))), &file)?;
    write_gt_scene(out, &gt)?;
    Ok(n_steps)
}

impl Layout for Waymo {
    fn name(&self) -> &'static str {
        "waymo"
    }

    fn description(&self) -> &'static str {
        "Waymo Open v1: training/segment-*.tfrecord of Frame protos (5 JPEG cameras, calibrations, poses, TOP + FRONT lidar range images)"
    }

    fn write(&self, spec: &LayoutSpec, out: &Path) -> Result<WriteSummary, LayoutError> {
        let mut summary = WriteSummary::default();
        for k in 0..spec.scenes {
            let n = write_segment(spec, k, out)?;
            summary.scenes += 1;
            summary.frames += n * CAMERAS;
            summary.files += 1;
        }
        Ok(summary)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distortion_inversion_round_trips() {
        let (x, y) = (0.31, -0.22);
        let (xd, yd) = distort(&DISTORTION, x, y);
        let (mut a, mut b) = (xd, yd);
        for _ in 0..30 {
            let (dx, dy) = distort(&DISTORTION, a, b);
            a -= dx - xd;
            b -= dy - yd;
        }
        assert!((a - x).abs() < 1e-12 && (b - y).abs() < 1e-12);
        assert!((xd - x).abs() > 1e-3, "the distortion is not negligible");
    }

    #[test]
    fn top_lidar_has_dust3r_density_up_to_512_pixels_and_the_release_columns_beyond() {
        assert_eq!(top_shape(48), (64, 360));
        assert_eq!(top_shape(192), (64, 994));
        assert_eq!(top_shape(512), (64, 2650));
        assert_eq!(top_shape(960), (64, 2650));
        assert_eq!(top_shape(1920), (64, 2650));
    }

    #[test]
    fn axes_and_inverse() {
        // The Waymo x axis (forward) is the OpenCV z axis.
        assert_eq!(opencv_from_waymo() * Vector3::x(), Vector3::z());
        assert_eq!(opencv_from_waymo() * Vector3::y(), -Vector3::x());
        let m = rigid(&(rz(0.3) * ry(-0.2)), &Vector3::new(1.0, -2.0, 3.0));
        assert!((m * rigid_inv(&m) - Matrix4::identity()).abs().max() < 1e-15);
    }

    #[test]
    fn writes_segments_and_ground_truth() {
        let dir = tempfile::tempdir().unwrap();
        let spec = LayoutSpec { scenes: 2, frames: 5, width: Some(48), height: Some(32), seed: 3 };
        let s = Waymo.write(&spec, dir.path()).unwrap();
        assert_eq!((s.scenes, s.frames, s.files), (2, 10, 2));
        for k in 0..2 {
            let p = dir.path().join("training").join(format!("{}.tfrecord", segment_name(k)));
            let bytes = std::fs::read(&p).unwrap();
            let len = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
            assert_eq!(bytes.len(), len + 16, "one record");
            let gt = dir
                .path()
                .join("_geloc_ground_truth")
                .join(format!("{}.json", scene_id(k).replace('/', "__")));
            assert!(gt.is_file());
        }
    }
}
