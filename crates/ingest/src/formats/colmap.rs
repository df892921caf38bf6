//! COLMAP sparse models: `cameras`, `images`, `points3D` in text (`.txt`) and binary (`.bin`).
//!
//! Values are returned exactly as stored: `qvec` is COLMAP's world-to-camera quaternion
//! `(w, x, y, z)`, `tvec` its world-to-camera translation, `params` the camera model's
//! parameters in COLMAP's order and COLMAP's pixel-edge convention (the centre of the top-left
//! pixel is (0.5, 0.5)). Converting to geloc conventions is the adapters' job.
//!
//! Text layout (COLMAP `src/colmap/scene/reconstruction_io.cc`): `#` comments; cameras
//! `ID MODEL W H PARAMS...`; images as two lines `ID QW QX QY QZ TX TY TZ CAMERA_ID NAME` and
//! `X Y POINT3D_ID ...` (`-1` = no point; the second line may be empty); points
//! `ID X Y Z R G B ERROR (IMAGE_ID POINT2D_IDX)...`. Binary layout: little-endian, u64 counts,
//! cameras `u32 id, i32 model, u64 w, u64 h, f64 params[n]`; images `u32 id, f64 q[4],
//! f64 t[3], u32 camera_id, NUL-terminated name, u64 n, (f64 x, f64 y, u64 point3d_id)[n]`
//! (`u64::MAX` = none); points `u64 id, f64 xyz[3], u8 rgb[3], f64 error, u64 n,
//! (u32 image_id, u32 point2d_idx)[n]`.

use std::collections::BTreeMap;
use std::path::Path;

use crate::error::{ErrorKind, Format, FormatError, WithPath};
use crate::formats::bytes::ByteReader;
use crate::limits::{read_file, read_text, Limits};

/// COLMAP camera models (ids as in COLMAP's `models.h`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum CameraModel {
    /// `f, cx, cy`
    SimplePinhole,
    /// `fx, fy, cx, cy`
    Pinhole,
    /// `f, cx, cy, k`
    SimpleRadial,
    /// `f, cx, cy, k1, k2`
    Radial,
    /// `fx, fy, cx, cy, k1, k2, p1, p2`
    OpenCv,
    /// `fx, fy, cx, cy, k1, k2, k3, k4`
    OpenCvFisheye,
    /// `fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6`
    FullOpenCv,
    /// `fx, fy, cx, cy, omega`
    Fov,
    /// `f, cx, cy, k`
    SimpleRadialFisheye,
    /// `f, cx, cy, k1, k2`
    RadialFisheye,
    /// `fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, sx1, sy1`
    ThinPrismFisheye,
    /// `fx, fy, cx, cy, k0..k5, p0, p1, s0..s3`
    RadTanThinPrismFisheye,
}

const MODELS: [(CameraModel, i32, &str, usize); 12] = [
    (CameraModel::SimplePinhole, 0, "SIMPLE_PINHOLE", 3),
    (CameraModel::Pinhole, 1, "PINHOLE", 4),
    (CameraModel::SimpleRadial, 2, "SIMPLE_RADIAL", 4),
    (CameraModel::Radial, 3, "RADIAL", 5),
    (CameraModel::OpenCv, 4, "OPENCV", 8),
    (CameraModel::OpenCvFisheye, 5, "OPENCV_FISHEYE", 8),
    (CameraModel::FullOpenCv, 6, "FULL_OPENCV", 12),
    (CameraModel::Fov, 7, "FOV", 5),
    (CameraModel::SimpleRadialFisheye, 8, "SIMPLE_RADIAL_FISHEYE", 4),
    (CameraModel::RadialFisheye, 9, "RADIAL_FISHEYE", 5),
    (CameraModel::ThinPrismFisheye, 10, "THIN_PRISM_FISHEYE", 12),
    (CameraModel::RadTanThinPrismFisheye, 11, "RAD_TAN_THIN_PRISM_FISHEYE", 16),
];

