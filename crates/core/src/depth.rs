//! Z-depth maps: f32 distance along the optical axis, 0 = invalid.
//!
//! Values that are NaN, infinite or negative never leave ingest: the constructors in
//! this module *zero* them (mark invalid) and report how many were zeroed, so callers
//! can count them. Row-major, `data[v * width + u]`.

use crate::CoreError;

/// A z-depth map (row-major f32, 0 = invalid).
#[derive(Debug, Clone, PartialEq)]
pub struct DepthMap {
    width: usize,
    height: usize,
    data: Vec<f32>,
}

/// Outcome of building a depth map from raw values.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Sanitized {
    /// Values that were NaN or infinite and were set to 0.
    pub non_finite: usize,
    /// Values that were negative and were set to 0.
    pub negative: usize,
}

impl DepthMap {
    /// From f32 values; NaN, infinities and negatives are zeroed and counted.
    pub fn from_f32(
        width: usize,
        height: usize,
        mut data: Vec<f32>,
    ) -> Result<(Self, Sanitized), CoreError> {
        check_len(width, height, data.len())?;
        let mut s = Sanitized::default();
        for v in &mut data {
            if !v.is_finite() {
                s.non_finite += 1;
                *v = 0.0;
            } else if *v < 0.0 {
                s.negative += 1;
                *v = 0.0;
            }
        }
        Ok((Self { width, height, data }, s))
    }

    /// From u16 values times `scale` (e.g. 0.001 for millimetres); 0 stays invalid.
    pub fn from_u16(
        width: usize,
        height: usize,
        data: &[u16],
        scale: f64,
    ) -> Result<Self, CoreError> {
        check_len(width, height, data.len())?;
        if !scale.is_finite() || scale <= 0.0 {
            return Err(CoreError::InvalidGeometry(format!(
                "depth scale must be positive, got {scale}"
            )));
        }
        let data = data.iter().map(|&d| (f64::from(d) * scale) as f32).collect();
        Ok(Self { width, height, data })
    }

    /// An all-invalid map.
    pub fn zeros(width: usize, height: usize) -> Self {
        Self { width, height, data: vec![0.0; width * height] }
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }
    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }
    /// Row-major values.
    pub fn data(&self) -> &[f32] {
        &self.data
    }
    /// Mutable row-major values (callers keep the invariant: finite, >= 0).
    pub fn data_mut(&mut self) -> &mut [f32] {
        &mut self.data
    }
    /// Depth at integer pixel (u, v); `None` outside the map or where invalid.
    pub fn get(&self, u: usize, v: usize) -> Option<f32> {
        if u >= self.width || v >= self.height {
            return None;
        }
        let d = self.data[v * self.width + u];
        (d > 0.0).then_some(d)
    }
    /// Number of valid (> 0) pixels.
    pub fn valid_count(&self) -> usize {
        self.data.iter().filter(|&&d| d > 0.0).count()
    }
}

fn check_len(width: usize, height: usize, got: usize) -> Result<(), CoreError> {
    let expected = width.checked_mul(height).ok_or_else(|| {
        CoreError::InvalidGeometry(format!("depth size {width}x{height} overflows"))
    })?;
    if expected != got {
        return Err(CoreError::SizeMismatch { what: "depth map", expected, got });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sanitizes_and_counts() {
        let (d, s) = DepthMap::from_f32(2, 2, vec![1.0, f32::NAN, -2.0, f32::INFINITY]).unwrap();
        assert_eq!(d.data(), &[1.0, 0.0, 0.0, 0.0]);
        assert_eq!(s, Sanitized { non_finite: 2, negative: 1 });
        assert_eq!(d.valid_count(), 1);
        assert!(DepthMap::from_f32(3, 2, vec![0.0; 5]).is_err());
    }

    #[test]
    fn u16_millimetres() {
        let d = DepthMap::from_u16(2, 1, &[0, 1500], 0.001).unwrap();
        assert_eq!(d.get(0, 0), None);
        assert!((d.get(1, 0).unwrap() - 1.5).abs() < 1e-7);
    }
}
