//! Waymo Open Dataset v1 `Frame` protobuf messages, written by hand from the published schema
//! (`waymo_open_dataset/dataset.proto`, proto2) with only the fields geloc needs; every other
//! field (labels, no-label zones, map features, segmentation, stats) is skipped on decode.
//!
//! Field numbers and types, checked against dataset.proto:
//! `Frame { context = 1, timestamp_micros = 2 (int64), pose = 3, images = 4, lasers = 5 }`;
//! `Context { name = 1, camera_calibrations = 2, laser_calibrations = 3 }`;
//! `CameraCalibration { name = 1 (enum), intrinsic = 2 (repeated double), extrinsic = 3,
//! width = 4 (int32), height = 5 (int32), rolling_shutter_direction = 6 (enum) }`;
//! `LaserCalibration { name = 1, beam_inclinations = 2 (repeated double),
//! beam_inclination_min = 3, beam_inclination_max = 4 (double), extrinsic = 5 }`;
//! `CameraImage { name = 1, image = 2 (bytes), pose = 3, velocity = 4, pose_timestamp = 5,
//! shutter = 6, camera_trigger_time = 7, camera_readout_done_time = 8 (double) }`;
//! `Laser { name = 1, ri_return1 = 2, ri_return2 = 3 }`; `RangeImage {
//! range_image_compressed = 2, camera_projection_compressed = 3,
//! range_image_pose_compressed = 4 (bytes) }`; `Transform { transform = 1 (repeated double) }`;
//! `Velocity { v_x..v_z = 1..3 (float), w_x..w_z = 4..6 (double) }`;
//! `MatrixShape { dims = 1 (repeated int32) }`; `MatrixFloat { data = 1 (packed float),
//! shape = 2 }`; `MatrixInt32 { data = 1 (packed int32), shape = 2 }`.
//!
//! prost accepts both packed and unpacked encodings of repeated scalars (the real sample file
//! stores repeated doubles unpacked). Values are as stored: `intrinsic` is
//! `[f_u, f_v, c_u, c_v, k1, k2, p1, p2, k3]`, `extrinsic` camera→vehicle (row-major 4x4),
//! `CameraImage::pose` and `Frame::pose` vehicle→global; Waymo camera axes are x forward,
//! y left, z up. Conversions live elsewhere.

use std::io::Read;
use std::path::Path;

use prost::Message;

use crate::error::{ErrorKind, Format, FormatError};
use crate::limits::Limits;

/// `CameraName.Name`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, prost::Enumeration)]
#[repr(i32)]
pub enum CameraName {
    /// Unknown.
    Unknown = 0,
    /// Front.
    Front = 1,
    /// Front left.
    FrontLeft = 2,
    /// Front right.
    FrontRight = 3,
    /// Side left.
    SideLeft = 4,
    /// Side right.
    SideRight = 5,
    /// Rear left (not in v1 perception).
    RearLeft = 6,
    /// Rear (not in v1 perception).
    Rear = 7,
    /// Rear right (not in v1 perception).
    RearRight = 8,
}

/// `LaserName.Name`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, prost::Enumeration)]
#[repr(i32)]
pub enum LaserName {
    /// Unknown.
    Unknown = 0,
    /// Top (long range).
    Top = 1,
    /// Front.
    Front = 2,
    /// Side left.
    SideLeft = 3,
    /// Side right.
    SideRight = 4,
    /// Rear.
    Rear = 5,
}

/// `CameraCalibration.RollingShutterReadOutDirection`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, prost::Enumeration)]
#[repr(i32)]
pub enum RollingShutterReadOutDirection {
    /// Unknown.
    Unknown = 0,
    /// Rows read top to bottom.
    TopToBottom = 1,
    /// Columns read left to right.
    LeftToRight = 2,
    /// Rows read bottom to top.
    BottomToTop = 3,
    /// Columns read right to left.
    RightToLeft = 4,
    /// Global shutter.
    GlobalShutter = 5,
}

/// `MatrixShape`.
#[derive(Clone, PartialEq, Message)]
pub struct MatrixShape {
    /// Dimensions, outermost first.
    #[prost(int32, repeated, packed = "false", tag = "1")]
    pub dims: Vec<i32>,
}

/// `MatrixFloat`: row-major tensor.
#[derive(Clone, PartialEq, Message)]
pub struct MatrixFloat {
    /// Values.
    #[prost(float, repeated, tag = "1")]
    pub data: Vec<f32>,
    /// Shape.
    #[prost(message, optional, tag = "2")]
    pub shape: Option<MatrixShape>,
}

