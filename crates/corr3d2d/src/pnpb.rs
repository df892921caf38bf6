//! A bounded, validated reader (and writer) of the PNPB v1 benchmark format
//! (`shared/bench/pnp/README.md`): a 16-byte file header, then one record per problem (64-byte
//! header, f64 payload, u8 outlier flags, zero padding to a multiple of 8).
//!
//! Every length comes from the file, so every length is checked before use: the record size
//! must equal `64 + 8 (42 + grid_h grid_w + 10 n) + n` rounded up to 8 and fit in the file,
//! grid dimensions are at most [`MAX_GRID_SIDE`], the problem count is bounded by the file
//! size. Intrinsics must be zero-skew pinhole matrices, all geometry finite.

use geloc_core::{Cam2FromCam1, Intrinsics};
use nalgebra::{Matrix3, Vector3};

use crate::PnpbError;

/// Largest accepted grid side (cells).
pub const MAX_GRID_SIDE: usize = 8192;
const FILE_HEADER: usize = 16;
const RECORD_HEADER: usize = 64;

/// One PNPB problem.
#[derive(Debug, Clone, PartialEq)]
pub struct PnpbProblem {
    /// Problem index within the base seed.
    pub seed: u64,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Grid stride, pixels.
    pub stride: u32,
    /// Grid columns.
    pub grid_w: u32,
    /// Grid rows.
    pub grid_h: u32,
    /// 0 = uniform, 1 = informative.
    pub weight_mode: u32,
    /// Fraction of outliers.
    pub outlier_frac: f64,
    /// Pixel noise, pixels.
    pub sigma_px: f64,
    /// Intrinsics of camera 1.
    pub k1: Intrinsics,
    /// Intrinsics of camera 2.
    pub k2: Intrinsics,
    /// Ground-truth rotation (`X2 = R X1 + t`).
    pub r_gt: Matrix3<f64>,
    /// Ground-truth translation.
    pub t_gt: Vector3<f64>,
    /// Prior rotation.
    pub r_prior: Matrix3<f64>,
    /// Prior translation.
    pub t_prior: Vector3<f64>,
    /// Camera-1 depth grid, row-major, NaN = invalid.
    pub depth: Vec<f64>,
    /// Camera-1 points.
    pub x1: Vec<[f64; 3]>,
    /// Observed pixels in camera 2.
    pub x2: Vec<[f64; 2]>,
    /// Noise-free projections (diagnostic).
    pub x2_clean: Vec<[f64; 2]>,
    /// Grid pixel of each point in camera 1.
    pub uv1: Vec<[f64; 2]>,
    /// Weights (sum 1).
    pub w: Vec<f64>,
    /// Outlier flags.
    pub is_outlier: Vec<bool>,
}

impl PnpbProblem {
    /// The prior as a relative pose (fails when `R_prior` is not a rotation).
    pub fn prior(&self) -> Result<Cam2FromCam1, geloc_core::CoreError> {
        Cam2FromCam1::from_rt(&self.r_prior, &self.t_prior)
    }
}

struct Reader<'a> {
    b: &'a [u8],
    o: usize,
}

impl Reader<'_> {
    fn take(&mut self, n: usize, what: &str) -> Result<&[u8], PnpbError> {
        let end = self.o.checked_add(n).filter(|&e| e <= self.b.len()).ok_or_else(|| {
            PnpbError::Truncated {
                what: what.to_string(),
                start: self.o,
                end: self.o.saturating_add(n),
                len: self.b.len(),
            }
        })?;
        let s = &self.b[self.o..end];
        self.o = end;
        Ok(s)
    }
    fn u32(&mut self, what: &str) -> Result<u32, PnpbError> {
        let s = self.take(4, what)?;
        Ok(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    }
    fn u64(&mut self, what: &str) -> Result<u64, PnpbError> {
        Ok(u64::from(self.u32(what)?) | (u64::from(self.u32(what)?) << 32))
    }
    fn f64s(&mut self, n: usize, what: &str) -> Result<Vec<f64>, PnpbError> {
        let s = self.take(n.saturating_mul(8), what)?;
        Ok(s.chunks_exact(8)
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
            .collect())
    }
}

