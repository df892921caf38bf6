//! Carrying out crops and rescales on depth maps and RGB buffers.
//!
//! Both use the pixel mapping that the new K encodes: output pixel centre u maps to input
//! pixel-centre coordinate `(u + left_final + 0.5 + off) / s - 0.5 + left_pp` (see
//! [`Rescale::to_input`]).
//!
//! * Depth: nearest neighbour, the input pixel whose cell contains that point. This differs
//!   from DUSt3R's `cv2.INTER_NEAREST`, which samples `floor(u * in / out)` and so shifts the
//!   depth by up to half an input pixel relative to K (fixed here, not copied).
//! * RGB: `HxWx3` u8 row-major, separable [`Filter`] (PIL kernels), rounded and clamped.

use crate::resolution::filter::{taps, Filter};
use crate::resolution::{CropBox, CropResizePlan, Rescale};
use crate::{CoreError, DepthMap};

fn check_chain(src: &CropBox, rescale: &Rescale, dst: &CropBox) -> Result<(), CoreError> {
    if (src.width, src.height) != (rescale.in_w, rescale.in_h) {
        return Err(CoreError::InvalidGeometry(format!(
            "rescale input {}x{} does not match the source window {src:?}",
            rescale.in_w, rescale.in_h
        )));
    }
    dst.check_inside(rescale.out_w, rescale.out_h)
}

/// Nearest-neighbour depth for window `src` of `depth`, rescaled by `rescale`, window `dst`
/// of the rescaled image.
pub fn depth_nearest(
    depth: &DepthMap,
    src: &CropBox,
    rescale: &Rescale,
    dst: &CropBox,
) -> Result<DepthMap, CoreError> {
    src.check_inside(depth.width(), depth.height())?;
    check_chain(src, rescale, dst)?;
    let (ox, oy) = rescale.offset();
    let index = |o: usize, off: f64, start: usize, len: usize| {
        let e = ((o as f64 + 0.5 + off) / rescale.scale).floor();
        start + e.clamp(0.0, (len - 1) as f64) as usize
    };
    let cols: Vec<usize> =
        (0..dst.width).map(|u| index(u + dst.left, ox, src.left, src.width)).collect();
    let mut out = Vec::with_capacity(dst.width * dst.height);
    let data = depth.data();
    for v in 0..dst.height {
        let row = index(v + dst.top, oy, src.top, src.height) * depth.width();
        out.extend(cols.iter().map(|&c| data[row + c]));
    }
    Ok(DepthMap::from_clean(dst.width, dst.height, out))
}

/// The depth map of a plan's output.
pub fn apply_plan_depth(depth: &DepthMap, plan: &CropResizePlan) -> Result<DepthMap, CoreError> {
    check_input(depth.width(), depth.height(), plan)?;
    depth_nearest(depth, &plan.pp_crop, &plan.rescale, &plan.final_crop)
}

/// A crop of a depth map (exact copy).
pub fn crop_depth(depth: &DepthMap, crop: &CropBox) -> Result<DepthMap, CoreError> {
    depth.crop(crop.left, crop.top, crop.width, crop.height)
}

fn check_input(width: usize, height: usize, plan: &CropResizePlan) -> Result<(), CoreError> {
    if (width, height) != (plan.input_width, plan.input_height) {
        return Err(CoreError::InvalidGeometry(format!(
            "{width}x{height} input for a plan made for {}x{}",
            plan.input_width, plan.input_height
        )));
    }
    Ok(())
}

fn check_rgb(rgb: &[u8], width: usize, height: usize) -> Result<(), CoreError> {
    let expected = width
        .checked_mul(height)
        .and_then(|n| n.checked_mul(3))
        .ok_or_else(|| CoreError::InvalidGeometry(format!("RGB {width}x{height} overflows")))?;
    if rgb.len() != expected {
        return Err(CoreError::SizeMismatch { what: "RGB buffer", expected, got: rgb.len() });
    }
    Ok(())
}

/// A crop of an `HxWx3` RGB buffer (exact copy).
pub fn crop_rgb(
    rgb: &[u8],
    width: usize,
    height: usize,
    crop: &CropBox,
) -> Result<Vec<u8>, CoreError> {
    check_rgb(rgb, width, height)?;
    crop.check_inside(width, height)?;
    let mut out = Vec::with_capacity(crop.width * crop.height * 3);
    for v in crop.top..crop.bottom() {
        let row = (v * width + crop.left) * 3;
        out.extend_from_slice(&rgb[row..row + crop.width * 3]);
    }
    Ok(out)
}

/// Window `src` of an `HxWx3` RGB buffer, rescaled by `rescale` with `filter`, window `dst`
/// of the rescaled image. Taps never reach outside `src` (as PIL resizing the cropped image).
#[allow(clippy::too_many_arguments)]
pub fn resample_rgb(
    rgb: &[u8],
    width: usize,
    height: usize,
    src: &CropBox,
    rescale: &Rescale,
    dst: &CropBox,
    filter: Filter,
) -> Result<Vec<u8>, CoreError> {
    check_rgb(rgb, width, height)?;
    src.check_inside(width, height)?;
    check_chain(src, rescale, dst)?;
    let (ox, oy) = rescale.offset();
    let htaps = taps(filter, dst.width, src.width, rescale.scale, ox + dst.left as f64);
    let vtaps = taps(filter, dst.height, src.height, rescale.scale, oy + dst.top as f64);
    // Source rows (inside the window) that the vertical pass reads.
    let r0 = vtaps.iter().map(|t| t.0).min().unwrap_or(0);
    let r1 = vtaps.iter().map(|t| t.0 + t.1.len()).max().unwrap_or(0);
    let mut mid = vec![0f32; (r1 - r0) * dst.width * 3];
    for (ri, r) in (r0..r1).enumerate() {
        let row = &rgb[((src.top + r) * width + src.left) * 3..][..src.width * 3];
        for (u, (start, w)) in htaps.iter().enumerate() {
            let mut acc = [0f32; 3];
            for (k, wk) in w.iter().enumerate() {
                let p = &row[(start + k) * 3..(start + k) * 3 + 3];
                for c in 0..3 {
                    acc[c] += wk * f32::from(p[c]);
                }
            }
            mid[(ri * dst.width + u) * 3..][..3].copy_from_slice(&acc);
        }
    }
    let mut out = vec![0u8; dst.width * dst.height * 3];
    for (v, (start, w)) in vtaps.iter().enumerate() {
        for u in 0..dst.width {
            let mut acc = [0f32; 3];
            for (k, wk) in w.iter().enumerate() {
                let p = &mid[((start + k - r0) * dst.width + u) * 3..][..3];
                for c in 0..3 {
                    acc[c] += wk * p[c];
                }
            }
            for c in 0..3 {
                out[(v * dst.width + u) * 3 + c] = acc[c].round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    Ok(out)
}

/// The RGB output of a plan (use [`Filter::dust3r`]`(plan.rescale.scale)` for DUSt3R's
/// choice of filter).
pub fn apply_plan_rgb(
    rgb: &[u8],
    width: usize,
    height: usize,
    plan: &CropResizePlan,
    filter: Filter,
) -> Result<Vec<u8>, CoreError> {
    check_input(width, height, plan)?;
    resample_rgb(rgb, width, height, &plan.pp_crop, &plan.rescale, &plan.final_crop, filter)
}
