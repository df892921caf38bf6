#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The builder streams scene by scene: it reads a scene's pairs only after every earlier
//! scene is built, builds each view once, and writes the same bytes as the in-memory
//! grouping of the same pairs. A builder that collected every scene up front (holding all
//! pairs and views of the dataset) fails `reads_one_scene_ahead_at_most`.

mod common;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use geloc_train::source::{group_by_scene, scene_of, SceneIter};
use geloc_train::synthetic::{SynthPairs, SynthSource};
use geloc_train::{build, PairEntry, PairSource, SourceView, TrainError, ViewSource, SHORT_SIDES};

/// A pair source that counts the scenes the builder has pulled.
struct Counting<'a> {
    inner: &'a SynthPairs,
    pulled: &'a AtomicUsize,
}

impl PairSource for Counting<'_> {
    fn pairs(&self) -> Result<Vec<PairEntry>, TrainError> {
        panic!("the builder must read scene by scene, not every pair at once")
    }
    fn scenes(&self) -> Result<SceneIter<'_>, TrainError> {
        let pulled = self.pulled;
        let it = group_by_scene(self.inner.0.clone())?.inspect(move |_| {
            pulled.fetch_add(1, Ordering::SeqCst);
        });
        Ok(Box::new(it))
    }
}

/// A view source that records, for every view built, how many scenes had been pulled.
struct Watching<'a> {
    inner: &'a SynthSource,
    pulled: &'a AtomicUsize,
    log: Mutex<Vec<(String, usize)>>,
}

impl ViewSource for Watching<'_> {
    fn view(&self, key: &str) -> Result<SourceView, TrainError> {
        let n = self.pulled.load(Ordering::SeqCst);
        self.log.lock().unwrap().push((key.to_owned(), n));
        self.inner.view(key)
    }
}

#[test]
fn reads_one_scene_ahead_at_most() {
    let f = common::fixture();
    let pairs = f.source.chain_pairs(1, &SHORT_SIDES);
    let pulled = AtomicUsize::new(0);
    let src = Counting { inner: &pairs, pulled: &pulled };
    let views = Watching { inner: &f.source, pulled: &pulled, log: Mutex::new(Vec::new()) };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("stream");
    let s = build(&views, &src, &out, &common::opts()).unwrap();

    let mut scenes: Vec<String> =
        pairs.0.iter().map(|p| scene_of(&p.a).unwrap().to_owned()).collect();
    scenes.sort();
    scenes.dedup();
    assert!(scenes.len() >= 4, "the fixture has several scenes");
    assert_eq!(s.scenes as usize, scenes.len());
    assert_eq!(pulled.load(Ordering::SeqCst), scenes.len(), "every scene read once");
    let log = views.log.into_inner().unwrap();
    assert_eq!(log.len() as u64, s.views_written + s.views_not_served, "each view built once");
    for (key, n) in &log {
        let idx = scenes.iter().position(|x| x == scene_of(key).unwrap()).unwrap();
        assert_eq!(*n, idx + 1, "view {key} (scene {idx}) built with {n} scenes read");
    }
    // Streaming changes nothing in the output: the fixture was built through the default
    // (in-memory) grouping of the same pairs.
    assert_eq!(files(&out), files(&f.dir));
}

fn files(dir: &std::path::Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap())
        })
        .collect();
    v.sort();
    assert!(v.len() > 2, "several shards");
    v
}

#[test]
fn pairs_across_scenes_and_unordered_scenes_are_refused() {
    let f = common::fixture();
    let tmp = tempfile::tempdir().unwrap();
    let mut pairs = f.source.chain_pairs(1, &SHORT_SIDES);
    let other = pairs.0.last().unwrap().a.clone();
    pairs.0[0].b = other;
    let e = build(&f.source, &pairs, &tmp.path().join("x"), &common::opts()).unwrap_err();
    assert!(e.to_string().contains("names a view of another scene"), "{e}");

    struct Reversed(SynthPairs);
    impl PairSource for Reversed {
        fn pairs(&self) -> Result<Vec<PairEntry>, TrainError> {
            self.0.pairs()
        }
        fn scenes(&self) -> Result<SceneIter<'_>, TrainError> {
            let mut v: Vec<_> = group_by_scene(self.0 .0.clone())?.collect();
            v.reverse();
            Ok(Box::new(v.into_iter()))
        }
    }
    let r = Reversed(f.source.chain_pairs(1, &SHORT_SIDES));
    let e = build(&f.source, &r, &tmp.path().join("y"), &common::opts()).unwrap_err();
    assert!(e.to_string().contains("out of order"), "{e}");
}
