//! Batched pair reading into preallocated buffers: records are fetched (and checksum
//! verified) in offset order, then JPEG decode, point crops and correspondences run in
//! parallel (rayon), item i of every buffer belonging to request i. A view used by several
//! pairs of one batch is decoded once and its pixels copied.
//!
//! All pairs of a batch share one bucket short side `s`, so every image has `512 * s` pixels
//! and every grid `64 * s / 8` points; each view keeps its own orientation (`size1` / `size2`
//! give width, height per item). Views without depth get zero points and `valid = 0`, and
//! `has_points[i] = 0`; their correspondences are all invalid.
//!
//! Optionally ([`PairBatch::with_normalised_images`]) each decoded image is also converted,
//! right after its decode while its bytes are still in cache, into DUSt3R's normalised
//! float32 planes `(3, H, W)` (`ImgNorm`: `x / 127.5 - 1`, [`crate::imgnorm`]), so a trainer
//! that wants float images does not pay a second pass over the batch.

use geloc_corr3d2d::DepthTestConfig;
use geloc_shard::Record;
use rayon::prelude::*;

use crate::corr::{correspondences_into, Grid};
use crate::reader::{decode_crop, parse_info, TrainSet, ViewInfo};
use crate::TrainError;

/// Output buffers of [`TrainSet::read_pairs`] for up to `capacity` pairs at one bucket.
/// Layouts (item-major, C order): `rgb*` `[B, H, W, 3]` u8; `points*` `[B, rows, cols, 3]`
/// f32; `valid*` `[B, rows, cols]`; `k*` `[B, 4]` (fx, fy, cx, cy); poses `[B, 4, 4]`
/// row-major; `corr_pixels` `[B, rows1, cols1, 2]`; `corr_in_image`, `corr_depth_ok`
/// `[B, rows1, cols1]`; `size*` `[B, 2]` (width, height); `ids` `[B, 2]` global ids.
#[derive(Debug, Clone)]
pub struct PairBatch {
    /// Bucket short side.
    pub short: usize,
    /// Pairs filled by the last read.
    pub len: usize,
    /// View-1 RGB.
    pub rgb1: Vec<u8>,
    /// View-2 RGB.
    pub rgb2: Vec<u8>,
    /// View-1 delivered (width, height).
    pub size1: Vec<u32>,
    /// View-2 delivered (width, height).
    pub size2: Vec<u32>,
    /// View-1 grid points (camera 1 frame).
    pub points1: Vec<f32>,
    /// View-2 grid points (camera 2 frame).
    pub points2: Vec<f32>,
    /// View-1 validity.
    pub valid1: Vec<u8>,
    /// View-2 validity.
    pub valid2: Vec<u8>,
    /// View-1 delivered K.
    pub k1: Vec<f64>,
    /// View-2 delivered K.
    pub k2: Vec<f64>,
    /// View-1 camera-to-world.
    pub world_from_cam1: Vec<f64>,
    /// View-2 camera-to-world.
    pub world_from_cam2: Vec<f64>,
    /// `inv(world_from_cam2) * world_from_cam1`.
    pub cam2_from_cam1: Vec<f64>,
    /// `inv(world_from_cam1) * world_from_cam2`.
    pub cam1_from_cam2: Vec<f64>,
    /// Pixels in view 2 of view 1's grid points.
    pub corr_pixels: Vec<f32>,
    /// Projection inside view 2.
    pub corr_in_image: Vec<u8>,
    /// Depth test passed.
    pub corr_depth_ok: Vec<u8>,
    /// 1 when both views have points.
    pub has_points: Vec<u8>,
    /// Global ids (view 1, view 2).
    pub ids: Vec<u64>,
    /// View-1 normalised float32 images `[B, 3, H, W]`, filled only when
    /// [`PairBatch::normalise`] is set (empty otherwise).
    pub img1: Vec<f32>,
    /// View-2 normalised float32 images, as `img1`.
    pub img2: Vec<f32>,
    /// Also write `img1` / `img2` (set by [`PairBatch::with_normalised_images`]).
    pub normalise: bool,
}

