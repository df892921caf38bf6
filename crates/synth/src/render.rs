//! Rendering frames: RGB (u8, row-major HxWx3) and f32 z-depth through every pixel centre.
//!
//! One ray per pixel centre (no anti-aliasing, so RGB and depth sample the same point).
//! Shading is Lambertian with one directional light plus ambient, no shadows; misses get a
//! sky gradient. A frame is rendered serially; [`Scene::render_all`] renders frames in
//! parallel with rayon. Each pixel is a pure function of the scene, so the output does not
//! depend on the number of threads.

use geloc_core::{DepthMap, Intrinsics, WorldFromCam};
use rayon::prelude::*;

use crate::scene::{view_ray, Scene};
use crate::SynthError;

/// A rendered frame with its exact ground truth.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Frame index within the scene.
    pub index: usize,
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// RGB, row-major, 3 bytes per pixel: `rgb[3 * (v * width + u) + c]`.
    pub rgb: Vec<u8>,
    /// z-depth in metres (0 = invalid: sky or hole), row-major.
    pub depth: DepthMap,
    /// Pixel-centre intrinsics.
    pub intrinsics: Intrinsics,
    /// Camera-to-world pose (OpenCV axes).
    pub world_from_cam: WorldFromCam,
    /// Camera name within the rig.
    pub camera: &'static str,
    /// Time step / pair index.
    pub group: usize,
}

const AMBIENT: f64 = 0.35;
const DIFFUSE: f64 = 0.65;
const HOLE_DARKEN: f64 = 0.3;

impl Scene {
    /// Render frame `i` (serially, on the calling thread).
    pub fn render_frame(&self, i: usize) -> Result<Frame, SynthError> {
        let view = *self.view(i)?;
        let (w, h) = (self.spec().width, self.spec().height);
        let mut rgb = Vec::with_capacity(w * h * 3);
        let mut depth = Vec::with_capacity(w * h);
        let light = self.light();
        for v in 0..h {
            for u in 0..w {
                let ray = view_ray(&view, u as f64, v as f64);
                let (color, z) = match self.cast(&ray) {
                    Some(s) => {
                        let obj = &self.objects()[s.object];
                        let lambert = s.hit.normal.dot(&light).max(0.0);
                        let mut shade = AMBIENT + DIFFUSE * lambert;
                        if s.in_hole {
                            shade *= HOLE_DARKEN;
                        }
                        let c = obj.texture.color(s.hit.uv).map(|x| x * shade);
                        (c, if s.in_hole { 0.0 } else { s.hit.t as f32 })
                    }
                    None => (sky(&ray.dir), 0.0),
                };
                rgb.extend(color.iter().map(|&x| to_u8(x)));
                depth.push(z);
            }
        }
        let (depth, _) = DepthMap::from_f32(w, h, depth)?;
        Ok(Frame {
            index: i,
            width: w,
            height: h,
            rgb,
            depth,
            intrinsics: view.intrinsics,
            world_from_cam: view.world_from_cam,
            camera: view.camera,
            group: view.group,
        })
    }

    /// Render every frame in parallel (rayon's global pool), in frame order.
    pub fn render_all(&self) -> Result<Vec<Frame>, SynthError> {
        (0..self.len()).into_par_iter().map(|i| self.render_frame(i)).collect()
    }
}

/// Sky colour by elevation of the (world, z-up) ray direction.
fn sky(dir: &nalgebra::Vector3<f64>) -> [f64; 3] {
    let e = (dir.z / dir.norm()).clamp(0.0, 1.0);
    let horizon = [0.82, 0.86, 0.92];
    let zenith = [0.32, 0.52, 0.86];
    [0, 1, 2].map(|k| horizon[k] + (zenith[k] - horizon[k]) * e)
}

fn to_u8(x: f64) -> u8 {
    (x.clamp(0.0, 1.0) * 255.0).round() as u8
}