impl CameraModel {
    fn entry(self) -> (CameraModel, i32, &'static str, usize) {
        MODELS.iter().copied().find(|e| e.0 == self).unwrap_or(MODELS[0])
    }
    /// COLMAP's numeric model id.
    pub fn id(self) -> i32 {
        self.entry().1
    }
    /// COLMAP's model name (`"OPENCV"`, ...).
    pub fn name(self) -> &'static str {
        self.entry().2
    }
    /// Number of parameters the model stores.
    pub fn num_params(self) -> usize {
        self.entry().3
    }
    /// Model from its numeric id.
    pub fn from_id(id: i32) -> Option<Self> {
        MODELS.iter().find(|e| e.1 == id).map(|e| e.0)
    }
    /// Model from its name.
    pub fn from_name(name: &str) -> Option<Self> {
        MODELS.iter().find(|e| e.2 == name).map(|e| e.0)
    }
}

/// One camera (intrinsics shared by images).
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    /// Camera id.
    pub id: u32,
    /// Camera model.
    pub model: CameraModel,
    /// Image width in pixels.
    pub width: u64,
    /// Image height in pixels.
    pub height: u64,
    /// Model parameters, `model.num_params()` of them, as stored.
    pub params: Vec<f64>,
}

/// One 2D keypoint of an image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point2D {
    /// Pixel position (COLMAP pixel-edge convention).
    pub xy: [f64; 2],
    /// The 3D point it observes, if any.
    pub point3d_id: Option<u64>,
}

/// One registered image.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Image id.
    pub id: u32,
    /// World-to-camera rotation quaternion `(w, x, y, z)` as stored.
    pub qvec: [f64; 4],
    /// World-to-camera translation as stored.
    pub tvec: [f64; 3],
    /// Camera id.
    pub camera_id: u32,
    /// Image file name (relative to the image folder).
    pub name: String,
    /// Keypoints.
    pub points2d: Vec<Point2D>,
}

/// One observation of a 3D point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrackElement {
    /// Observing image.
    pub image_id: u32,
    /// Index into that image's `points2d`.
    pub point2d_idx: u32,
}

/// One triangulated point.
#[derive(Debug, Clone, PartialEq)]
pub struct Point3D {
    /// Point id.
    pub id: u64,
    /// World position.
    pub xyz: [f64; 3],
    /// Colour.
    pub rgb: [u8; 3],
    /// Mean reprojection error stored by COLMAP (pixels).
    pub error: f64,
    /// Observations.
    pub track: Vec<TrackElement>,
}

/// A sparse model, keyed by id (sorted, deterministic iteration).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Model {
    /// Cameras by id.
    pub cameras: BTreeMap<u32, Camera>,
    /// Images by id.
    pub images: BTreeMap<u32, Image>,
    /// Points by id.
    pub points3d: BTreeMap<u64, Point3D>,
}

/// Which encoding a model directory holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// `cameras.txt`, `images.txt`, `points3D.txt`.
    Text,
    /// `cameras.bin`, `images.bin`, `points3D.bin`.
    Binary,
}

/// Reads a model directory, preferring binary files when both encodings are present.
pub fn read_model(dir: &Path, limits: &Limits) -> Result<Model, FormatError> {
    if dir.join("cameras.bin").is_file() {
        read_model_as(dir, Encoding::Binary, limits)
    } else {
        read_model_as(dir, Encoding::Text, limits)
    }
}

/// Reads a model directory in the given encoding.
pub fn read_model_as(dir: &Path, enc: Encoding, limits: &Limits) -> Result<Model, FormatError> {
    let f = Format::Colmap;
    let (cameras, images, points3d) = match enc {
        Encoding::Text => {
            let p = dir.join("cameras.txt");
            let cameras =
                parse_cameras_text(&read_text(&p, f, limits)?, limits).with_path(&p, f)?;
            let p = dir.join("images.txt");
            let images = parse_images_text(&read_text(&p, f, limits)?, limits).with_path(&p, f)?;
            let p = dir.join("points3D.txt");
            let points =
                parse_points3d_text(&read_text(&p, f, limits)?, limits).with_path(&p, f)?;
            (cameras, images, points)
        }
        Encoding::Binary => {
            let p = dir.join("cameras.bin");
            let cameras = parse_cameras_bin(&read_file(&p, f, limits)?, limits).with_path(&p, f)?;
            let p = dir.join("images.bin");
            let images = parse_images_bin(&read_file(&p, f, limits)?, limits).with_path(&p, f)?;
            let p = dir.join("points3D.bin");
            let points = parse_points3d_bin(&read_file(&p, f, limits)?, limits).with_path(&p, f)?;
            (cameras, images, points)
        }
    };
    // An emptied or cut cameras file parses (a text file has no count); the images then
    // refer to cameras that do not exist: refuse the model, naming the cameras file.
    if let Some(im) = images.values().find(|im| !cameras.contains_key(&im.camera_id)) {
        let file = if enc == Encoding::Text { "cameras.txt" } else { "cameras.bin" };
        return Err(FormatError::new(
            dir.join(file),
            f,
            ErrorKind::Invalid(format!(
                "image {} ({:?}) refers to camera {}, which is not defined",
                im.id, im.name, im.camera_id
            )),
        ));
    }
    Ok(Model { cameras, images, points3d })
}