/// `MatrixInt32`: row-major tensor.
#[derive(Clone, PartialEq, Message)]
pub struct MatrixInt32 {
    /// Values.
    #[prost(int32, repeated, tag = "1")]
    pub data: Vec<i32>,
    /// Shape.
    #[prost(message, optional, tag = "2")]
    pub shape: Option<MatrixShape>,
}

/// `Transform`: 4x4 row-major.
#[derive(Clone, PartialEq, Message)]
pub struct Transform {
    /// 16 values, row-major.
    #[prost(double, repeated, packed = "false", tag = "1")]
    pub transform: Vec<f64>,
}

impl Transform {
    /// The 4x4 matrix, or `None` unless exactly 16 values are stored.
    pub fn matrix(&self) -> Option<[[f64; 4]; 4]> {
        if self.transform.len() != 16 {
            return None;
        }
        let mut m = [[0.0; 4]; 4];
        for (i, v) in self.transform.iter().enumerate() {
            m[i / 4][i % 4] = *v;
        }
        Some(m)
    }
}

/// `Velocity` (global frame).
#[derive(Clone, PartialEq, Message)]
pub struct Velocity {
    /// m/s.
    #[prost(float, optional, tag = "1")]
    pub v_x: Option<f32>,
    /// m/s.
    #[prost(float, optional, tag = "2")]
    pub v_y: Option<f32>,
    /// m/s.
    #[prost(float, optional, tag = "3")]
    pub v_z: Option<f32>,
    /// rad/s.
    #[prost(double, optional, tag = "4")]
    pub w_x: Option<f64>,
    /// rad/s.
    #[prost(double, optional, tag = "5")]
    pub w_y: Option<f64>,
    /// rad/s.
    #[prost(double, optional, tag = "6")]
    pub w_z: Option<f64>,
}

/// `CameraCalibration`.
#[derive(Clone, PartialEq, Message)]
pub struct CameraCalibration {
    /// Camera.
    #[prost(enumeration = "CameraName", optional, tag = "1")]
    pub name: Option<i32>,
    /// `[f_u, f_v, c_u, c_v, k1, k2, p1, p2, k3]`.
    #[prost(double, repeated, packed = "false", tag = "2")]
    pub intrinsic: Vec<f64>,
    /// Camera → vehicle.
    #[prost(message, optional, tag = "3")]
    pub extrinsic: Option<Transform>,
    /// Image width.
    #[prost(int32, optional, tag = "4")]
    pub width: Option<i32>,
    /// Image height.
    #[prost(int32, optional, tag = "5")]
    pub height: Option<i32>,
    /// Rolling-shutter read-out direction.
    #[prost(enumeration = "RollingShutterReadOutDirection", optional, tag = "6")]
    pub rolling_shutter_direction: Option<i32>,
}

/// `LaserCalibration`.
#[derive(Clone, PartialEq, Message)]
pub struct LaserCalibration {
    /// Laser.
    #[prost(enumeration = "LaserName", optional, tag = "1")]
    pub name: Option<i32>,
    /// Non-uniform beam pitches (radians), if non-empty.
    #[prost(double, repeated, packed = "false", tag = "2")]
    pub beam_inclinations: Vec<f64>,
    /// Minimum pitch (radians) for uniform beams.
    #[prost(double, optional, tag = "3")]
    pub beam_inclination_min: Option<f64>,
    /// Maximum pitch (radians) for uniform beams.
    #[prost(double, optional, tag = "4")]
    pub beam_inclination_max: Option<f64>,
    /// Laser → vehicle.
    #[prost(message, optional, tag = "5")]
    pub extrinsic: Option<Transform>,
}

/// `Context`.
#[derive(Clone, PartialEq, Message)]
pub struct Context {
    /// Segment name.
    #[prost(string, optional, tag = "1")]
    pub name: Option<String>,
    /// Camera calibrations.
    #[prost(message, repeated, tag = "2")]
    pub camera_calibrations: Vec<CameraCalibration>,
    /// Laser calibrations.
    #[prost(message, repeated, tag = "3")]
    pub laser_calibrations: Vec<LaserCalibration>,
}