impl PairBatch {
    /// Buffers for `capacity` pairs at short side `short`.
    pub fn new(short: usize, capacity: usize) -> Result<Self, TrainError> {
        crate::layout::bucket_bit(short)?;
        let (px, g) = (512 * short, 64 * (short / 8));
        let z8 = |n: usize| vec![0u8; capacity * n];
        let zf = |n: usize| vec![0f32; capacity * n];
        let zd = |n: usize| vec![0f64; capacity * n];
        Ok(Self {
            short,
            len: 0,
            rgb1: z8(px * 3),
            rgb2: z8(px * 3),
            size1: vec![0; capacity * 2],
            size2: vec![0; capacity * 2],
            points1: zf(g * 3),
            points2: zf(g * 3),
            valid1: z8(g),
            valid2: z8(g),
            k1: zd(4),
            k2: zd(4),
            world_from_cam1: zd(16),
            world_from_cam2: zd(16),
            cam2_from_cam1: zd(16),
            cam1_from_cam2: zd(16),
            corr_pixels: zf(g * 2),
            corr_in_image: z8(g),
            corr_depth_ok: z8(g),
            has_points: z8(1),
            ids: vec![0; capacity * 2],
            img1: Vec::new(),
            img2: Vec::new(),
            normalise: false,
        })
    }

    /// Also deliver DUSt3R-normalised float32 `(3, H, W)` images in `img1` / `img2`
    /// (allocated here for the whole capacity; a caller may swap in its own buffers of the
    /// same length).
    pub fn with_normalised_images(mut self) -> Self {
        let n = self.rgb1.len();
        self.img1 = vec![0f32; n];
        self.img2 = vec![0f32; n];
        self.normalise = true;
        self
    }

    /// How many pairs the buffers hold.
    pub fn capacity(&self) -> usize {
        self.has_points.len()
    }
}

/// Consecutive `px`-element slots of a float buffer; empty slots when `px == 0`.
struct FloatSlots<'a> {
    chunks: Option<std::slice::ChunksMut<'a, f32>>,
}

impl<'a> FloatSlots<'a> {
    fn new(v: &'a mut [f32], px: usize) -> Self {
        Self { chunks: (px > 0).then(|| v.chunks_mut(px)) }
    }

    fn next(&mut self) -> &'a mut [f32] {
        self.chunks.as_mut().and_then(Iterator::next).unwrap_or_default()
    }
}