/// Data lines of a text file: (1-based line number, trimmed line), skipping `#` comments.
/// Empty lines are kept because an image's keypoint line may be empty.
fn lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines().enumerate().map(|(i, l)| (i + 1, l.trim())).filter(|(_, l)| !l.starts_with('#'))
}

fn num<T: std::str::FromStr>(tok: Option<&str>, line: usize, what: &str) -> Result<T, ErrorKind> {
    let tok = tok.ok_or_else(|| ErrorKind::line(line, format!("missing {what}")))?;
    tok.parse().map_err(|_| ErrorKind::line(line, format!("{what}: cannot parse {tok:?}")))
}

fn insert_unique<K: Ord + Copy + std::fmt::Display, V>(
    map: &mut BTreeMap<K, V>,
    key: K,
    value: V,
    what: &str,
    limits: &Limits,
) -> Result<(), ErrorKind> {
    if map.insert(key, value).is_some() {
        return Err(ErrorKind::Invalid(format!("duplicate {what} id {key}")));
    }
    limits.check_items("number of model entries", map.len() as u64)
}

fn check_camera(
    model: CameraModel,
    nparams: usize,
    w: u64,
    h: u64,
    limits: &Limits,
) -> Result<(), ErrorKind> {
    limits.check_dim("camera width", w)?;
    limits.check_dim("camera height", h)?;
    if nparams != model.num_params() {
        return Err(ErrorKind::Invalid(format!(
            "{} camera has {nparams} params, expected {}",
            model.name(),
            model.num_params()
        )));
    }
    Ok(())
}

/// Camera parameters (focal lengths, principal point, distortion) must be finite.
fn finite_params(params: &[f64]) -> Result<(), ErrorKind> {
    match params.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(ErrorKind::Invalid(format!("camera param {i} is {}", params[i]))),
        None => Ok(()),
    }
}

/// Parses `cameras.txt`.
pub fn parse_cameras_text(text: &str, limits: &Limits) -> Result<BTreeMap<u32, Camera>, ErrorKind> {
    let mut out = BTreeMap::new();
    for (ln, l) in lines(text).filter(|(_, l)| !l.is_empty()) {
        let mut t = l.split_ascii_whitespace();
        let id: u32 = num(t.next(), ln, "CAMERA_ID")?;
        let name = t.next().ok_or_else(|| ErrorKind::line(ln, "missing MODEL"))?;
        let model = CameraModel::from_name(name)
            .ok_or_else(|| ErrorKind::line(ln, format!("unknown camera model {name:?}")))?;
        let w: u64 = num(t.next(), ln, "WIDTH")?;
        let h: u64 = num(t.next(), ln, "HEIGHT")?;
        let params =
            t.take(17).map(|s| num::<f64>(Some(s), ln, "PARAMS")).collect::<Result<Vec<_>, _>>()?;
        check_camera(model, params.len(), w, h, limits)
            .and_then(|()| finite_params(&params))
            .map_err(|e| ErrorKind::line(ln, e.to_string()))?;
        insert_unique(
            &mut out,
            id,
            Camera { id, model, width: w, height: h, params },
            "camera",
            limits,
        )?;
    }
    Ok(out)
}

