//! Checker inputs built from geloc-synth scenes (exact ground truth), with optional fault
//! injection: the convention errors the checker must find on real data, applied to otherwise
//! correct views. Used by the tests, by `geloc check --synth` and by demos.

use geloc_core::{DepthMap, Intrinsics, WorldFromCam};
use geloc_synth::{Frame, Rig, Scene, SceneSpec};

use crate::{GridView, QaError};

/// A fault injected into every view of a synthetic dataset (or one view where stated).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fault {
    /// Correct data.
    None,
    /// Poses stored as world-to-camera but read as camera-to-world.
    WorldToCamera,
    /// Depth in millimetres read as metres (every depth times 1000).
    DepthMillimetres,
    /// Intrinsics of an image twice as large (`fx, fy` doubled, `c' = 2c + 0.5`).
    WrongResolutionK,
    /// Principal point shifted by `(dx, dx)` pixels.
    PrincipalOffset(f64),
    /// View `i`'s depth map corrupted (rows in reverse order).
    CorruptDepth(usize),
    /// Each view carries the depth of the next frame (the last one keeps its own).
    DepthOffByOne,
}

/// Views of one synthetic scene plus the images (for the report's gallery).
#[derive(Debug, Clone)]
pub struct SynthSet {
    /// The views, frame order.
    pub views: Vec<GridView>,
    /// RGB of each view, `height x width x 3`.
    pub rgb: Vec<Vec<u8>>,
}

impl SynthSet {
    /// Pairs (i, i + step) for every i.
    pub fn chain(&self, step: usize) -> Vec<(usize, usize)> {
        (0..self.views.len().saturating_sub(step)).map(|i| (i, i + step)).collect()
    }
}

fn scaled_depth(d: &DepthMap, s: f32) -> Result<DepthMap, QaError> {
    let data: Vec<f32> = d.data().iter().map(|&z| z * s).collect();
    Ok(DepthMap::from_f32(d.width(), d.height(), data)?.0)
}

fn flipped_depth(d: &DepthMap) -> Result<DepthMap, QaError> {
    let (w, h) = (d.width(), d.height());
    let mut data = Vec::with_capacity(w * h);
    for v in (0..h).rev() {
        data.extend_from_slice(&d.data()[v * w..(v + 1) * w]);
    }
    Ok(DepthMap::from_f32(w, h, data)?.0)
}

/// Render `frames` frames of `rig` at `width x height` (scene seed `seed`) as dataset
/// `dataset`, scene `scene`, with `fault` injected.
#[allow(clippy::too_many_arguments)]
pub fn synth_set(
    dataset: &str,
    scene: &str,
    rig: Rig,
    frames: usize,
    width: usize,
    height: usize,
    seed: u64,
    metric: bool,
    fault: Fault,
) -> Result<SynthSet, QaError> {
    let sc = Scene::generate(&SceneSpec::new(rig, frames, width, height, seed))?;
    let rendered: Vec<Frame> = (0..frames).map(|i| sc.render_frame(i)).collect::<Result<_, _>>()?;
    let mut views = Vec::with_capacity(frames);
    let mut rgb = Vec::with_capacity(frames);
    for (i, f) in rendered.iter().enumerate() {
        let key = format!("{dataset}/{scene}/{i:06}");
        let mut k: Intrinsics = f.intrinsics;
        let mut pose: WorldFromCam = f.world_from_cam;
        let mut depth = f.depth.clone();
        match fault {
            Fault::None => {}
            Fault::WorldToCamera => pose = f.world_from_cam.inverse().relabel(),
            Fault::DepthMillimetres => depth = scaled_depth(&f.depth, 1000.0)?,
            Fault::WrongResolutionK => {
                k = Intrinsics::new(k.fx * 2.0, k.fy * 2.0, 2.0 * k.cx + 0.5, 2.0 * k.cy + 0.5)?
            }
            Fault::PrincipalOffset(dx) => k = Intrinsics::new(k.fx, k.fy, k.cx + dx, k.cy + dx)?,
            Fault::CorruptDepth(j) if j == i => depth = flipped_depth(&f.depth)?,
            Fault::CorruptDepth(_) => {}
            Fault::DepthOffByOne => {
                if let Some(next) = rendered.get(i + 1) {
                    depth = next.depth.clone();
                }
            }
        }
        views.push(GridView::from_depth(&key, f.width, f.height, k, pose, metric, Some(&depth))?);
        rgb.push(f.rgb.clone());
    }
    Ok(SynthSet { views, rgb })
}