/// `RangeImage` (compressed payloads only).
#[derive(Clone, PartialEq, Message)]
pub struct RangeImage {
    /// zlib-compressed `MatrixFloat` [H, W, 4]: range, intensity, elongation, no-label zone.
    #[prost(bytes = "vec", optional, tag = "2")]
    pub range_image_compressed: Option<Vec<u8>>,
    /// zlib-compressed `MatrixInt32` [H, W, 6] camera projections.
    #[prost(bytes = "vec", optional, tag = "3")]
    pub camera_projection_compressed: Option<Vec<u8>>,
    /// zlib-compressed `MatrixFloat` [H, W, 6] per-pixel vehicle→global pose.
    #[prost(bytes = "vec", optional, tag = "4")]
    pub range_image_pose_compressed: Option<Vec<u8>>,
}

/// `CameraImage`.
#[derive(Clone, PartialEq, Message)]
pub struct CameraImage {
    /// Camera.
    #[prost(enumeration = "CameraName", optional, tag = "1")]
    pub name: Option<i32>,
    /// JPEG bytes (distorted image).
    #[prost(bytes = "vec", optional, tag = "2")]
    pub image: Option<Vec<u8>>,
    /// Vehicle → global at `pose_timestamp`.
    #[prost(message, optional, tag = "3")]
    pub pose: Option<Transform>,
    /// Vehicle velocity (global frame).
    #[prost(message, optional, tag = "4")]
    pub velocity: Option<Velocity>,
    /// Seconds since epoch.
    #[prost(double, optional, tag = "5")]
    pub pose_timestamp: Option<f64>,
    /// Exposure per row/column, seconds.
    #[prost(double, optional, tag = "6")]
    pub shutter: Option<f64>,
    /// Trigger time, seconds since epoch.
    #[prost(double, optional, tag = "7")]
    pub camera_trigger_time: Option<f64>,
    /// Read-out end time, seconds since epoch.
    #[prost(double, optional, tag = "8")]
    pub camera_readout_done_time: Option<f64>,
}

/// `Laser`.
#[derive(Clone, PartialEq, Message)]
pub struct Laser {
    /// Laser.
    #[prost(enumeration = "LaserName", optional, tag = "1")]
    pub name: Option<i32>,
    /// First return.
    #[prost(message, optional, tag = "2")]
    pub ri_return1: Option<RangeImage>,
    /// Second return.
    #[prost(message, optional, tag = "3")]
    pub ri_return2: Option<RangeImage>,
}

/// `Frame`.
#[derive(Clone, PartialEq, Message)]
pub struct Frame {
    /// Segment context (calibrations).
    #[prost(message, optional, tag = "1")]
    pub context: Option<Context>,
    /// Start time of the first top LiDAR scan, microseconds.
    #[prost(int64, optional, tag = "2")]
    pub timestamp_micros: Option<i64>,
    /// Vehicle → global, roughly mid-frame.
    #[prost(message, optional, tag = "3")]
    pub pose: Option<Transform>,
    /// Camera images.
    #[prost(message, repeated, tag = "4")]
    pub images: Vec<CameraImage>,
    /// LiDAR data.
    #[prost(message, repeated, tag = "5")]
    pub lasers: Vec<Laser>,
}

/// Decodes one TFRecord payload as a [`Frame`].
pub fn decode_frame(payload: &[u8]) -> Result<Frame, ErrorKind> {
    Frame::decode(payload).map_err(|e| ErrorKind::decode("protobuf", e))
}

/// Reads every frame of a segment file, validating TFRecord CRCs.
pub fn read_frames(path: &Path, limits: &Limits) -> Result<Vec<Frame>, FormatError> {
    let reader = crate::formats::tfrecord::TfRecordReader::open(path, limits)?;
    let mut out = Vec::new();
    for (i, rec) in reader.enumerate() {
        let frame = decode_frame(&rec?).map_err(|k| {
            FormatError::new(
                path,
                Format::WaymoProto,
                ErrorKind::Invalid(format!("record {i}: {k}")),
            )
        })?;
        out.push(frame);
    }
    Ok(out)
}

fn inflate(bytes: &[u8], limits: &Limits) -> Result<Vec<u8>, ErrorKind> {
    let mut out = Vec::new();
    flate2::read::ZlibDecoder::new(bytes)
        .take(limits.max_array_bytes.saturating_add(1))
        .read_to_end(&mut out)
        .map_err(|e| ErrorKind::decode("zlib", e))?;
    Limits::check("decompressed matrix bytes", out.len() as u64, limits.max_array_bytes)?;
    Ok(out)
}