/// Parses `images.txt`.
pub fn parse_images_text(text: &str, limits: &Limits) -> Result<BTreeMap<u32, Image>, ErrorKind> {
    let mut out = BTreeMap::new();
    let mut it = lines(text);
    while let Some((ln, l)) = it.next() {
        if l.is_empty() {
            continue;
        }
        let t: Vec<&str> = l.split_ascii_whitespace().collect();
        if t.len() < 10 {
            return Err(ErrorKind::line(
                ln,
                format!("image line has {} fields, expected 10", t.len()),
            ));
        }
        let id: u32 = num(t.first().copied(), ln, "IMAGE_ID")?;
        let mut qvec = [0.0; 4];
        for (k, q) in qvec.iter_mut().enumerate() {
            *q = num(t.get(1 + k).copied(), ln, "QVEC")?;
        }
        let mut tvec = [0.0; 3];
        for (k, v) in tvec.iter_mut().enumerate() {
            *v = num(t.get(5 + k).copied(), ln, "TVEC")?;
        }
        let camera_id: u32 = num(t.get(8).copied(), ln, "CAMERA_ID")?;
        let name = t[9..].join(" ");
        // The keypoint line follows unconditionally (it may be empty or missing at EOF).
        let mut points2d = Vec::new();
        if let Some((ln2, l2)) = it.next() {
            let toks: Vec<&str> = l2.split_ascii_whitespace().collect();
            if toks.len() % 3 != 0 {
                return Err(ErrorKind::line(
                    ln2,
                    format!("{} POINTS2D fields, not a multiple of 3", toks.len()),
                ));
            }
            limits.check_items("keypoints per image", (toks.len() / 3) as u64)?;
            points2d.reserve(toks.len() / 3);
            for c in toks.chunks_exact(3) {
                let x: f64 = num(Some(c[0]), ln2, "X")?;
                let y: f64 = num(Some(c[1]), ln2, "Y")?;
                let pid: i64 = num(Some(c[2]), ln2, "POINT3D_ID")?;
                let point3d_id = if pid < 0 { None } else { Some(pid as u64) };
                points2d.push(Point2D { xy: [x, y], point3d_id });
            }
        }
        insert_unique(
            &mut out,
            id,
            Image { id, qvec, tvec, camera_id, name, points2d },
            "image",
            limits,
        )?;
    }
    Ok(out)
}

/// Parses `points3D.txt`.
pub fn parse_points3d_text(
    text: &str,
    limits: &Limits,
) -> Result<BTreeMap<u64, Point3D>, ErrorKind> {
    let mut out = BTreeMap::new();
    for (ln, l) in lines(text).filter(|(_, l)| !l.is_empty()) {
        let t: Vec<&str> = l.split_ascii_whitespace().collect();
        if t.len() < 8 || (t.len() - 8) % 2 != 0 {
            return Err(ErrorKind::line(
                ln,
                format!("point line has {} fields, expected 8 + 2k", t.len()),
            ));
        }
        let id: u64 = num(t.first().copied(), ln, "POINT3D_ID")?;
        let mut xyz = [0.0; 3];
        for (k, v) in xyz.iter_mut().enumerate() {
            *v = num(t.get(1 + k).copied(), ln, "XYZ")?;
        }
        let mut rgb = [0u8; 3];
        for (k, v) in rgb.iter_mut().enumerate() {
            *v = num(t.get(4 + k).copied(), ln, "RGB")?;
        }
        let error: f64 = num(t.get(7).copied(), ln, "ERROR")?;
        let track = t[8..]
            .chunks_exact(2)
            .map(|c| {
                Ok(TrackElement {
                    image_id: num(Some(c[0]), ln, "IMAGE_ID")?,
                    point2d_idx: num(Some(c[1]), ln, "POINT2D_IDX")?,
                })
            })
            .collect::<Result<Vec<_>, ErrorKind>>()?;
        insert_unique(&mut out, id, Point3D { id, xyz, rgb, error, track }, "point", limits)?;
    }
    Ok(out)
}

fn count(
    r: &mut ByteReader<'_>,
    what: &'static str,
    min_size: u64,
    limits: &Limits,
) -> Result<u64, ErrorKind> {
    let n = r.u64_le(what)?;
    limits.check_items(what, n)?;
    r.ensure_items(what, n, min_size)?;
    Ok(n)
}

fn trailing(r: &ByteReader<'_>) -> Result<(), ErrorKind> {
    if r.is_empty() {
        Ok(())
    } else {
        Err(ErrorKind::Invalid(format!("{} trailing bytes after the last entry", r.remaining())))
    }
}

