//! Reading a view store: [`ViewStoreReader`] opens `store.json` and the shard set, checks
//! that they agree, and decodes records into [`StoredView`]s (checksums verified on every
//! read; a corrupt record is an error naming the shard file and record id).

use std::path::{Path, PathBuf};

use geloc_core::{DepthMap, Intrinsics, WorldFromCam};
use geloc_shard::{ReadOptions, Record, ShardSet, MANIFEST_NAME};
use nalgebra::Matrix4;

use super::rgb::RgbEncoding;
use super::{
    depth_source_from_code, view_schema, SceneEntry, StoreError, StoreMeta, StoredView,
    MAX_META_BYTES, STORE_FORMAT, STORE_META_NAME, VIEW_SCHEMA_NAME,
};
use crate::adapter::DepthSource;

/// An opened view store.
#[derive(Debug)]
pub struct ViewStoreReader {
    dir: PathBuf,
    set: ShardSet,
    meta: StoreMeta,
}

/// Load and check `store.json` in `dir`.
pub fn load_meta(dir: &Path) -> Result<StoreMeta, StoreError> {
    let path = dir.join(STORE_META_NAME);
    let bad = |detail: String| StoreError::Meta { path: path.clone(), detail };
    let len = std::fs::metadata(&path)
        .map_err(|e| bad(format!("{e} (not a committed view store?)")))?
        .len();
    if len > MAX_META_BYTES {
        return Err(bad(format!("{len} bytes, larger than {MAX_META_BYTES}")));
    }
    let bytes =
        std::fs::read(&path).map_err(|source| StoreError::Io { path: path.clone(), source })?;
    let meta: StoreMeta = serde_json::from_slice(&bytes).map_err(|e| bad(format!("JSON: {e}")))?;
    if meta.format != STORE_FORMAT || meta.version != 1 || meta.schema != VIEW_SCHEMA_NAME {
        return Err(bad(format!(
            "unsupported store {:?} version {} schema {:?}",
            meta.format, meta.version, meta.schema
        )));
    }
    let mut next = 0u64;
    for (i, s) in meta.scenes.iter().enumerate() {
        if s.first_record != next || s.views == 0 {
            return Err(bad(format!("scene entry {:?} is not contiguous", s.name)));
        }
        if i > 0 && meta.scenes[i - 1].name >= s.name {
            return Err(bad(format!("scene {:?} is out of order", s.name)));
        }
        next = next.checked_add(s.views).ok_or_else(|| bad("view count overflow".into()))?;
    }
    if next != meta.views {
        return Err(bad(format!("views = {} but the scenes hold {next}", meta.views)));
    }
    Ok(meta)
}

impl ViewStoreReader {
    /// Open a store: its directory, or its `store.json` or `manifest.json`.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, StoreError> {
        Self::open_with(path, ReadOptions::default())
    }

    /// Open with explicit shard read options (limits).
    pub fn open_with(path: impl AsRef<Path>, opts: ReadOptions) -> Result<Self, StoreError> {
        let path = path.as_ref();
        let dir = if path.is_dir() {
            path.to_path_buf()
        } else {
            path.parent().unwrap_or(Path::new(".")).to_path_buf()
        };
        let meta = load_meta(&dir)?;
        let manifest = dir.join(MANIFEST_NAME);
        let set = ShardSet::open(&manifest, opts)?;
        let bad = |detail: String| StoreError::Meta { path: manifest.clone(), detail };
        if set.schema() != &view_schema() {
            return Err(bad(format!("schema {:?} is not the view schema", set.schema().name)));
        }
        if set.len() != meta.views {
            return Err(bad(format!("{} records, store.json says {}", set.len(), meta.views)));
        }
        Ok(ViewStoreReader { dir, set, meta })
    }

    /// The store directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// `store.json`.
    pub fn meta(&self) -> &StoreMeta {
        &self.meta
    }

    /// The underlying shard set.
    pub fn shard_set(&self) -> &ShardSet {
        &self.set
    }

    /// Number of views.
    pub fn len(&self) -> u64 {
        self.meta.views
    }

    /// True when the store holds no views.
    pub fn is_empty(&self) -> bool {
        self.meta.views == 0
    }

    /// Scenes in store order.
    pub fn scenes(&self) -> &[SceneEntry] {
        &self.meta.scenes
    }

    /// The scene called `name`.
    pub fn scene(&self, name: &str) -> Option<&SceneEntry> {
        let s = &self.meta.scenes;
        s.binary_search_by(|e| e.name.as_str().cmp(name)).ok().and_then(|i| s.get(i))
    }

    /// The views of scene `name` in frame order (`None` if the store has no such scene).
    pub fn scene_views(&self, name: &str) -> Option<SceneViews<'_>> {
        let s = self.scene(name)?;
        Some(SceneViews { reader: self, next: s.first_record, end: s.first_record + s.views })
    }

    /// Every view in store order.
    pub fn iter(&self) -> SceneViews<'_> {
        SceneViews { reader: self, next: 0, end: self.len() }
    }

    /// The view with global id `id` (store order).
    pub fn view(&self, id: u64) -> Result<StoredView, StoreError> {
        let rec = self.set.get(id)?;
        let shard = self.set.locate(id).and_then(|(i, _)| self.set.shards().get(i));
        let path = shard.map(|r| r.path().to_path_buf()).unwrap_or_default();
        decode_record(&path, &rec)
    }

    /// The view with key `dataset/scene/frame_id`, if present.
    pub fn get(&self, key: &str) -> Result<Option<StoredView>, StoreError> {
        self.set.find_key(key).map(|id| self.view(id)).transpose()
    }
}

