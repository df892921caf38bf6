#![allow(clippy::unwrap_used, clippy::expect_used)]
//! `geloc build` end to end: a synthetic view store and a parquet pair table -> training
//! shards that the reader opens; partitions, bad arguments.

use std::path::Path;
use std::process::Command;

use geloc_ingest::adapter::{DepthSource, RawView, RgbImage};
use geloc_ingest::formats::image_size::ImageEncoding;
use geloc_ingest::store::rgb::{encode_png, Rgb8};
use geloc_ingest::store::writer::config_hash;
use geloc_ingest::store::{
    encode_view, RgbPolicy, StoreMeta, StoreOptions, ViewStoreWriter, STORE_FORMAT,
    VIEW_SCHEMA_NAME,
};
use geloc_pairs::table::{write_table, PairRow};
use geloc_synth::{Rig, Scene, SceneSpec};
use geloc_train::TrainSet;

fn geloc() -> Command {
    Command::new(env!("CARGO_BIN_EXE_geloc"))
}

fn write_store(dir: &Path, scenes: &[(&str, &Scene)]) {
    let opts = StoreOptions { rgb: RgbPolicy::Source, ..StoreOptions::default() };
    let mut w = ViewStoreWriter::create(dir, &opts, false).unwrap();
    let params = serde_json::json!({});
    for (name, sc) in scenes {
        for i in 0..sc.len() {
            let f = sc.render_frame(i).unwrap();
            let img = Rgb8 { width: f.width as u32, height: f.height as u32, data: f.rgb.clone() };
            let raw = RawView {
                dataset: "synthds",
                scene: (*name).into(),
                frame_id: format!("{i:06}"),
                rgb: RgbImage { bytes: encode_png(&img).unwrap(), encoding: ImageEncoding::Png },
                width: f.width as u32,
                height: f.height as u32,
                depth: Some(f.depth),
                depth_source: DepthSource::Dataset,
                intrinsics: f.intrinsics,
                world_from_cam: f.world_from_cam,
                metric: true,
                has_depth: true,
                source: dir.join("x.png"),
            };
            w.push(&encode_view(&raw, dir, opts.rgb, &params).unwrap()).unwrap();
        }
    }
    let config = serde_json::json!({});
    let meta = StoreMeta {
        format: STORE_FORMAT.into(),
        version: 1,
        schema: VIEW_SCHEMA_NAME.into(),
        dataset: "synthds".into(),
        description: "synthetic".into(),
        metric: true,
        has_depth: true,
        manifest: None,
        config_xxh3: config_hash(&config),
        config,
        views: 0,
        scenes: Vec::new(),
        skipped: Default::default(),
    };
    w.finish(meta, |_| None, false).unwrap();
}

fn row(scene: &str, a: usize, b: usize, buckets: u8) -> PairRow {
    PairRow {
        dataset: "synthds".into(),
        split: "train".into(),
        scene: scene.into(),
        view_a: format!("{a:06}"),
        view_b: format!("{b:06}"),
        overlap_ab: 0.5,
        overlap_ba: 0.5,
        corr_ab: 100,
        corr_ba: 100,
        buckets,
        source: "mined".into(),
        rotation_deg: f64::NAN,
        baseline: f64::NAN,
        score: f64::NAN,
    }
}

#[test]
fn geloc_build_from_a_store_and_a_pair_table() {
    let tmp = tempfile::tempdir().unwrap();
    let s1 = Scene::generate(&SceneSpec::new(Rig::Orbit, 3, 320, 240, 5)).unwrap();
    let s2 = Scene::generate(&SceneSpec::new(Rig::Indoor, 3, 320, 180, 6)).unwrap();
    let store = tmp.path().join("store");
    write_store(&store, &[("a", &s1), ("b", &s2)]);
    let table = tmp.path().join("pairs.parquet");
    // Scene a: 512x384 and 512x160 (bits 0 and 4); scene b: 512x288 only (bit 2).
    let mut rows = vec![row("a", 0, 1, 0b10001), row("a", 1, 2, 0b00001), row("b", 0, 2, 0b00100)];
    write_table(&table, &mut rows).unwrap();
    let out = tmp.path().join("shards");
    let st = geloc()
        .args(["build", "--store"])
        .arg(&store)
        .arg("--pairs")
        .arg(&table)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    assert!(String::from_utf8_lossy(&st.stderr).contains("5 views written"));
    let set = TrainSet::open(out.join("manifest.json")).unwrap();
    assert_eq!(set.len(), 5);
    let a0 = set.info(set.id_of("synthds/a/000000").unwrap()).unwrap();
    assert_eq!(a0.served, vec![384, 160]);
    assert_eq!((a0.width, a0.height), (512, 384));
    let b0 = set.info(set.id_of("synthds/b/000000").unwrap()).unwrap();
    assert_eq!(b0.served, vec![288]);
    assert_eq!((b0.width, b0.height), (512, 288));
    assert!(set.find("synthds/b/000001").is_none());
    let p =
        set.pair(a0.id, set.id_of("synthds/a/000001").unwrap(), 160, &Default::default()).unwrap();
    assert!(p.corr.unwrap().num_depth_ok() > 0);

    // Partitions split the scenes; bad arguments exit with 2.
    let mut total = 0;
    for i in 0..2 {
        let dir = tmp.path().join(format!("p{i}"));
        let st = geloc()
            .args(["build", "--partition", &format!("{i}/2"), "--store"])
            .arg(&store)
            .arg("--pairs")
            .arg(&table)
            .arg("--out")
            .arg(&dir)
            .status()
            .unwrap();
        assert!(st.success());
        total += TrainSet::open(dir.join("manifest.json")).unwrap().len();
    }
    assert_eq!(total, 5);
    for bad in [vec!["--partition", "2/2"], vec!["--policy", "crop"]] {
        let st = geloc()
            .arg("build")
            .args(&bad)
            .arg("--store")
            .arg(&store)
            .arg("--pairs")
            .arg(&table)
            .arg("--out")
            .arg(tmp.path().join("bad"))
            .output()
            .unwrap();
        assert_eq!(st.status.code(), Some(2), "{bad:?}: {}", String::from_utf8_lossy(&st.stderr));
    }
}
