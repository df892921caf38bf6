//! ScanNet++ DSLR frames: `dslr/resized_images/<name>` (fisheye JPEG), the anonymisation mask
//! `dslr/resized_anon_masks/<stem>.png` (255 valid, 0 anonymised), the `dslr/colmap/` model
//! (`OPENCV_FISHEYE`, or an already undistorted `PINHOLE` / `SIMPLE_PINHOLE`) and depth
//! rendered from `scans/mesh_aligned_0.05.ply`, as DUSt3R's `preprocess_scannetpp.py` does.
//!
//! Per frame: the COLMAP camera is converted to the pixel-centre convention (cx, cy - 0.5,
//! `geloc_core::convert::colmap`), the image and mask are undistorted to the pinhole camera of
//! [`crate::undistort::pinhole_for_fisheye`] (bilinear, fixed point at 1/2048 px; mask values
//! below 255 become 0), the depth is rendered from the mesh into that pinhole camera with
//! [`crate::raster::render_depth`] (z-buffer, no back-face culling, znear 0.05 m, zfar 20 m,
//! as DUSt3R's pyrender call with `SKIP_CULL_FACES`), and zeroed where the undistorted mask
//! is below 255 (DUSt3R: `depth[mask < 255] = 0`). The delivered K is that pinhole camera in
//! the pixel-centre convention: DUSt3R stores it +0.5 px (COLMAP convention) and its loaders
//! read it as OpenCV, which this adapter does not copy. The undistorted RGB is re-encoded as
//! PNG (lossless). Skip reasons: `missing_mesh` / `bad_mesh` (every DSLR frame of the scene),
//! `unsupported_camera`, `invalid_intrinsics`, `size_mismatch`, `missing_mask` / `bad_mask` /
//! `mask_size_mismatch`, `bad_image`, `missing_image`, `invalid_pose`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use geloc_core::convert::colmap::{opencv_from_colmap, pinhole_intrinsics, world_from_cam};
use geloc_core::{DepthMap, Intrinsics};

use super::NAME;
use crate::adapter::{DepthSource, RawView, RgbImage, SceneRef};
use crate::adapters::common::{load_rgb, read_mask_png, Fault, ScratchPool};
use crate::error::ErrorKind;
use crate::formats::colmap::{Camera, CameraModel, Image};
use crate::formats::image_size::ImageEncoding;
use crate::formats::ply::{read_ply, PlyMesh};
use crate::limits::Limits;
use crate::raster::{render_depth_with, RasterCamera, RasterScratch};
use crate::undistort::{pinhole_for_fisheye, Fisheye, UndistortMap};

/// pyrender near / far planes of DUSt3R's preprocessing (scannetpp `render.yml`).
pub const ZNEAR: f64 = 0.05;
/// Far plane, metres.
pub const ZFAR: f64 = 20.0;

/// The scan mesh path of a scene directory.
pub fn mesh_path(scene_dir: &Path) -> PathBuf {
    scene_dir.join("scans").join("mesh_aligned_0.05.ply")
}

/// Per-camera undistortion: the delivered pinhole K and the resampling map (None: the camera
/// is already a pinhole).
type CameraPlan = (Intrinsics, Option<UndistortMap>);

/// Reads the DSLR frames of one scene.
pub(crate) struct DslrReader<'a> {
    pub scene: &'a SceneRef,
    pub ddir: PathBuf,
    pub mdir: PathBuf,
    pub mesh: Result<PlyMesh, Fault>,
    pub mesh_file: PathBuf,
    pub plans: BTreeMap<u32, Result<CameraPlan, Fault>>,
    /// The rasteriser's buffers, reused from view to view.
    raster: ScratchPool<RasterScratch>,
}