/// Iterator over a range of views (one scene or the whole store).
#[derive(Debug)]
pub struct SceneViews<'a> {
    reader: &'a ViewStoreReader,
    next: u64,
    end: u64,
}

impl Iterator for SceneViews<'_> {
    type Item = Result<StoredView, StoreError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.next >= self.end {
            return None;
        }
        let id = self.next;
        self.next += 1;
        Some(self.reader.view(id))
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let n = usize::try_from(self.end - self.next).unwrap_or(usize::MAX);
        (n, Some(n))
    }
}

fn scalar<T: geloc_shard::Element>(rec: &Record<'_>, name: &str) -> Result<T, StoreError> {
    let v = rec.field(name)?.to_vec::<T>()?;
    // The schema fixes the shape to [], so exactly one element was decoded.
    v.first().copied().ok_or_else(|| {
        StoreError::Shard(geloc_shard::ShardError::NoSuchField(format!("{name}: empty")))
    })
}

/// Decode one record of a view store shard.
pub fn decode_record(shard: &Path, rec: &Record<'_>) -> Result<StoredView, StoreError> {
    let key = rec.key().to_owned();
    let bad = |field: &'static str, detail: String| StoreError::BadRecord {
        shard: shard.to_path_buf(),
        record: rec.id(),
        key: key.clone(),
        field,
        detail,
    };
    let text =
        |name: &str| -> Result<String, StoreError> { Ok(rec.field(name)?.utf8()?.into_owned()) };
    let dataset = text("dataset")?;
    let scene = text("scene")?;
    let frame_id = text("frame_id")?;
    if super::view_key(&dataset, &scene, &frame_id) != key {
        return Err(bad("frame_id", "key does not match dataset/scene/frame_id".into()));
    }
    let rgb = rec.field("rgb")?.bytes()?.into_owned();
    let enc_name = text("rgb_encoding")?;
    let rgb_encoding = RgbEncoding::from_name(&enc_name)
        .ok_or_else(|| bad("rgb_encoding", format!("unknown encoding {enc_name:?}")))?;
    let width: u32 = scalar(rec, "width")?;
    let height: u32 = scalar(rec, "height")?;
    let code: u8 = scalar(rec, "depth_source")?;
    let depth_source =
        depth_source_from_code(code).ok_or_else(|| bad("depth_source", format!("code {code}")))?;
    let has_depth: u8 = scalar(rec, "has_depth")?;
    let metric: u8 = scalar(rec, "metric")?;
    let dfield = rec.field("depth")?;
    let dshape = dfield.shape().to_vec();
    let depth = match (has_depth, dshape.as_slice()) {
        (0, [0, 0]) if depth_source == DepthSource::None => None,
        (1, [h, w]) if *h == height && *w == width && depth_source != DepthSource::None => {
            let data = dfield.to_vec::<f32>()?;
            let (d, s) = DepthMap::from_f32(width as usize, height as usize, data)
                .map_err(|e| bad("depth", e.to_string()))?;
            if s.negative + s.non_finite > 0 {
                return Err(bad("depth", format!("{s:?} invalid values stored")));
            }
            Some(d)
        }
        _ => {
            let d = format!(
                "has_depth {has_depth}, depth_source {code}, shape {dshape:?} for a \
                 {width}x{height} image"
            );
            return Err(bad("depth", d));
        }
    };
    let k = rec.field("intrinsics")?.to_vec::<f64>()?;
    let intrinsics = match k.as_slice() {
        [fx, fy, cx, cy] => {
            Intrinsics::new(*fx, *fy, *cx, *cy).map_err(|e| bad("intrinsics", e.to_string()))?
        }
        _ => return Err(bad("intrinsics", format!("{} values", k.len()))),
    };
    let m = rec.field("world_from_cam")?.to_vec::<f64>()?;
    let matrix: [f64; 16] = m
        .as_slice()
        .try_into()
        .map_err(|_| bad("world_from_cam", format!("{} values", m.len())))?;
    let world_from_cam = WorldFromCam::from_matrix4(&Matrix4::from_row_slice(&matrix))
        .map_err(|e| bad("world_from_cam", e.to_string()))?;
    Ok(StoredView {
        key: key.clone(),
        dataset,
        scene,
        frame_id,
        rgb,
        rgb_encoding,
        width,
        height,
        depth,
        depth_source,
        intrinsics,
        world_from_cam,
        world_from_cam_matrix: matrix,
        metric: metric != 0,
        source: text("source")?,
        preprocessing: text("preprocessing")?,
    })
}