/// One item's mutable slices.
struct Item<'a> {
    rgb: [&'a mut [u8]; 2],
    /// Normalised float slots (empty slices when the batch does not normalise).
    img: [&'a mut [f32]; 2],
    size: [&'a mut [u32]; 2],
    points: [&'a mut [f32]; 2],
    valid: [&'a mut [u8]; 2],
    k: [&'a mut [f64]; 2],
    pose: [&'a mut [f64]; 2],
    c21: &'a mut [f64],
    c12: &'a mut [f64],
    pixels: &'a mut [f32],
    in_image: &'a mut [u8],
    depth_ok: &'a mut [u8],
    has_points: &'a mut [u8],
}

fn pose16(m: &nalgebra::Matrix4<f64>, out: &mut [f64]) {
    for (i, o) in out.iter_mut().enumerate() {
        *o = m[(i / 4, i % 4)];
    }
}

impl TrainSet {
    /// Read `pairs` (global ids of view 1, view 2) at short side `out.short` into `out`.
    /// Fails if there are more pairs than `out.capacity()`, a view does not serve the bucket,
    /// or a record is corrupted (the checksum error names shard and record).
    pub fn read_pairs(
        &self,
        pairs: &[(u64, u64)],
        cfg: &DepthTestConfig,
        out: &mut PairBatch,
    ) -> Result<(), TrainError> {
        if pairs.len() > out.capacity() {
            return Err(TrainError::Batch(format!(
                "{} pairs for a batch of capacity {}",
                pairs.len(),
                out.capacity()
            )));
        }
        // Fetch every distinct view once, in global-id (= shard, offset) order.
        let mut ids: Vec<u64> = pairs.iter().flat_map(|&(a, b)| [a, b]).collect();
        ids.sort_unstable();
        ids.dedup();
        let mut recs: Vec<(Record<'_>, ViewInfo, &std::path::Path)> = Vec::with_capacity(ids.len());
        for &id in &ids {
            let (rec, shard) = self.record(id)?;
            let info = parse_info(&rec, shard, id)?;
            recs.push((rec, info, shard));
        }
        let find =
            |id: u64| ids.binary_search(&id).map_err(|_| TrainError::Batch("lost id".into()));
        let short = out.short;
        let (px, g) = (512 * short * 3, 64 * (short / 8));
        let mut items: Vec<Item<'_>> = Vec::with_capacity(pairs.len());
        {
            if out.normalise && (out.img1.len() < out.rgb1.len() || out.img2.len() < out.rgb2.len())
            {
                return Err(TrainError::Batch("normalised image buffers shorter than rgb".into()));
            }
            let mut rgb1 = out.rgb1.chunks_mut(px);
            let mut rgb2 = out.rgb2.chunks_mut(px);
            // Without normalisation the float buffers yield empty slots.
            let fpx = if out.normalise { px } else { 0 };
            let mut img1 = FloatSlots::new(&mut out.img1, fpx);
            let mut img2 = FloatSlots::new(&mut out.img2, fpx);
            let mut s1 = out.size1.chunks_mut(2);
            let mut s2 = out.size2.chunks_mut(2);
            let mut p1 = out.points1.chunks_mut(3 * g);
            let mut p2 = out.points2.chunks_mut(3 * g);
            let mut v1 = out.valid1.chunks_mut(g);
            let mut v2 = out.valid2.chunks_mut(g);
            let mut k1 = out.k1.chunks_mut(4);
            let mut k2 = out.k2.chunks_mut(4);
            let mut w1 = out.world_from_cam1.chunks_mut(16);
            let mut w2 = out.world_from_cam2.chunks_mut(16);
            let mut c21 = out.cam2_from_cam1.chunks_mut(16);
            let mut c12 = out.cam1_from_cam2.chunks_mut(16);
            let mut pix = out.corr_pixels.chunks_mut(2 * g);
            let mut ii = out.corr_in_image.chunks_mut(g);
            let mut dok = out.corr_depth_ok.chunks_mut(g);
            let mut hp = out.has_points.chunks_mut(1);
            let short_buf = || TrainError::Batch("buffer shorter than its capacity".into());
            for _ in pairs {
                items.push(Item {
                    rgb: [rgb1.next().ok_or_else(short_buf)?, rgb2.next().ok_or_else(short_buf)?],
                    img: [img1.next(), img2.next()],
                    size: [s1.next().ok_or_else(short_buf)?, s2.next().ok_or_else(short_buf)?],
                    points: [p1.next().ok_or_else(short_buf)?, p2.next().ok_or_else(short_buf)?],
                    valid: [v1.next().ok_or_else(short_buf)?, v2.next().ok_or_else(short_buf)?],
                    k: [k1.next().ok_or_else(short_buf)?, k2.next().ok_or_else(short_buf)?],
                    pose: [w1.next().ok_or_else(short_buf)?, w2.next().ok_or_else(short_buf)?],
                    c21: c21.next().ok_or_else(short_buf)?,
                    c12: c12.next().ok_or_else(short_buf)?,
                    pixels: pix.next().ok_or_else(short_buf)?,
                    in_image: ii.next().ok_or_else(short_buf)?,
                    depth_ok: dok.next().ok_or_else(short_buf)?,
                    has_points: hp.next().ok_or_else(short_buf)?,
                });
            }
        }
        let idx: Vec<(usize, usize)> = pairs
            .iter()
            .map(|&(a, b)| Ok((find(a)?, find(b)?)))
            .collect::<Result<_, TrainError>>()?;
        // A view used by several slots of the batch is decoded once, into its first slot
        // (item, side) in request order; the other slots get a copy of those pixels.
        let mut owner: Vec<Option<(usize, usize)>> = vec![None; recs.len()];
        let mut decode = vec![[true; 2]; pairs.len()];
        let mut copies: Vec<((usize, usize), (usize, usize))> = Vec::new();
        for (i, &(a, b)) in idx.iter().enumerate() {
            for (side, r) in [(0, a), (1, b)] {
                match owner[r] {
                    None => owner[r] = Some((i, side)),
                    Some(src) => {
                        decode[i][side] = false;
                        copies.push((src, (i, side)));
                    }
                }
            }
        }
        items.into_par_iter().zip(idx.par_iter().zip(decode.par_iter())).try_for_each_init(
            Vec::new,
            |scratch, (it, (&(a, b), dec))| {
                fill_item(self, it, [&recs[a], &recs[b]], *dec, short, cfg, scratch)
            },
        )?;
        for (src, dst) in copies {
            copy_rgb(out, px, src, dst);
        }
        for (i, &(a, b)) in pairs.iter().enumerate() {
            out.ids[2 * i] = a;
            out.ids[2 * i + 1] = b;
        }
        out.len = pairs.len();
        Ok(())
    }
}

/// Copy the RGB slot `src` (item, side 0 = view 1 / 1 = view 2) to slot `dst` (and its
/// normalised float slot when the batch normalises).
fn copy_rgb(out: &mut PairBatch, px: usize, src: (usize, usize), dst: (usize, usize)) {
    copy_slot(&mut out.rgb1, &mut out.rgb2, px, src, dst);
    if out.normalise {
        copy_slot(&mut out.img1, &mut out.img2, px, src, dst);
    }
}

fn copy_slot<T: Copy>(
    v1: &mut [T],
    v2: &mut [T],
    px: usize,
    src: (usize, usize),
    dst: (usize, usize),
) {
    let (s, d) = (src.0 * px..(src.0 + 1) * px, dst.0 * px);
    match (src.1, dst.1) {
        (0, 0) => v1.copy_within(s, d),
        (1, 1) => v2.copy_within(s, d),
        (0, _) => v2[d..d + px].copy_from_slice(&v1[s]),
        _ => v1[d..d + px].copy_from_slice(&v2[s]),
    }
}

/// Fill one item; `decode[j] = false` leaves view j's pixels to [`copy_rgb`].
#[allow(clippy::too_many_arguments)]
fn fill_item(
    set: &TrainSet,
    it: Item<'_>,
    views: [&(Record<'_>, ViewInfo, &std::path::Path); 2],
    decode: [bool; 2],
    short: usize,
    cfg: &DepthTestConfig,
    scratch: &mut Vec<u8>,
) -> Result<(), TrainError> {
    let Item {
        rgb,
        img,
        size,
        mut points,
        mut valid,
        k,
        pose,
        c21,
        c12,
        pixels,
        in_image,
        depth_ok,
        has_points,
    } = it;
    let mut kk = [geloc_core::Intrinsics { fx: 1.0, fy: 1.0, cx: 0.0, cy: 0.0 }; 2];
    for (j, (((((rgb, img), size), points), valid), (k, pose))) in rgb
        .into_iter()
        .zip(img)
        .zip(size)
        .zip(points.iter_mut())
        .zip(valid.iter_mut())
        .zip(k.into_iter().zip(pose))
        .enumerate()
    {
        let (rec, info, shard) = views[j];
        let crop = info.crop(short)?;
        if decode[j] {
            decode_crop(rec, shard, info, &crop, rgb, scratch)?;
            if !img.is_empty() {
                crate::imgnorm::to_chw(rgb, img);
            }
        }
        size[0] = crop.width as u32;
        size[1] = crop.height as u32;
        if info.has_depth {
            set.crop_points(rec, shard, info, &crop, points, valid)?;
        } else {
            points.fill(0.0);
            valid.fill(0);
        }
        kk[j] = crop.intrinsics(&info.k);
        k.copy_from_slice(&[kk[j].fx, kk[j].fy, kk[j].cx, kk[j].cy]);
        pose.copy_from_slice(&info.world_from_cam_rows);
    }
    let (w1, w2) = (&views[0].1.world_from_cam, &views[1].1.world_from_cam);
    let rel = geloc_core::transform::cam2_from_cam1(w1, w2);
    pose16(&rel.matrix4(), c21);
    pose16(&geloc_core::transform::cam1_from_cam2(w1, w2).matrix4(), c12);
    let both = views[0].1.has_depth && views[1].1.has_depth;
    has_points[0] = u8::from(both);
    if both {
        let dims = |i: &ViewInfo| {
            crate::layout::oriented(short, i.portrait).map(|b| (b.height() / 8, b.width() / 8))
        };
        let (r1, cl1) = dims(&views[0].1)?;
        let (r2, cl2) = dims(&views[1].1)?;
        let g1 = Grid { rows: r1, cols: cl1, points: &*points[0], valid: &*valid[0] };
        let g2 = Grid { rows: r2, cols: cl2, points: &*points[1], valid: &*valid[1] };
        correspondences_into(&g1, &g2, &rel, &kk[1], cfg, pixels, in_image, depth_ok)?;
    } else {
        pixels.fill(f32::NAN);
        in_image.fill(0);
        depth_ok.fill(0);
    }
    Ok(())
}
