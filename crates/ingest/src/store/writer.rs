//! Writing a view store: [`encode_view`] turns a [`RawView`] into an encoded record (pure,
//! run in parallel by the ingest driver's worker threads; this is where the depth map is
//! zstd-compressed, straight from the depth values, and the record hashed, so only compressed
//! records are in flight), and [`ViewStoreWriter`] appends records in store order
//! to a [`ShardSetWriter`], keeps the scene index, resumes after a crash and writes
//! `store.json` followed by the shard set's `manifest.json` (the commit point).

use std::borrow::Cow;
use std::path::{Path, PathBuf};

use geloc_shard::{
    shard_file_name, EncodedRecord, Limits, ReadOptions, RecordBuilder, RecordEncoder, SetOptions,
    ShardReader, ShardSetWriter,
};
use serde::{Deserialize, Serialize};

use super::rgb::{decode_rgb8, encode_jpeg, RgbEncoding, RgbPolicy};
use super::{
    depth_source_code, view_key, view_schema, xxh3_hex, SceneEntry, StoreError, StoreMeta,
    SHARD_PREFIX, STORE_META_NAME,
};
use crate::adapter::{DepthSource, RawView};
use crate::formats::image_size::image_dimensions;

/// Options of a [`ViewStoreWriter`] that change the store's bytes (part of the config hash).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoreOptions {
    /// Roll over to a new shard when the record bytes would pass this.
    pub target_shard_bytes: u64,
    /// What to do with the adapter's image bytes.
    pub rgb: RgbPolicy,
}

impl Default for StoreOptions {
    fn default() -> Self {
        StoreOptions { target_shard_bytes: 256 << 20, rgb: RgbPolicy::Source }
    }
}

/// A view encoded as a store record (compressed and hashed), ready to push.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EncodedView {
    /// Adapter name.
    pub dataset: String,
    /// Scene id.
    pub scene: String,
    /// Frame id.
    pub frame_id: String,
    /// The record in its stored form.
    pub record: EncodedRecord,
}

/// Why a view could not be encoded (the driver turns it into a counted skip).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{reason}: {detail}")]
pub struct EncodeError {
    /// Machine-readable reason (`rgb_size_mismatch`, `depth_size_mismatch`, ...).
    pub reason: &'static str,
    /// What is wrong.
    pub detail: String,
}

fn enc_err(reason: &'static str, detail: String) -> EncodeError {
    EncodeError { reason, detail }
}

/// `path` relative to `root` when it is under it (stores do not depend on where the raw
/// data lives), else as given; `/` separators.
pub fn relative_source(path: &Path, root: &Path) -> String {
    let p = path.strip_prefix(root).unwrap_or(path);
    p.components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join("/")
}

/// The shard limits of every view store (those [`ViewStoreWriter::create`] opens its set
/// with); records are encoded against them.
fn store_limits() -> Limits {
    SetOptions::default().limits
}

/// The encoder of view records, built once (every record of every store uses it).
fn cached_view_encoder() -> Result<&'static RecordEncoder, EncodeError> {
    static ENCODER: std::sync::OnceLock<Result<RecordEncoder, String>> = std::sync::OnceLock::new();
    ENCODER
        .get_or_init(|| {
            RecordEncoder::new(&view_schema(), store_limits()).map_err(|e| e.to_string())
        })
        .as_ref()
        .map_err(|e| enc_err("record", format!("view schema: {e}")))
}

/// Checks that every depth value is finite and >= 0; on failure, the first offending value.
/// Read-only and vectorised (the store writer's hot loop for large maps).
fn check_depth(data: &[f32]) -> Result<(), f32> {
    // On the bits: +0 and positive finite values are below +inf's pattern; -0 is allowed
    // (it is >= 0); every other pattern (NaN, infinities, negatives) is not.
    // (AVX2 where the CPU has it: `simd::dispatch`, the same result.)
    let bad = geloc_core::simd::dispatch(
        #[inline(always)]
        || {
            let mut bad = 0u32;
            for v in data {
                let b = v.to_bits();
                bad |= u32::from(!((b < 0x7f80_0000) | (b == 0x8000_0000)));
            }
            bad
        },
    );
    if bad == 0 {
        Ok(())
    } else {
        Err(data.iter().copied().find(|v| !v.is_finite() || *v < 0.0).unwrap_or(f32::NAN))
    }
}