impl<'a> DslrReader<'a> {
    /// Loads the mesh of `scene` (errors become per-frame skips).
    pub fn new(scene: &'a SceneRef, scene_dir: &Path, limits: &Limits) -> Self {
        let mp = mesh_path(scene_dir);
        let mesh = if !mp.is_file() {
            Err(Fault::new(&mp, "missing_mesh", "scan mesh not found (needed for DSLR depth)"))
        } else {
            read_ply(&mp, limits).map_err(|e| Fault::new(&mp, "bad_mesh", e)).and_then(|m| {
                if m.faces.is_empty() {
                    Err(Fault::new(&mp, "bad_mesh", format!("{}: no faces", mp.display())))
                } else {
                    Ok(m)
                }
            })
        };
        let ddir = scene_dir.join("dslr");
        let mdir = ddir.join("colmap");
        Self {
            scene,
            ddir,
            mdir,
            mesh,
            mesh_file: mp,
            plans: BTreeMap::new(),
            raster: ScratchPool::default(),
        }
    }

    /// Builds the plan of `cam` unless it exists (before the frames are read in parallel).
    pub fn prepare(&mut self, cam: &Camera) {
        let cams_file = self.mdir.join("cameras.*");
        self.plans.entry(cam.id).or_insert_with(|| {
            let (w, h) = (cam.width as usize, cam.height as usize);
            match (cam.model, cam.params.as_slice()) {
                (CameraModel::OpenCvFisheye, [fx, fy, cx, cy, k1, k2, k3, k4]) => {
                    let pp = opencv_from_colmap(&Intrinsics { fx: *fx, fy: *fy, cx: *cx, cy: *cy });
                    let fish =
                        Fisheye { fx: *fx, fy: *fy, cx: pp.cx, cy: pp.cy, k: [*k1, *k2, *k3, *k4] };
                    let k = pinhole_for_fisheye(&fish, w, h)
                        .map_err(|e| Fault::new(&cams_file, "invalid_intrinsics", e))?;
                    Ok((k, Some(UndistortMap::new(&fish, &k, w, h))))
                }
                (CameraModel::Pinhole | CameraModel::SimplePinhole, p) => {
                    let k = pinhole_intrinsics(cam.model.name(), p)
                        .map_err(|e| Fault::new(&cams_file, "invalid_intrinsics", e))?;
                    Ok((k, None))
                }
                (m, _) => Err(Fault::new(
                    &cams_file,
                    "unsupported_camera",
                    format!(
                        "DSLR camera {} is {}, not OPENCV_FISHEYE or PINHOLE",
                        cam.id,
                        m.name()
                    ),
                )),
            }
        });
    }

    /// The plan of `cam`, built by [`DslrReader::prepare`].
    fn plan(&self, cam: &Camera) -> Result<&CameraPlan, Fault> {
        match self.plans.get(&cam.id) {
            Some(Ok(p)) => Ok(p),
            Some(Err(f)) => Err(Fault::new(&f.path, f.reason, &f.detail)),
            None => Err(Fault::new(
                &self.mdir.join("cameras.*"),
                "invalid_intrinsics",
                format!("no plan for camera {}", cam.id),
            )),
        }
    }