/// Record size for a grid of `cells` cells and `n` correspondences.
pub fn record_size(cells: usize, n: usize) -> Option<usize> {
    let raw = RECORD_HEADER
        .checked_add(cells.checked_add(n.checked_mul(10)?)?.checked_add(42)?.checked_mul(8)?)?
        .checked_add(n)?;
    raw.checked_add(7).map(|v| v / 8 * 8)
}

fn pairs<const D: usize>(v: &[f64]) -> Vec<[f64; D]> {
    v.chunks_exact(D)
        .map(|c| {
            let mut a = [0.0; D];
            a.copy_from_slice(c);
            a
        })
        .collect()
}

/// Parse a whole PNPB v1 file.
pub fn parse_pnpb(bytes: &[u8]) -> Result<Vec<PnpbProblem>, PnpbError> {
    let mut r = Reader { b: bytes, o: 0 };
    if r.take(4, "file magic")? != b"PNPB" {
        return Err(PnpbError::BadHeader("magic is not \"PNPB\"".into()));
    }
    let version = r.u32("version")?;
    if version != 1 {
        return Err(PnpbError::BadHeader(format!("version {version}, only 1 is supported")));
    }
    let num = r.u32("num_problems")? as usize;
    let header = r.u32("header_bytes")? as usize;
    if header != FILE_HEADER {
        return Err(PnpbError::BadHeader(format!("header_bytes {header}, expected 16")));
    }
    if num > bytes.len() / RECORD_HEADER {
        return Err(PnpbError::BadHeader(format!(
            "num_problems {num} cannot fit in {} bytes",
            bytes.len()
        )));
    }
    let mut out = Vec::with_capacity(num);
    let mut start = FILE_HEADER;
    for rec in 0..num {
        let bad = |what: String| PnpbError::BadRecord { record: rec, what };
        let mut h = Reader { b: bytes, o: start };
        if h.take(4, "record magic")? != b"PNPR" {
            return Err(bad("magic is not \"PNPR\"".into()));
        }
        let record_bytes = h.u32("record_bytes")? as usize;
        let seed = h.u64("seed")?;
        let width = h.u32("width")?;
        let height = h.u32("height")?;
        let stride = h.u32("stride")?;
        let grid_w = h.u32("grid_w")?;
        let grid_h = h.u32("grid_h")?;
        let n = h.u32("n")? as usize;
        let weight_mode = h.u32("weight_mode")?;
        let _reserved = h.u32("reserved")?;
        let hdr = h.f64s(2, "outlier_frac/sigma_px")?;
        if grid_w as usize > MAX_GRID_SIDE || grid_h as usize > MAX_GRID_SIDE {
            return Err(bad(format!("grid {grid_w}x{grid_h} exceeds {MAX_GRID_SIDE}")));
        }
        let cells = grid_w as usize * grid_h as usize;
        let expected = record_size(cells, n).ok_or_else(|| bad(format!("n = {n} overflows")))?;
        if record_bytes != expected {
            return Err(bad(format!(
                "record_bytes {record_bytes} but grid {grid_w}x{grid_h} and n = {n} need {expected}"
            )));
        }
        if start.checked_add(record_bytes).is_none_or(|e| e > bytes.len()) {
            return Err(PnpbError::Truncated {
                what: format!("record {rec}"),
                start,
                end: start.saturating_add(record_bytes),
                len: bytes.len(),
            });
        }
        let k1m = Matrix3::from_row_slice(&h.f64s(9, "K1")?);
        let k2m = Matrix3::from_row_slice(&h.f64s(9, "K2")?);
        let k1 = Intrinsics::from_matrix(&k1m).map_err(|e| bad(format!("K1: {e}")))?;
        let k2 = Intrinsics::from_matrix(&k2m).map_err(|e| bad(format!("K2: {e}")))?;
        let r_gt = Matrix3::from_row_slice(&h.f64s(9, "R_gt")?);
        let t_gt = Vector3::from_column_slice(&h.f64s(3, "t_gt")?);
        let r_prior = Matrix3::from_row_slice(&h.f64s(9, "R_prior")?);
        let t_prior = Vector3::from_column_slice(&h.f64s(3, "t_prior")?);
        if !r_gt
            .iter()
            .chain(t_gt.iter())
            .chain(r_prior.iter())
            .chain(t_prior.iter())
            .all(|v| v.is_finite())
        {
            return Err(bad("non-finite ground-truth or prior pose".into()));
        }
        let depth = h.f64s(cells, "depth grid")?;
        let x1 = pairs::<3>(&h.f64s(3 * n, "X1")?);
        let x2 = pairs::<2>(&h.f64s(2 * n, "x2")?);
        let x2_clean = pairs::<2>(&h.f64s(2 * n, "x2_clean")?);
        let uv1 = pairs::<2>(&h.f64s(2 * n, "uv1")?);
        let w = h.f64s(n, "w")?;
        let is_outlier = h.take(n, "is_outlier")?.iter().map(|&b| b != 0).collect();
        out.push(PnpbProblem {
            seed,
            width,
            height,
            stride,
            grid_w,
            grid_h,
            weight_mode,
            outlier_frac: hdr[0],
            sigma_px: hdr[1],
            k1,
            k2,
            r_gt,
            t_gt,
            r_prior,
            t_prior,
            depth,
            x1,
            x2,
            x2_clean,
            uv1,
            w,
            is_outlier,
        });
        start += record_bytes;
    }
    Ok(out)
}

