//! Where the checker's pairs come from: a training-shard set (`geloc_train::TrainSet`) with a
//! pair list or consecutive views, or a synthetic scene; and the seeded sample of pairs.

use std::path::Path;

use geloc_train::TrainSet;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::QaError;

/// Largest pair-list file accepted (bytes).
pub const MAX_PAIR_LIST: u64 = 1 << 30;

/// Parse a pair list: one pair per line, `view_a view_b` (whitespace-separated keys);
/// blank lines and lines starting with `#` are skipped.
pub fn parse_pair_list(text: &str, what: &str) -> Result<Vec<(String, String)>, QaError> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut it = line.split_whitespace();
        match (it.next(), it.next(), it.next()) {
            (Some(a), Some(b), None) => out.push((a.to_owned(), b.to_owned())),
            _ => {
                return Err(QaError::Config {
                    what: format!("{what} line {}", i + 1),
                    detail: format!("expected `view_a view_b`, got {line:?}"),
                })
            }
        }
    }
    Ok(out)
}

/// Read a pair-list file (bounded size).
pub fn read_pair_list(path: &Path) -> Result<Vec<(String, String)>, QaError> {
    let io = |source| QaError::Io { path: path.into(), source };
    let len = std::fs::metadata(path).map_err(io)?.len();
    if len > MAX_PAIR_LIST {
        return Err(QaError::Config {
            what: path.display().to_string(),
            detail: format!("{len} bytes, more than {MAX_PAIR_LIST}"),
        });
    }
    let text = std::fs::read_to_string(path).map_err(io)?;
    parse_pair_list(&text, &path.display().to_string())
}

/// Pairs of consecutive views (record-id order) within each scene of a shard set, as ids.
pub fn consecutive_pairs(set: &TrainSet) -> Result<Vec<(u64, u64)>, QaError> {
    let mut out = Vec::new();
    let mut prev: Option<(u64, String)> = None;
    for id in 0..set.len() {
        let info = set.info(id)?;
        let scene = geloc_train::source::scene_of(&info.key)?.to_owned();
        let ds = info.key.split('/').next().unwrap_or("").to_owned();
        let tag = format!("{ds}/{scene}");
        if let Some((p, ptag)) = &prev {
            if *ptag == tag {
                out.push((*p, id));
            }
        }
        prev = Some((id, tag));
    }
    Ok(out)
}

/// A seeded sample of `n` of `items` (all when `n >= len`), kept in input order.
pub fn sample<T: Clone>(items: &[T], n: usize, seed: u64) -> Vec<T> {
    if n >= items.len() {
        return items.to_vec();
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut idx = rand::seq::index::sample(&mut rng, items.len(), n).into_vec();
    idx.sort_unstable();
    idx.into_iter().filter_map(|i| items.get(i).cloned()).collect()
}

/// The largest bucket short side both views serve.
pub fn common_bucket(a: &geloc_train::ViewInfo, b: &geloc_train::ViewInfo) -> Option<usize> {
    a.served.iter().copied().filter(|s| b.served.contains(s)).max()
}