/// Parses `cameras.bin`.
pub fn parse_cameras_bin(buf: &[u8], limits: &Limits) -> Result<BTreeMap<u32, Camera>, ErrorKind> {
    let mut r = ByteReader::new(buf);
    let n = count(&mut r, "number of cameras", 24, limits)?;
    let mut out = BTreeMap::new();
    for _ in 0..n {
        let id = r.u32_le("camera id")?;
        let model_id = r.i32_le("camera model id")?;
        let model = CameraModel::from_id(model_id).ok_or_else(|| {
            ErrorKind::Invalid(format!("camera {id}: unknown model id {model_id}"))
        })?;
        let w = r.u64_le("camera width")?;
        let h = r.u64_le("camera height")?;
        check_camera(model, model.num_params(), w, h, limits)?;
        let params = (0..model.num_params())
            .map(|_| r.f64_le("camera params"))
            .collect::<Result<Vec<_>, _>>()?;
        finite_params(&params).map_err(|e| ErrorKind::Invalid(format!("camera {id}: {e}")))?;
        insert_unique(
            &mut out,
            id,
            Camera { id, model, width: w, height: h, params },
            "camera",
            limits,
        )?;
    }
    trailing(&r)?;
    Ok(out)
}

/// Parses `images.bin`.
pub fn parse_images_bin(buf: &[u8], limits: &Limits) -> Result<BTreeMap<u32, Image>, ErrorKind> {
    let mut r = ByteReader::new(buf);
    let n = count(&mut r, "number of images", 4 + 56 + 4 + 1 + 8, limits)?;
    let mut out = BTreeMap::new();
    for _ in 0..n {
        let id = r.u32_le("image id")?;
        let mut qvec = [0.0; 4];
        for q in &mut qvec {
            *q = r.f64_le("image qvec")?;
        }
        let mut tvec = [0.0; 3];
        for t in &mut tvec {
            *t = r.f64_le("image tvec")?;
        }
        let camera_id = r.u32_le("image camera id")?;
        let name = String::from_utf8_lossy(r.cstr("image name", 4096)?).into_owned();
        let np = count(&mut r, "number of keypoints", 24, limits)?;
        let mut points2d = Vec::with_capacity(np as usize);
        for _ in 0..np {
            let x = r.f64_le("keypoint x")?;
            let y = r.f64_le("keypoint y")?;
            let pid = r.u64_le("keypoint point3D id")?;
            // COLMAP writes kInvalidPoint3DId = u64::MAX (read as -1 by its Python scripts).
            let point3d_id = if pid == u64::MAX { None } else { Some(pid) };
            points2d.push(Point2D { xy: [x, y], point3d_id });
        }
        insert_unique(
            &mut out,
            id,
            Image { id, qvec, tvec, camera_id, name, points2d },
            "image",
            limits,
        )?;
    }
    trailing(&r)?;
    Ok(out)
}