fn checked_dims(
    shape: Option<&MatrixShape>,
    len: usize,
    limits: &Limits,
) -> Result<Vec<usize>, ErrorKind> {
    let dims = shape.map(|s| s.dims.as_slice()).unwrap_or(&[]);
    if dims.is_empty() {
        return Err(ErrorKind::Invalid("matrix has no shape".into()));
    }
    let mut prod: u64 = 1;
    let mut out = Vec::with_capacity(dims.len());
    for &d in dims {
        let d =
            u64::try_from(d).map_err(|_| ErrorKind::Invalid(format!("negative matrix dim {d}")))?;
        limits.check_dim("matrix dimension", d)?;
        prod = prod.saturating_mul(d);
        out.push(d as usize);
    }
    if prod != len as u64 {
        return Err(ErrorKind::Invalid(format!(
            "matrix shape {dims:?} holds {prod} values, data has {len}"
        )));
    }
    Ok(out)
}

/// Decompresses a zlib `MatrixFloat` (e.g. `range_image_compressed`); returns shape and data.
pub fn decompress_matrix_float(
    bytes: &[u8],
    limits: &Limits,
) -> Result<(Vec<usize>, Vec<f32>), ErrorKind> {
    let raw = inflate(bytes, limits)?;
    let (data, shape) = decode_matrix_float(&raw)?;
    let dims = checked_dims(shape.as_ref(), data.len(), limits)?;
    Ok((dims, data))
}

/// `MatrixFloat::decode(raw)` as `(data, shape)`, the canonical encoding (see
/// [`canonical_matrix_float`]) without prost's per-value loop: its packed floats are read
/// four bytes at a time (the same values), its shape by prost. Any other layout, and any
/// error, goes through prost, so the result is always prost's.
fn decode_matrix_float(raw: &[u8]) -> Result<(Vec<f32>, Option<MatrixShape>), ErrorKind> {
    if let Some((data, shape)) = canonical_matrix_float(raw) {
        let shape = match shape.map(MatrixShape::decode) {
            None => Some(None),
            Some(Ok(s)) => Some(Some(s)),
            Some(Err(_)) => None,
        };
        if let Some(shape) = shape {
            let vals = data.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]));
            return Ok((vals.collect(), shape));
        }
    }
    let m = MatrixFloat::decode(raw).map_err(|e| ErrorKind::decode("protobuf", e))?;
    Ok((m.data, m.shape))
}

/// The canonical encoding of a `MatrixFloat` (prost's and Waymo's writers): exactly one
/// packed `data` field (key `0x0a`, a whole number of floats) and at most one `shape` field
/// (key `0x12`), in either order, nothing else. Returns their payloads, or `None` for any
/// other layout.
fn canonical_matrix_float(raw: &[u8]) -> Option<(&[u8], Option<&[u8]>)> {
    let (mut data, mut shape) = (None, None);
    let mut rest = raw;
    while !rest.is_empty() {
        let key = varint(&mut rest)?;
        if key != 0x0a && key != 0x12 {
            return None;
        }
        let len = usize::try_from(varint(&mut rest)?).ok()?;
        let body = rest.get(..len)?;
        rest = rest.get(len..)?;
        let slot = if key == 0x0a { &mut data } else { &mut shape };
        if slot.replace(body).is_some() {
            return None;
        }
    }
    let data = data.filter(|d| d.len() % 4 == 0)?;
    Some((data, shape))
}

/// A protobuf base-128 varint from the front of `b` (at most 10 bytes), advancing `b`.
fn varint(b: &mut &[u8]) -> Option<u64> {
    let mut v = 0u64;
    for (i, &byte) in b.iter().enumerate().take(10) {
        v |= u64::from(byte & 0x7f) << (7 * i);
        if byte & 0x80 == 0 {
            *b = b.get(i + 1..)?;
            return Some(v);
        }
    }
    None
}

