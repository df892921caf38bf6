//! [`PairSource`] over geloc-pairs parquet pair tables (`geloc_pairs::table`).
//!
//! A row's views are keyed `dataset/scene/view_a` and `dataset/scene/view_b` (the view store
//! key); a view id that already starts with `dataset/scene/` is used as it is. The row's
//! `buckets` mask (bit i = `Bucket::LANDSCAPE[i]`, 384 ... 160) gives the short sides served.

use std::path::{Path, PathBuf};

use crate::layout::mask_sides;
use crate::source::{PairEntry, PairSource};
use crate::TrainError;

/// Pair tables (one or more parquet files).
#[derive(Debug, Clone)]
pub struct TablePairs {
    /// The files, read in this order.
    pub paths: Vec<PathBuf>,
}

impl TablePairs {
    /// Pair tables at `paths`.
    pub fn new(paths: &[impl AsRef<Path>]) -> Self {
        Self { paths: paths.iter().map(|p| p.as_ref().to_path_buf()).collect() }
    }
}

/// The view key of a table's view id.
pub fn row_key(dataset: &str, scene: &str, view: &str) -> String {
    let prefix = format!("{dataset}/{scene}/");
    if view.starts_with(&prefix) {
        view.to_owned()
    } else {
        format!("{prefix}{view}")
    }
}

impl PairSource for TablePairs {
    fn pairs(&self) -> Result<Vec<PairEntry>, TrainError> {
        let mut out = Vec::new();
        for p in &self.paths {
            let rows = geloc_pairs::table::read_table(p).map_err(|e| TrainError::Source {
                key: p.display().to_string(),
                detail: e.to_string(),
            })?;
            out.extend(rows.into_iter().map(|r| PairEntry {
                a: row_key(&r.dataset, &r.scene, &r.view_a),
                b: row_key(&r.dataset, &r.scene, &r.view_b),
                short_sides: mask_sides(u16::from(r.buckets)),
            }));
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_of_rows() {
        assert_eq!(row_key("co3d", "apple/1", "000012"), "co3d/apple/1/000012");
        assert_eq!(row_key("co3d", "apple/1", "co3d/apple/1/000012"), "co3d/apple/1/000012");
    }
}
