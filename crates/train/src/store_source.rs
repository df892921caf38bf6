//! [`ViewSource`] over geloc-ingest view stores (one store per dataset): a view key
//! `dataset/scene/frame` is looked up in the store of its dataset.

use std::path::Path;

use geloc_ingest::store::ViewStoreReader;

use crate::source::{split_key, SourceView, ViewSource};
use crate::TrainError;

/// Largest decoded image accepted from a store, pixels (bounds the RGB allocation).
pub const MAX_SOURCE_PIXELS: u64 = 1 << 26;

/// Several view stores, addressed by dataset.
#[derive(Debug)]
pub struct StoreViews {
    stores: Vec<(String, ViewStoreReader)>,
}

impl StoreViews {
    /// Open view stores (directories, or their `store.json` / `manifest.json`). Two stores of
    /// the same dataset are refused.
    pub fn open(paths: &[impl AsRef<Path>]) -> Result<Self, TrainError> {
        let mut stores: Vec<(String, ViewStoreReader)> = Vec::new();
        for p in paths {
            let r = ViewStoreReader::open(p.as_ref()).map_err(|e| TrainError::Source {
                key: p.as_ref().display().to_string(),
                detail: e.to_string(),
            })?;
            let ds = r.meta().dataset.clone();
            if stores.iter().any(|(d, _)| *d == ds) {
                return Err(TrainError::Option(format!("two view stores of dataset '{ds}'")));
            }
            stores.push((ds, r));
        }
        stores.sort_by(|a, b| a.0.cmp(&b.0));
        Ok(Self { stores })
    }

    /// The datasets held, sorted.
    pub fn datasets(&self) -> Vec<&str> {
        self.stores.iter().map(|(d, _)| d.as_str()).collect()
    }
}

impl ViewSource for StoreViews {
    fn view(&self, key: &str) -> Result<SourceView, TrainError> {
        let err = |detail: String| TrainError::Source { key: key.into(), detail };
        let (dataset, _, _) = split_key(key)?;
        let (_, r) = self
            .stores
            .iter()
            .find(|(d, _)| d == dataset)
            .ok_or_else(|| err(format!("no view store of dataset '{dataset}'")))?;
        let v = r
            .get(key)
            .map_err(|e| err(e.to_string()))?
            .ok_or_else(|| err("not in the store".into()))?;
        let rgb = v.decode_rgb8(MAX_SOURCE_PIXELS).map_err(|e| err(e.to_string()))?;
        if (rgb.width, rgb.height) != (v.width, v.height) {
            return Err(err(format!(
                "image is {}x{}, the record says {}x{}",
                rgb.width, rgb.height, v.width, v.height
            )));
        }
        Ok(SourceView {
            rgb: rgb.data,
            width: v.width as usize,
            height: v.height as usize,
            depth: v.depth,
            k: v.intrinsics,
            world_from_cam: v.world_from_cam,
            world_from_cam_rows: v.world_from_cam_matrix,
            metric: v.metric,
        })
    }
}