    /// The view of DSLR image `im` (file `name`, id `stem`).
    pub fn view(
        &self,
        name: &str,
        stem: &str,
        im: &Image,
        cam: Option<&Camera>,
        limits: &Limits,
    ) -> Result<RawView, Fault> {
        let img_path = self.ddir.join("resized_images").join(name);
        let (src, w, h) = load_rgb(&img_path, limits)?;
        let cams_file = self.mdir.join("cameras.*");
        let cam = cam.ok_or_else(|| {
            Fault::new(&cams_file, "missing_intrinsics", format!("no camera {}", im.camera_id))
        })?;
        if (cam.width, cam.height) != (u64::from(w), u64::from(h)) {
            return Err(Fault::new(
                &cams_file,
                "size_mismatch",
                format!("camera is {}x{}, image is {w}x{h}", cam.width, cam.height),
            ));
        }
        let pose = world_from_cam(im.qvec, im.tvec)
            .map_err(|e| Fault::new(&self.mdir.join("images.*"), "invalid_pose", e))?;
        let mpath = self.ddir.join("resized_anon_masks").join(format!("{stem}.png"));
        let mask = read_mask_png(&mpath, limits).map_err(|e| {
            Fault::new(&mpath, if mpath.is_file() { "bad_mask" } else { "missing_mask" }, e)
        })?;
        if (mask.width, mask.height) != (w, h) {
            return Err(Fault::new(
                &mpath,
                "mask_size_mismatch",
                format!("mask is {}x{}, image is {w}x{h}", mask.width, mask.height),
            ));
        }
        // The undistortion map (12 bytes per pixel, checked at 16) is the largest allocation.
        limits
            .array_bytes(&[u64::from(w), u64::from(h)], 16)
            .map_err(|e| Fault::new(&img_path, "bad_image", e))?;
        let (k, map) = self.plan(cam)?;
        let (k, map) = (*k, map.as_ref());
        let (rgb, mask_u) = match map {
            Some(map) => {
                let pixels = decode_rgb(&src, w, h, limits)
                    .map_err(|e| Fault::new(&img_path, "bad_image", e))?;
                // (Both sizes were checked against the image above.)
                let (rgb, m) = map
                    .remap_rgb_and_mask(&pixels, &mask.data)
                    .map_err(|e| Fault::new(&img_path, "bad_image", e))?;
                (encode_png(rgb, w, h).map_err(|e| Fault::new(&img_path, "bad_image", e))?, m)
            }
            None => (src, mask.data),
        };
        let mesh = self.mesh.as_ref().map_err(|f| Fault::new(&f.path, f.reason, &f.detail))?;
        let rc = RasterCamera {
            intrinsics: k,
            world_from_cam: pose,
            width: w as usize,
            height: h as usize,
            znear: ZNEAR,
            zfar: ZFAR,
        };
        let mut z = self
            .raster
            .with(|scratch| render_depth_with(&mesh.vertices, &mesh.faces, &rc, scratch))
            .map_err(|e| Fault::new(&self.mesh_file, "bad_mesh", e))?;
        // A select, not a conditional store: vectorised.
        for (d, &m) in z.iter_mut().zip(&mask_u) {
            *d = if m < 255 { 0.0 } else { *d };
        }
        let (depth, _) = DepthMap::from_f32(w as usize, h as usize, z)
            .map_err(|e| Fault::new(&img_path, "bad_depth", e))?;
        Ok(RawView {
            dataset: NAME,
            scene: self.scene.name.clone(),
            frame_id: stem.to_owned(),
            rgb,
            width: w,
            height: h,
            depth: Some(depth),
            depth_source: DepthSource::Dataset,
            intrinsics: k,
            world_from_cam: pose,
            metric: true,
            has_depth: true,
            source: img_path,
        })
    }
}

/// Decodes a colour image to RGB8 of the expected size.
pub(crate) fn decode_rgb(
    img: &RgbImage,
    w: u32,
    h: u32,
    limits: &Limits,
) -> Result<Vec<u8>, ErrorKind> {
    limits.array_bytes(&[u64::from(w), u64::from(h)], 3)?;
    let decoded = image::load_from_memory(&img.bytes).map_err(|e| ErrorKind::decode("image", e))?;
    let rgb = decoded.into_rgb8();
    if (rgb.width(), rgb.height()) != (w, h) {
        return Err(ErrorKind::Invalid("decoded size differs from the header".into()));
    }
    Ok(rgb.into_raw())
}

/// Encodes RGB8 as PNG (the store's encoder, [`crate::store::rgb::encode_png`]).
pub(crate) fn encode_png(rgb: Vec<u8>, w: u32, h: u32) -> Result<RgbImage, ErrorKind> {
    let img = crate::store::rgb::Rgb8 { width: w, height: h, data: rgb };
    let bytes = crate::store::rgb::encode_png(&img).map_err(|e| ErrorKind::decode("PNG", e))?;
    Ok(RgbImage { bytes, encoding: ImageEncoding::Png })
}