/// The little-endian bytes of a depth map (the `depth` field's raw payload, as
/// `RecordBuilder::array` would encode it): the values themselves on little-endian targets
/// (no copy), else converted.
fn depth_le_bytes(data: &[f32]) -> Cow<'_, [u8]> {
    if cfg!(target_endian = "little") {
        Cow::Borrowed(bytemuck::cast_slice(data))
    } else {
        Cow::Owned(data.iter().flat_map(|v| v.to_le_bytes()).collect())
    }
}

/// Encode one view. `params` is the manifest's preprocessing table (JSON), recorded in every
/// record's `preprocessing` field; `root` makes `source` relative.
pub fn encode_view(
    view: &RawView,
    root: &Path,
    policy: RgbPolicy,
    params: &serde_json::Value,
) -> Result<EncodedView, EncodeError> {
    encode_view_with(view, Cow::Borrowed(&view.rgb.bytes), root, policy, params)
}

/// [`encode_view`] of a view that is not needed afterwards: its image bytes move into the
/// record instead of being copied (a stored-as-is image is the largest value of most records).
/// On error the view is returned without its image bytes, for the skip entry.
pub fn encode_view_owned(
    mut view: Box<RawView>,
    root: &Path,
    policy: RgbPolicy,
    params: &serde_json::Value,
) -> Result<EncodedView, (EncodeError, Box<RawView>)> {
    let bytes = std::mem::take(&mut view.rgb.bytes);
    encode_view_with(&view, Cow::Owned(bytes), root, policy, params).map_err(|e| (e, view))
}

/// [`encode_view`] with the view's image bytes given separately (`view.rgb.bytes` is not read).
fn encode_view_with(
    view: &RawView,
    rgb_bytes: Cow<'_, [u8]>,
    root: &Path,
    policy: RgbPolicy,
    params: &serde_json::Value,
) -> Result<EncodedView, EncodeError> {
    if view.scene.is_empty() || view.frame_id.is_empty() {
        return Err(enc_err("empty_id", "scene and frame id must be non-empty".into()));
    }
    let key = view_key(view.dataset, &view.scene, &view.frame_id);
    if key.len() > geloc_shard::schema::MAX_KEY_BYTES {
        return Err(enc_err("key_too_long", format!("key is {} bytes", key.len())));
    }
    let (_, hw, hh) =
        image_dimensions(&rgb_bytes).map_err(|e| enc_err("bad_image", e.to_string()))?;
    if (hw, hh) != (view.width, view.height) {
        let d = format!("image is {hw}x{hh}, the view says {}x{}", view.width, view.height);
        return Err(enc_err("rgb_size_mismatch", d));
    }
    let source_enc = RgbEncoding::from_source(view.rgb.encoding);
    let (rgb, enc, rgb_op) = match (policy, source_enc) {
        (RgbPolicy::JpegFromPng { quality }, RgbEncoding::Png) => {
            let max = u64::from(view.width) * u64::from(view.height);
            let img = decode_rgb8(&rgb_bytes, RgbEncoding::Png, max)
                .map_err(|d| enc_err("bad_image", d))?;
            let jpg = encode_jpeg(&img, quality).map_err(|d| enc_err("jpeg_encode", d))?;
            (Cow::Owned(jpg), RgbEncoding::Jpeg, format!("jpeg_q{quality}_from_png"))
        }
        _ => (rgb_bytes, source_enc, "source".to_owned()),
    };
    let (dshape, dbytes): ([u32; 2], Cow<'_, [u8]>) = match &view.depth {
        Some(d) => {
            if (d.width(), d.height()) != (view.width as usize, view.height as usize) {
                let m = format!(
                    "depth is {}x{}, image is {}x{}",
                    d.width(),
                    d.height(),
                    view.width,
                    view.height
                );
                return Err(enc_err("depth_size_mismatch", m));
            }
            if view.depth_source == DepthSource::None {
                return Err(enc_err(
                    "depth_source_mismatch",
                    "depth given with source none".into(),
                ));
            }
            check_depth(d.data())
                .map_err(|bad| enc_err("invalid_depth", format!("depth value {bad}")))?;
            ([view.height, view.width], depth_le_bytes(d.data()))
        }
        None => {
            if view.depth_source != DepthSource::None {
                let m = format!("no depth but source {:?}", view.depth_source);
                return Err(enc_err("depth_source_mismatch", m));
            }
            ([0, 0], Cow::Borrowed(&[][..]))
        }
    };
    let k = view.intrinsics;
    k.validate().map_err(|e| enc_err("invalid_intrinsics", e.to_string()))?;
    let m = view.world_from_cam.matrix4();
    let mut pose = [0.0f64; 16];
    for r in 0..4 {
        for c in 0..4 {
            pose[r * 4 + c] = m[(r, c)];
        }
    }
    if !pose.iter().all(|v| v.is_finite()) {
        return Err(enc_err("invalid_pose", "non-finite world_from_cam".into()));
    }
    let pre = serde_json::json!({ "rgb": rgb_op, "params": params }).to_string();
    let encoder = cached_view_encoder()?;
    let schema = encoder.schema();
    let built = (|| {
        let mut b = RecordBuilder::new(schema, key.clone());
        match rgb {
            Cow::Owned(v) => b.raw("rgb", &[], v)?,
            Cow::Borrowed(v) => b.raw_ref("rgb", &[], v)?,
        };
        b.utf8("dataset", view.dataset)?
            .utf8("scene", &view.scene)?
            .utf8("frame_id", &view.frame_id)?
            .utf8("rgb_encoding", enc.name())?
            .array("width", &[], &[view.width])?
            .array("height", &[], &[view.height])?
            .raw_ref("depth", &dshape, &dbytes)?
            .array("intrinsics", &[4], &[k.fx, k.fy, k.cx, k.cy])?
            .array("world_from_cam", &[16], &pose)?
            .array("metric", &[], &[u8::from(view.metric)])?
            .array("has_depth", &[], &[u8::from(view.depth.is_some())])?
            .array("depth_source", &[], &[depth_source_code(view.depth_source)])?
            .utf8("source", &relative_source(&view.source, root))?
            .utf8("preprocessing", &pre)?;
        encoder.encode_builder(b)
    })();
    let record = built.map_err(|e| enc_err("record", e.to_string()))?;
    Ok(EncodedView {
        dataset: view.dataset.to_owned(),
        scene: view.scene.clone(),
        frame_id: view.frame_id.clone(),
        record,
    })
}