/// Serialise problems as PNPB v1 (the inverse of [`parse_pnpb`]).
pub fn write_pnpb(problems: &[PnpbProblem]) -> Vec<u8> {
    let mut b = Vec::new();
    b.extend_from_slice(b"PNPB");
    b.extend_from_slice(&1u32.to_le_bytes());
    b.extend_from_slice(&(problems.len() as u32).to_le_bytes());
    b.extend_from_slice(&(FILE_HEADER as u32).to_le_bytes());
    for p in problems {
        let start = b.len();
        let n = p.x1.len();
        let size = record_size(p.depth.len(), n).unwrap_or(0);
        let f = |b: &mut Vec<u8>, v: f64| b.extend_from_slice(&v.to_le_bytes());
        b.extend_from_slice(b"PNPR");
        b.extend_from_slice(&(size as u32).to_le_bytes());
        b.extend_from_slice(&p.seed.to_le_bytes());
        for v in [p.width, p.height, p.stride, p.grid_w, p.grid_h, n as u32, p.weight_mode, 0] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        f(&mut b, p.outlier_frac);
        f(&mut b, p.sigma_px);
        let mat = |b: &mut Vec<u8>, m: &Matrix3<f64>| {
            for r in 0..3 {
                for c in 0..3 {
                    b.extend_from_slice(&m[(r, c)].to_le_bytes());
                }
            }
        };
        mat(&mut b, &p.k1.matrix());
        mat(&mut b, &p.k2.matrix());
        mat(&mut b, &p.r_gt);
        p.t_gt.iter().for_each(|&v| f(&mut b, v));
        mat(&mut b, &p.r_prior);
        p.t_prior.iter().for_each(|&v| f(&mut b, v));
        p.depth.iter().for_each(|&v| f(&mut b, v));
        p.x1.iter().flatten().for_each(|&v| f(&mut b, v));
        for arr in [&p.x2, &p.x2_clean, &p.uv1] {
            arr.iter().flatten().for_each(|&v| f(&mut b, v));
        }
        p.w.iter().for_each(|&v| f(&mut b, v));
        b.extend(p.is_outlier.iter().map(|&o| u8::from(o)));
        b.resize(start + size, 0);
    }
    b
}
