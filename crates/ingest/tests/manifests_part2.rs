#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The part-2 dataset manifests load with the manifest loader, agree with their adapters'
//! metric / has_depth flags, and their split rules put the writers' scenes where DUSt3R /
//! ReLoc3R would.

use std::path::PathBuf;

use geloc_ingest::adapter::Registry;
use geloc_ingest::manifest::DatasetManifest;

fn load(name: &str) -> DatasetManifest {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../../manifests/{name}.toml"));
    DatasetManifest::load(&p).unwrap().manifest
}

#[test]
fn manifests_agree_with_adapters_and_split_scenes() {
    for name in ["blendedmvs", "habitat", "realestate10k", "staticthings3d", "wildrgbd"] {
        let m = load(name);
        let ad = Registry::builtin().get(name).unwrap();
        assert_eq!(m.name, name);
        assert_eq!(m.metric, Some(ad.metric()), "{name}");
        assert_eq!(m.has_depth, Some(ad.has_depth()), "{name}");
    }
    let b = load("blendedmvs");
    // seq_low = 1000 (0x3e8): validation; 1007: train; prefixed variant folders keep the rule.
    assert_eq!(b.split_of("5a0b000000000000000003e8"), "val");
    assert_eq!(b.split_of("5a0b000100000000000003ef"), "train");
    assert_eq!(b.split_of("BlendedMVS++/5a0b000000000000000003e8"), "val");
    let r = load("realestate10k");
    assert_eq!(r.split_of("test/0bf152ef84195293"), "test");
    assert_eq!(r.split_of("train/0bf152ef84195293"), "train");
    assert_eq!(load("staticthings3d").split_of("TRAIN/A/0000"), "train");
    assert!(!load("wildrgbd").selects("chair/scene_490"));
}