/// What a resumed writer already holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ResumePoint {
    /// Records kept from the earlier run.
    pub records: u64,
    /// The scenes of those records (the last may be partial).
    pub scenes: Vec<SceneEntry>,
    /// The last kept view's (scene, frame id).
    pub last: Option<(String, String)>,
}

/// Appends views to a store directory in store order.
pub struct ViewStoreWriter {
    dir: PathBuf,
    set: ShardSetWriter,
    scenes: Vec<SceneEntry>,
    last: Option<(String, String)>,
    records: u64,
}

impl std::fmt::Debug for ViewStoreWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ViewStoreWriter")
            .field("dir", &self.dir)
            .field("records", &self.records)
            .finish()
    }
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> StoreError + '_ {
    move |source| StoreError::Io { path: path.to_path_buf(), source }
}

impl ViewStoreWriter {
    /// Open `dir` for writing: removes `store.json` and the manifest (the store is
    /// uncommitted until [`ViewStoreWriter::finish`]) and keeps completed shards of an
    /// earlier run that verify with the view schema (see [`ViewStoreWriter::resume`]).
    /// `fsync = false` only in tests.
    pub fn create(
        dir: impl AsRef<Path>,
        opts: &StoreOptions,
        fsync: bool,
    ) -> Result<Self, StoreError> {
        let dir = dir.as_ref().to_path_buf();
        std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
        let meta = dir.join(STORE_META_NAME);
        match std::fs::remove_file(&meta) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(StoreError::Io { path: meta, source: e }),
        }
        let schema = view_schema();
        let set_opts = SetOptions {
            prefix: SHARD_PREFIX.to_owned(),
            target_shard_bytes: opts.target_shard_bytes,
            fsync,
            limits: store_limits(),
            ..SetOptions::default()
        };
        let set = ShardSetWriter::create(&dir, &schema, set_opts)?;
        Ok(ViewStoreWriter { dir, set, scenes: Vec::new(), last: None, records: 0 })
    }

    /// Records in completed shards kept from an earlier run.
    pub fn committed_records(&self) -> u64 {
        self.set.committed_records()
    }

    /// Accept the kept shards (call before the first push) and rebuild their scene index;
    /// the caller skips the returned number of views of the store order.
    pub fn resume(&mut self) -> Result<ResumePoint, StoreError> {
        let n = self.set.skip_committed()?;
        let mut seen = 0u64;
        let mut index = 0usize;
        while seen < n {
            let path = self.dir.join(shard_file_name(SHARD_PREFIX, index));
            let r = ShardReader::open_with(&path, ReadOptions::default())?;
            for id in 0..r.len() {
                let rec = r.get(id)?;
                let scene = rec.field("scene")?.utf8()?.into_owned();
                let frame = rec.field("frame_id")?.utf8()?.into_owned();
                self.note(&scene, &frame, rec.key())?;
            }
            seen += r.len();
            index += 1;
        }
        Ok(ResumePoint { records: n, scenes: self.scenes.clone(), last: self.last.clone() })
    }

    fn note(&mut self, scene: &str, frame: &str, key: &str) -> Result<(), StoreError> {
        if let Some((ls, lf)) = &self.last {
            let ok = (ls.as_str(), lf.as_str()) < (scene, frame);
            if !ok {
                let detail = format!("(scene, frame) must increase; previous was ({ls}, {lf})");
                return Err(StoreError::Order { key: key.to_owned(), detail });
            }
        }
        match self.scenes.last_mut() {
            Some(s) if s.name == scene => s.views += 1,
            _ => self.scenes.push(SceneEntry {
                name: scene.to_owned(),
                split: None,
                first_record: self.records,
                views: 1,
            }),
        }
        self.last = Some((scene.to_owned(), frame.to_owned()));
        self.records += 1;
        Ok(())
    }

    /// Append a view; scenes must come in increasing order and frames increasing within
    /// a scene (byte order).
    pub fn push(&mut self, v: &EncodedView) -> Result<(), StoreError> {
        if v.record.key() != view_key(&v.dataset, &v.scene, &v.frame_id) {
            let detail = "key does not match its scene and frame id".into();
            return Err(StoreError::Order { key: v.record.key().to_owned(), detail });
        }
        self.note(&v.scene, &v.frame_id, v.record.key())?;
        self.set.push_encoded(&v.record)?;
        Ok(())
    }

    /// True when pushing `v` will first finish a shard (its records become durable): see
    /// [`geloc_shard::ShardSetWriter::will_finish_shard`]. Ingest makes its journal durable
    /// before such a push.
    pub fn will_finish_shard(&self, v: &EncodedView) -> bool {
        self.set.will_finish_shard(v.record.len())
    }

    /// Views pushed or kept so far.
    pub fn len(&self) -> u64 {
        self.records
    }

    /// True when no view was pushed or kept.
    pub fn is_empty(&self) -> bool {
        self.records == 0
    }

    /// The scene index so far.
    pub fn scenes(&self) -> &[SceneEntry] {
        &self.scenes
    }

    /// Finish: fill `meta`'s `views` and `scenes` (splits from `split_of`), write
    /// `store.json`, then the shard set's manifest (the commit point). Returns the metadata.
    pub fn finish(
        self,
        mut meta: StoreMeta,
        split_of: impl Fn(&str) -> Option<String>,
        fsync: bool,
    ) -> Result<StoreMeta, StoreError> {
        meta.views = self.records;
        meta.scenes = self
            .scenes
            .into_iter()
            .map(|mut s| {
                s.split = split_of(&s.name);
                s
            })
            .collect();
        let path = self.dir.join(STORE_META_NAME);
        write_atomic(&path, &meta_json(&meta), fsync)?;
        self.set.finish()?;
        Ok(meta)
    }
}

