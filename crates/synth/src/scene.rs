//! Scene specification, generation and analytic ray casting.
//!
//! [`Scene::generate`] turns a [`SceneSpec`] into objects (textured primitives), depth holes
//! and one [`View`] (intrinsics + `world_from_cam`) per frame. Generation is a pure function of
//! the spec: three ChaCha8 streams seeded by `spec.seed` drive the content (stream 1), the
//! cameras (stream 2) and the holes (stream 3).
//!
//! Ground truth: the ray through sub-pixel (u, v) of view i is `eye + t * R ((u - cx) / fx,
//! (v - cy) / fy, 1)`, so the parameter `t` of the nearest hit *is* the z-depth (distance along
//! the optical axis). [`Scene::depth_at`] evaluates it at any sub-pixel location; the rendered
//! depth map is the same function at pixel centres, rounded to f32. Depth is invalid (0 / None)
//! where the ray hits nothing (sky) or the hit point lies inside a hole ball (a region where a
//! depth sensor would return nothing; the RGB there is rendered darkened).

use geloc_core::{Intrinsics, WorldFromCam};
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::bvh::Bvh;
use crate::primitives::{Hit, Ray, Shape};
use crate::texture::Texture;
use crate::{worlds, Rig, SynthError};

/// What to generate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SceneSpec {
    /// Scene family and camera motion.
    pub rig: Rig,
    /// Number of frames (views), 1..=[`SceneSpec::MAX_FRAMES`]; even for [`Rig::Stereo`].
    pub frames: usize,
    /// Image width in pixels, 1..=[`SceneSpec::MAX_SIDE`].
    pub width: usize,
    /// Image height in pixels, 1..=[`SceneSpec::MAX_SIDE`].
    pub height: usize,
    /// Seed of every random choice.
    pub seed: u64,
    /// Whether to cut depth holes (sensor-style invalid regions) into the depth maps.
    pub holes: bool,
}

impl SceneSpec {
    /// Largest accepted frame count.
    pub const MAX_FRAMES: usize = 100_000;
    /// Largest accepted image side, pixels.
    pub const MAX_SIDE: usize = 8192;
    /// Largest accepted width * height.
    pub const MAX_PIXELS: usize = 1 << 25;

    /// A spec with depth holes enabled.
    pub fn new(rig: Rig, frames: usize, width: usize, height: usize, seed: u64) -> Self {
        Self { rig, frames, width, height, seed, holes: true }
    }

    /// Check the ranges documented on the fields.
    pub fn validate(&self) -> Result<(), SynthError> {
        if self.frames == 0 || self.frames > Self::MAX_FRAMES {
            return Err(SynthError::InvalidSpec(format!(
                "frames must be in 1..={}, got {}",
                Self::MAX_FRAMES,
                self.frames
            )));
        }
        if self.rig == Rig::Stereo && self.frames % 2 != 0 {
            return Err(SynthError::InvalidSpec(format!(
                "the stereo rig renders pairs (left, right): frames must be even, got {}",
                self.frames
            )));
        }
        for (name, v) in [("width", self.width), ("height", self.height)] {
            if v == 0 || v > Self::MAX_SIDE {
                return Err(SynthError::InvalidSpec(format!(
                    "{name} must be in 1..={}, got {v}",
                    Self::MAX_SIDE
                )));
            }
        }
        if self.width * self.height > Self::MAX_PIXELS {
            return Err(SynthError::InvalidSpec(format!(
                "width * height = {} exceeds {}",
                self.width * self.height,
                Self::MAX_PIXELS
            )));
        }
        Ok(())
    }
}

/// A textured primitive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneObject {
    /// Geometry.
    pub shape: Shape,
    /// Surface texture.
    pub texture: Texture,
}

/// A ball of world space inside which surface hits get no depth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hole {
    /// Centre (on a visible surface).
    pub center: Point3<f64>,
    /// Radius, metres.
    pub radius: f64,
}

/// One frame's camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// Pixel-centre intrinsics.
    pub intrinsics: Intrinsics,
    /// Camera-to-world pose (OpenCV axes).
    pub world_from_cam: WorldFromCam,
    /// Camera name within the rig ("main", "front", "left", ...).
    pub camera: &'static str,
    /// Time step / pair index the frame belongs to (drive: i / 5, stereo: i / 2, else i).
    pub group: usize,
}

/// The nearest surface along a ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceHit {
    /// Geometric hit.
    pub hit: Hit,
    /// Index into [`Scene::objects`].
    pub object: usize,
    /// Whether the hit point lies in a depth hole.
    pub in_hole: bool,
}

/// A generated scene: content plus one view per frame.
#[derive(Debug, Clone)]
pub struct Scene {
    spec: SceneSpec,
    objects: Vec<SceneObject>,
    shapes: Vec<Shape>,
    bvh: Bvh,
    holes: Vec<Hole>,
    light: Vector3<f64>,
    views: Vec<View>,
}

/// Smallest ray parameter counted as a hit (metres of z-depth).
pub const T_MIN: f64 = 1e-6;