/// Decompresses a zlib `MatrixInt32` (e.g. `camera_projection_compressed`).
pub fn decompress_matrix_int32(
    bytes: &[u8],
    limits: &Limits,
) -> Result<(Vec<usize>, Vec<i32>), ErrorKind> {
    let raw = inflate(bytes, limits)?;
    let m = MatrixInt32::decode(raw.as_slice()).map_err(|e| ErrorKind::decode("protobuf", e))?;
    let dims = checked_dims(m.shape.as_ref(), m.data.len(), limits)?;
    Ok((dims, m.data))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    #[test]
    fn matrix_round_trip_and_shape_checks() {
        let l = Limits::default();
        let m = MatrixFloat {
            data: (0..24).map(|v| v as f32).collect(),
            shape: Some(MatrixShape { dims: vec![2, 3, 4] }),
        };
        let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
        z.write_all(&m.encode_to_vec()).unwrap();
        let comp = z.finish().unwrap();
        let (dims, data) = decompress_matrix_float(&comp, &l).unwrap();
        assert_eq!(dims, vec![2, 3, 4]);
        assert_eq!(data, m.data);
        // Wrong shape, bad zlib, decompression bomb bounded.
        let bad = MatrixFloat { data: vec![1.0; 5], shape: Some(MatrixShape { dims: vec![2, 3] }) };
        let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
        z.write_all(&bad.encode_to_vec()).unwrap();
        assert!(matches!(
            decompress_matrix_float(&z.finish().unwrap(), &l),
            Err(ErrorKind::Invalid(_))
        ));
        assert!(matches!(decompress_matrix_float(b"not zlib", &l), Err(ErrorKind::Decode { .. })));
        let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::best());
        z.write_all(&vec![0u8; 1 << 20]).unwrap();
        let tiny = Limits { max_array_bytes: 1000, ..l };
        assert!(matches!(
            decompress_matrix_float(&z.finish().unwrap(), &tiny),
            Err(ErrorKind::TooLarge { .. })
        ));
    }

    #[test]
    fn fast_matrix_decode_equals_prost() {
        let m = MatrixFloat {
            data: vec![1.5, -0.0, f32::NAN, f32::INFINITY, 3e-42, 7.0],
            shape: Some(MatrixShape { dims: vec![2, 3, 1] }),
        };
        let canonical = m.encode_to_vec();
        let packed = |v: &[f32]| -> Vec<u8> {
            let mut b = vec![0x0a, (4 * v.len()) as u8];
            b.extend(v.iter().flat_map(|f| f.to_le_bytes()));
            b
        };
        let shape = |d: &[u8]| -> Vec<u8> {
            let mut b = vec![0x12, (2 * d.len()) as u8];
            b.extend(d.iter().flat_map(|&x| [0x08, x]));
            b
        };
        let unpacked: Vec<u8> = m
            .data
            .iter()
            .flat_map(|f| {
                let mut r = vec![0x0d];
                r.extend(f.to_le_bytes());
                r
            })
            .collect();
        let cases: Vec<Vec<u8>> = vec![
            canonical.clone(),
            [shape(&[2, 3, 1]), packed(&m.data)].concat(),
            packed(&m.data),
            [packed(&m.data[..2]), packed(&m.data[2..]), shape(&[6])].concat(),
            [packed(&m.data), shape(&[2]), shape(&[3])].concat(),
            [unpacked.clone(), shape(&[6])].concat(),
            [packed(&m.data), vec![0x18, 0x05]].concat(),
            vec![0x0a, 0x03, 0, 0, 0],
            vec![0x0a, 0x09, 0, 0],
            [packed(&m.data), vec![0x12, 0x02, 0x08]].concat(),
            vec![],
        ];
        for (n, raw) in cases.iter().enumerate() {
            let fast = decode_matrix_float(raw);
            match MatrixFloat::decode(raw.as_slice()) {
                Ok(p) => {
                    let (data, shape) = fast.unwrap();
                    let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&data), bits(&p.data), "case {n}");
                    assert_eq!(shape, p.shape, "case {n}");
                }
                Err(_) => assert!(matches!(fast, Err(ErrorKind::Decode { .. })), "case {n}"),
            }
        }
        // The canonical layouts take the fast path.
        assert!(canonical_matrix_float(&cases[0]).is_some());
        assert!(canonical_matrix_float(&cases[1]).is_some());
        assert!(canonical_matrix_float(&cases[4]).is_none());
    }

    #[test]
    fn frame_round_trip_and_garbage() {
        let f = Frame {
            timestamp_micros: Some(42),
            pose: Some(Transform { transform: (0..16).map(f64::from).collect() }),
            images: vec![CameraImage {
                name: Some(CameraName::Front as i32),
                image: Some(vec![1, 2, 3]),
                ..Default::default()
            }],
            ..Default::default()
        };
        let g = decode_frame(&f.encode_to_vec()).unwrap();
        assert_eq!(g, f);
        assert_eq!(g.pose.unwrap().matrix().unwrap()[1][2], 6.0);
        assert!(decode_frame(&[0xff; 7]).is_err());
    }
}