/// Pretty JSON of the metadata with a trailing newline, as written to `store.json`.
pub fn meta_json(meta: &StoreMeta) -> Vec<u8> {
    let mut v = serde_json::to_vec_pretty(meta).unwrap_or_default();
    v.push(b'\n');
    v
}

/// xxh3 of the canonical (compact, key-sorted) JSON of a configuration value.
pub fn config_hash(config: &serde_json::Value) -> String {
    xxh3_hex(config.to_string().as_bytes())
}

/// Write `bytes` to `path` through a `.tmp` file, fsynced and renamed.
pub fn write_atomic(path: &Path, bytes: &[u8], fsync: bool) -> Result<(), StoreError> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    std::fs::write(&tmp, bytes).map_err(io_err(&tmp))?;
    if fsync {
        std::fs::File::open(&tmp).and_then(|f| f.sync_all()).map_err(io_err(&tmp))?;
    }
    std::fs::rename(&tmp, path).map_err(io_err(path))?;
    if fsync {
        if let Some(d) = path.parent() {
            std::fs::File::open(d).and_then(|f| f.sync_all()).map_err(io_err(d))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_bytes_match_the_typed_encoding_and_the_check_names_the_first_bad_value() {
        // Odd length (a vector remainder), signed zero, subnormal, large values.
        let d: Vec<f32> = (0..1037)
            .map(|i| match i % 5 {
                0 => 0.0,
                1 => -0.0,
                2 => f32::MIN_POSITIVE / 4.0,
                3 => 1e30,
                _ => i as f32 * 0.37,
            })
            .collect();
        let mut typed = Vec::new();
        <f32 as geloc_shard::Element>::extend_le(&d, &mut typed);
        assert_eq!(check_depth(&d), Ok(()));
        assert_eq!(&depth_le_bytes(&d)[..], &typed[..]);
        assert!(depth_le_bytes(&[]).is_empty() && check_depth(&[]).is_ok());
        for (bad, at) in [(f32::NAN, 3), (-1.5, 1000), (f32::INFINITY, 0), (f32::NEG_INFINITY, 7)] {
            let mut v = d.clone();
            v[at] = bad;
            v[1030] = -7.0; // a later bad value must not be the one reported
            let got = check_depth(&v).unwrap_err();
            assert!(got.to_bits() == bad.to_bits() || (bad.is_nan() && got.is_nan()), "{got}");
        }
    }

    /// A view whose image is a 6 x 4 PNG (stored as is, or re-encoded as JPEG).
    fn png_view(width: u32) -> RawView {
        let img = super::super::rgb::Rgb8 {
            width: 6,
            height: 4,
            data: (0..72u8).map(|i| i.wrapping_mul(37)).collect(),
        };
        RawView {
            dataset: "synthds",
            scene: "s0".into(),
            frame_id: "000001".into(),
            rgb: crate::adapter::RgbImage {
                bytes: super::super::rgb::encode_png(&img).unwrap(),
                encoding: crate::formats::image_size::ImageEncoding::Png,
            },
            width,
            height: 4,
            depth: Some(geloc_core::DepthMap::from_f32(6, 4, vec![1.25; 24]).unwrap().0),
            depth_source: DepthSource::Dataset,
            intrinsics: geloc_core::Intrinsics { fx: 5.0, fy: 5.0, cx: 2.5, cy: 1.5 },
            world_from_cam: geloc_core::WorldFromCam::identity(),
            metric: true,
            has_depth: true,
            source: PathBuf::from("/r/s0/x.png"),
        }
    }

    #[test]
    fn owned_encoding_gives_the_bytes_of_the_borrowed_one() {
        let params = serde_json::json!({"k": 1});
        let root = Path::new("/r");
        for policy in [RgbPolicy::Source, RgbPolicy::JpegFromPng { quality: 90 }] {
            let v = png_view(6);
            let want = encode_view(&v, root, policy, &params).unwrap();
            let got = encode_view_owned(Box::new(v), root, policy, &params).unwrap();
            assert_eq!(got.record.to_bytes(), want.record.to_bytes(), "{policy:?}");
            assert_eq!(got.record.xxh3(), want.record.xxh3());
            assert_eq!((got.scene, got.frame_id), (want.scene, want.frame_id));
        }
        // An error hands the view back (without its image) with the borrowed path's reason.
        let bad = png_view(7);
        let want = encode_view(&bad, root, RgbPolicy::Source, &params).unwrap_err();
        let (e, v) =
            encode_view_owned(Box::new(bad), root, RgbPolicy::Source, &params).unwrap_err();
        assert_eq!((e.reason, v.frame_id.as_str()), (want.reason, "000001"));
        assert_eq!(e.reason, "rgb_size_mismatch");
    }
}
