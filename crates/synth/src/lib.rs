//! `geloc-synth`: deterministic procedural scenes with exact ground truth.
//!
//! A [`SceneSpec`] (rig, frame count, image size, seed) generates a [`Scene`]: textured
//! primitives (bounded planes, oriented boxes, spheres with checker / stripe / value-noise
//! textures), optional depth holes, and one camera per frame placed like the dataset the
//! [`Rig`] imitates. Rendering casts one analytic ray per pixel centre and returns a [`Frame`]:
//! RGB (u8, HxWx3), f32 z-depth (distance along the optical axis; 0 = sky or hole),
//! pixel-centre [`geloc_core::Intrinsics`] and an OpenCV [`geloc_core::WorldFromCam`].
//! [`Scene::depth_at`] gives the exact depth at any sub-pixel location.
//!
//! ```
//! use geloc_synth::{Rig, Scene, SceneSpec};
//! let scene = Scene::generate(&SceneSpec::new(Rig::Orbit, 4, 64, 48, 7)).unwrap();
//! let frame = scene.render_frame(0).unwrap();
//! assert_eq!(frame.rgb.len(), 64 * 48 * 3);
//! assert!(frame.depth.valid_count() > 0);
//! ```
//!
//! Determinism: the same spec gives bit-identical scenes and frames on any number of threads
//! (frames render independently; [`Scene::render_all`] uses rayon). Values depend on the
//! platform's libm only through `sin`/`cos`/`atan2`/`asin`, used when placing cameras and
//! texturing spheres. [`neutral`] writes the on-disk layout of `geloc synth`.
//!
//! Modules: [`scene`] (spec, generation, ray casting), [`bvh`] (culling), [`render`] (frames), [`rig`] (rigs and
//! camera helpers), [`primitives`], [`texture`], [`neutral`] (files); per-rig content lives
//! in a private `worlds` module.

pub mod bvh;
pub mod error;
pub mod neutral;
pub mod primitives;
pub mod render;
pub mod rig;
pub mod scene;
pub mod texture;
mod worlds;

pub use error::SynthError;
pub use render::Frame;
pub use rig::{Rig, DRIVE_CAMERAS, STEREO_BASELINE};
pub use scene::{Hole, Scene, SceneObject, SceneSpec, SurfaceHit, View};
