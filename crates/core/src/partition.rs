//! The scene partition shared by every stage (`--partition i/N`): a scene belongs to
//! partition `xxh3_64("<dataset>/<scene>") % N`, where `dataset` is the adapter name stored
//! in the view store (the first component of every view key) and `scene` the scene id.
//!
//! The function is pure and stable (XXH3-64, seed 0, of the UTF-8 bytes), so every stage on
//! every machine assigns a scene to the same partition; a whole scene always lands in one
//! partition, which is what lets `geloc merge` reassemble outputs that are byte-identical to
//! a single-machine run.

use std::fmt;
use std::str::FromStr;

/// Partition `index` of `count` (`0 <= index < count`). `Partition::ALL` (0/1) holds
/// every scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Partition {
    index: u64,
    count: u64,
}

/// A `--partition` value that is not `i/N` with `0 <= i < N`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("partition {text:?}: {reason} (expected i/N with 0 <= i < N, e.g. 3/8)")]
pub struct PartitionError {
    /// The text given.
    pub text: String,
    /// What is wrong.
    pub reason: &'static str,
}

/// The scene key hashed by the partition function: `"<dataset>/<scene>"`.
pub fn scene_key(dataset: &str, scene: &str) -> String {
    format!("{dataset}/{scene}")
}

/// The partition (`0..count`) of a scene key `"<dataset>/<scene>"` (`count` 0 is treated
/// as 1).
pub fn partition_of_key(scene_key: &str, count: u64) -> u64 {
    xxhash_rust::xxh3::xxh3_64(scene_key.as_bytes()) % count.max(1)
}

impl Partition {
    /// Every scene (0/1).
    pub const ALL: Partition = Partition { index: 0, count: 1 };

    /// Partition `index` of `count`.
    pub fn new(index: u64, count: u64) -> Result<Self, PartitionError> {
        let text = format!("{index}/{count}");
        if count == 0 {
            return Err(PartitionError { text, reason: "N must be at least 1" });
        }
        if index >= count {
            return Err(PartitionError { text, reason: "i must be smaller than N" });
        }
        Ok(Partition { index, count })
    }

    /// The index `i`.
    pub fn index(&self) -> u64 {
        self.index
    }

    /// The number of partitions `N`.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// True for 0/1 (no split).
    pub fn is_all(&self) -> bool {
        self.count == 1
    }

    /// Whether scene `scene` of `dataset` belongs to this partition.
    pub fn contains(&self, dataset: &str, scene: &str) -> bool {
        self.count == 1 || self.contains_key(&scene_key(dataset, scene))
    }

    /// Whether the scene key `"<dataset>/<scene>"` belongs to this partition.
    pub fn contains_key(&self, scene_key: &str) -> bool {
        self.count == 1 || partition_of_key(scene_key, self.count) == self.index
    }
}

impl Default for Partition {
    fn default() -> Self {
        Partition::ALL
    }
}

impl fmt::Display for Partition {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl FromStr for Partition {
    type Err = PartitionError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let err = |reason| PartitionError { text: s.to_owned(), reason };
        let (i, n) = s.split_once('/').ok_or_else(|| err("no '/'"))?;
        let i: u64 = i.trim().parse().map_err(|_| err("i is not a non-negative integer"))?;
        let n: u64 = n.trim().parse().map_err(|_| err("N is not a positive integer"))?;
        Partition::new(i, n).map_err(|e| err(e.reason))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_rejects() {
        let p: Partition = "2/7".parse().unwrap();
        assert_eq!((p.index(), p.count(), p.to_string()), (2, 7, "2/7".to_string()));
        assert_eq!(" 0 / 1 ".parse::<Partition>().unwrap(), Partition::ALL);
        for bad in ["7/7", "1/0", "1", "a/2", "-1/2", "1/2/3", ""] {
            assert!(bad.parse::<Partition>().is_err(), "{bad:?} accepted");
        }
        assert!(Partition::new(3, 3).is_err() && Partition::new(0, 0).is_err());
    }

    #[test]
    fn every_scene_in_exactly_one_partition() {
        for n in [1u64, 2, 3, 7, 8] {
            for s in 0..200 {
                let scene = format!("scene_{s:03}/sub");
                let owners: Vec<u64> = (0..n)
                    .filter(|&i| Partition::new(i, n).unwrap().contains("megadepth", &scene))
                    .collect();
                assert_eq!(owners.len(), 1, "{scene} in {owners:?} of {n}");
                assert_eq!(owners[0], partition_of_key(&scene_key("megadepth", &scene), n));
            }
        }
    }

    #[test]
    fn hash_is_xxh3_of_the_scene_key() {
        // The documented function: xxh3_64 of "dataset/scene" modulo N.
        let h = xxhash_rust::xxh3::xxh3_64(b"co3d/apple_001");
        assert_eq!(partition_of_key("co3d/apple_001", 1000), h % 1000);
        assert_eq!(xxhash_rust::xxh3::xxh3_64(b""), 0x2d06800538d394c2);
        // Splits are not degenerate: 200 scenes over 4 partitions, each gets some.
        let mut counts = [0u32; 4];
        for s in 0..200 {
            counts[partition_of_key(&format!("d/{s}"), 4) as usize] += 1;
        }
        assert!(counts.iter().all(|&c| c > 20), "{counts:?}");
    }
}