/// Parses `points3D.bin`.
pub fn parse_points3d_bin(
    buf: &[u8],
    limits: &Limits,
) -> Result<BTreeMap<u64, Point3D>, ErrorKind> {
    let mut r = ByteReader::new(buf);
    let n = count(&mut r, "number of points", 8 + 24 + 3 + 8 + 8, limits)?;
    let mut out = BTreeMap::new();
    for _ in 0..n {
        let id = r.u64_le("point id")?;
        let mut xyz = [0.0; 3];
        for v in &mut xyz {
            *v = r.f64_le("point xyz")?;
        }
        let mut rgb = [0u8; 3];
        for v in &mut rgb {
            *v = r.u8_("point rgb")?;
        }
        let error = r.f64_le("point error")?;
        let nt = count(&mut r, "track length", 8, limits)?;
        let mut track = Vec::with_capacity(nt as usize);
        for _ in 0..nt {
            let image_id = r.u32_le("track image id")?;
            let point2d_idx = r.u32_le("track point2D index")?;
            track.push(TrackElement { image_id, point2d_idx });
        }
        insert_unique(&mut out, id, Point3D { id, xyz, rgb, error, track }, "point", limits)?;
    }
    trailing(&r)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn model_table_is_consistent() {
        for (m, id, name, n) in MODELS {
            assert_eq!(CameraModel::from_id(id), Some(m));
            assert_eq!(CameraModel::from_name(name), Some(m));
            assert_eq!(m.num_params(), n);
            assert_eq!(m.name(), name);
        }
        assert_eq!(CameraModel::from_id(12), None);
    }

    #[test]
    fn text_good_and_bad() {
        let l = Limits::default();
        let cams =
            parse_cameras_text("# c\n3 OPENCV 640 480 500 501 320 240 0.1 0.01 0.001 0.002\n", &l)
                .unwrap();
        assert_eq!(cams[&3].model, CameraModel::OpenCv);
        assert_eq!(cams[&3].params.len(), 8);
        let e = parse_cameras_text("1 PINHOLE 640 480 500 501 320\n", &l).unwrap_err();
        assert!(e.to_string().contains("line 1"), "{e}");
        let e = parse_cameras_text("1 FOO 640 480 1 2 3\n", &l).unwrap_err();
        assert!(e.to_string().contains("unknown camera model"), "{e}");
        let e = parse_cameras_text("1 PINHOLE 640 480 1 2 3 4\n1 PINHOLE 640 480 1 2 3 4\n", &l)
            .unwrap_err();
        assert!(e.to_string().contains("duplicate"), "{e}");
        // Image with an empty keypoint line, then an image with two keypoints.
        let imgs = "# h\n1 1 0 0 0 1 2 3 1 a b.jpg\n\n2 1 0 0 0 0 0 0 1 c.jpg\n1.5 2.5 -1 3 4 7\n";
        let imgs = parse_images_text(imgs, &l).unwrap();
        assert_eq!(imgs[&1].name, "a b.jpg");
        assert!(imgs[&1].points2d.is_empty());
        assert_eq!(imgs[&2].points2d[0].point3d_id, None);
        assert_eq!(imgs[&2].points2d[1].point3d_id, Some(7));
        assert!(parse_images_text("1 1 0 0 0 1 2 3 1 a\n1 2\n", &l).is_err());
        let pts = parse_points3d_text("5 1 2 3 255 0 7 0.5 1 0 2 3\n", &l).unwrap();
        assert_eq!(
            pts[&5].track,
            vec![
                TrackElement { image_id: 1, point2d_idx: 0 },
                TrackElement { image_id: 2, point2d_idx: 3 }
            ]
        );
        assert!(parse_points3d_text("5 1 2 3 256 0 7 0.5\n", &l).is_err());
        assert!(parse_points3d_text("5 1 2 3 1 0 7 0.5 1\n", &l).is_err());
    }

    fn camera_bin(n_declared: u64, model: i32) -> Vec<u8> {
        let mut b = n_declared.to_le_bytes().to_vec();
        b.extend(1u32.to_le_bytes());
        b.extend(model.to_le_bytes());
        b.extend(640u64.to_le_bytes());
        b.extend(480u64.to_le_bytes());
        for p in [500.0f64, 320.0, 240.0] {
            b.extend(p.to_le_bytes());
        }
        b
    }

    #[test]
    fn binary_good_and_bad() {
        let l = Limits::default();
        let cams = parse_cameras_bin(&camera_bin(1, 0), &l).unwrap();
        assert_eq!(cams[&1].params, vec![500.0, 320.0, 240.0]);
        // Unknown model id, truncated, huge declared count, trailing bytes.
        assert!(matches!(parse_cameras_bin(&camera_bin(1, 99), &l), Err(ErrorKind::Invalid(_))));
        let b = camera_bin(1, 0);
        assert!(matches!(
            parse_cameras_bin(&b[..b.len() - 1], &l),
            Err(ErrorKind::Truncated { .. })
        ));
        assert!(matches!(
            parse_cameras_bin(&camera_bin(u64::MAX, 0), &l),
            Err(ErrorKind::TooLarge { .. })
        ));
        assert!(matches!(
            parse_cameras_bin(&camera_bin(1 << 20, 0), &l),
            Err(ErrorKind::Truncated { .. })
        ));
        let mut b = camera_bin(1, 0);
        b.push(0);
        assert!(matches!(parse_cameras_bin(&b, &l), Err(ErrorKind::Invalid(_))));
        // An image declaring 2^25 keypoints (within max_items) is refused before allocating.
        let mut b = 1u64.to_le_bytes().to_vec();
        b.extend(7u32.to_le_bytes());
        b.extend([0u8; 56]);
        b.extend(1u32.to_le_bytes());
        b.extend(b"x.jpg\0");
        b.extend((1u64 << 25).to_le_bytes());
        assert!(matches!(parse_images_bin(&b, &l), Err(ErrorKind::Truncated { .. })));
        // Unterminated name.
        let cut = b.len() - 14;
        assert!(parse_images_bin(&b[..cut], &l).is_err());
        assert!(parse_points3d_bin(&[1, 0, 0], &l).is_err());
    }
}