impl Scene {
    /// Generate the scene described by `spec` (validated first).
    pub fn generate(spec: &SceneSpec) -> Result<Self, SynthError> {
        spec.validate()?;
        let mut content_rng = stream(spec.seed, 1);
        let mut camera_rng = stream(spec.seed, 2);
        let built = worlds::build(spec, &mut content_rng, &mut camera_rng)?;
        let shapes: Vec<Shape> = built.objects.iter().map(|o| o.shape).collect();
        let bvh = Bvh::build(&shapes);
        let mut scene = Scene {
            spec: *spec,
            objects: built.objects,
            shapes,
            bvh,
            holes: Vec::new(),
            light: built.light.normalize(),
            views: built.views,
        };
        if scene.views.len() != spec.frames {
            return Err(SynthError::InvalidSpec(format!(
                "rig {} produced {} views for {} frames",
                spec.rig,
                scene.views.len(),
                spec.frames
            )));
        }
        if spec.holes {
            scene.holes =
                scene.place_holes(&mut stream(spec.seed, 3), worlds::hole_count(spec.rig));
        }
        Ok(scene)
    }

    /// The spec the scene was generated from.
    pub fn spec(&self) -> &SceneSpec {
        &self.spec
    }
    /// The textured primitives.
    pub fn objects(&self) -> &[SceneObject] {
        &self.objects
    }
    /// The depth holes.
    pub fn holes(&self) -> &[Hole] {
        &self.holes
    }
    /// Unit direction towards the light (world).
    pub fn light(&self) -> Vector3<f64> {
        self.light
    }
    /// All views, in frame order.
    pub fn views(&self) -> &[View] {
        &self.views
    }
    /// Number of frames.
    pub fn len(&self) -> usize {
        self.views.len()
    }
    /// Whether the scene has no frames (never true for a generated scene).
    pub fn is_empty(&self) -> bool {
        self.views.is_empty()
    }
    /// View of frame `i`.
    pub fn view(&self, i: usize) -> Result<&View, SynthError> {
        self.views.get(i).ok_or(SynthError::FrameOutOfRange { index: i, frames: self.views.len() })
    }

    /// The ray of frame `i` through sub-pixel (u, v); its parameter is z-depth in that camera.
    pub fn camera_ray(&self, i: usize, u: f64, v: f64) -> Result<Ray, SynthError> {
        Ok(view_ray(self.view(i)?, u, v))
    }

    /// Nearest surface hit along `ray` with `t > T_MIN` (smallest `t`; an exact tie goes to
    /// the smaller object index).
    pub fn cast(&self, ray: &Ray) -> Option<SurfaceHit> {
        self.bvh.nearest(&self.shapes, ray, T_MIN).map(|(hit, object)| {
            let p = ray.origin + ray.dir * hit.t;
            let in_hole = self.holes.iter().any(|h| (p - h.center).norm() < h.radius);
            SurfaceHit { hit, object, in_hole }
        })
    }

    /// Analytic z-depth of frame `i` at sub-pixel (u, v) (pixel-centre convention);
    /// `Ok(None)` for sky and holes.
    pub fn depth_at(&self, i: usize, u: f64, v: f64) -> Result<Option<f64>, SynthError> {
        let ray = self.camera_ray(i, u, v)?;
        Ok(self.cast(&ray).filter(|h| !h.in_hole).map(|h| h.hit.t))
    }

    /// Distance from `p` to the nearest object surface (independent of ray casting).
    pub fn surface_distance(&self, p: &Point3<f64>) -> f64 {
        self.objects.iter().map(|o| o.shape.surface_distance(p)).fold(f64::INFINITY, f64::min)
    }

    /// Place `n` holes centred on surfaces seen by random frames at random pixels.
    fn place_holes(&self, rng: &mut ChaCha8Rng, n: usize) -> Vec<Hole> {
        let mut holes = Vec::with_capacity(n);
        let (w, h) = (self.spec.width as f64, self.spec.height as f64);
        for _ in 0..n * 4 {
            if holes.len() == n {
                break;
            }
            let i = rng.gen_range(0..self.views.len());
            let u = rng.gen_range(0.1..0.9) * w;
            let v = rng.gen_range(0.1..0.9) * h;
            let view = &self.views[i];
            let ray = view_ray(view, u, v);
            if let Some(s) = self.cast(&ray) {
                let radius = (s.hit.t * rng.gen_range(0.02..0.05)).clamp(0.03, 1.0);
                holes.push(Hole { center: ray.origin + ray.dir * s.hit.t, radius });
            }
        }
        holes
    }
}

/// The camera ray of `view` through sub-pixel (u, v), parameterised by z-depth.
pub fn view_ray(view: &View, u: f64, v: f64) -> Ray {
    let k = &view.intrinsics;
    let d_cam = Vector3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
    Ray {
        origin: Point3::from(view.world_from_cam.translation()),
        dir: view.world_from_cam.apply_vector(&d_cam),
    }
}

fn stream(seed: u64, id: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(id);
    rng
}
