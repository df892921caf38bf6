#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Frames of one scene read in parallel: a single-scene ingest of the adapters with per-scene
//! state shared by their frames (ScanNet++'s camera plans, mesh and raster buffers; Waymo's
//! undistortion maps, lidar and visibility buffers; CO3D as a plain one) writes the same
//! bytes on 1 and 3 threads (one scene in flight, so only the frames run in parallel), and
//! the adapter delivers the same views, in frame-id order, to a plain sink on pools of 1 and
//! 4 threads.

mod store_support;

use std::ops::ControlFlow;
use std::path::Path;

use geloc_ingest::adapter::{RawView, Registry, SceneItem, Sink};
use geloc_ingest::run::ingest;
use geloc_ingest::Limits;
use geloc_layouts::LayoutSpec;
use store_support::{dir_bytes, opts};

fn write(ds: &str, frames: usize, dir: &Path) {
    let spec = LayoutSpec { scenes: 1, frames, width: Some(160), height: Some(120), seed: 5 };
    geloc_layouts::get(ds).unwrap().write(&spec, dir).unwrap();
}

/// A view's frame id, rgb bytes and depth bits.
type ViewBytes = (String, Vec<u8>, Vec<u32>);

/// Every view of the root's first scene, read on a pool of `threads`, and the skip count.
fn views_on(ds: &str, root: &Path, threads: usize) -> (Vec<ViewBytes>, usize) {
    let ad = Registry::builtin().get(ds).unwrap();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let scenes = ad.list_scenes(root, &Limits::default()).unwrap();
        let (mut views, mut skips): (Vec<RawView>, usize) = (Vec::new(), 0);
        ad.read_scene(
            &scenes[0],
            &Limits::default(),
            &mut Sink::new(&mut |item| {
                match item {
                    SceneItem::View(v) => views.push(*v),
                    SceneItem::Skipped(_) => skips += 1,
                }
                ControlFlow::Continue(())
            }),
        )
        .unwrap();
        let out = views
            .into_iter()
            .map(|v| {
                let d = v.depth.map(|d| d.data().iter().map(|x| x.to_bits()).collect());
                (v.frame_id, v.rgb.bytes, d.unwrap_or_default())
            })
            .collect();
        (out, skips)
    })
}

fn check(ds: &str, frames: usize) {
    let d = tempfile::tempdir().unwrap();
    let root = d.path().join("raw");
    write(ds, frames, &root);
    let (one, skips) = views_on(ds, &root, 1);
    assert_eq!(skips, 0, "{ds}: synthetic frames are all usable");
    assert!(one.len() >= frames, "{ds}: {} views", one.len());
    let ids: Vec<&String> = one.iter().map(|v| &v.0).collect();
    assert!(ids.windows(2).all(|w| w[0] < w[1]), "{ds}: views in frame-id order");
    assert!(one.iter().any(|v| !v.2.is_empty()), "{ds}: views with depth");
    assert!(views_on(ds, &root, 4) == (one, 0), "{ds}: 4 threads deliver the same views");

    let mut stores = Vec::new();
    for threads in [1, 3] {
        let out = d.path().join(format!("store{threads}"));
        let mut o = opts(&root, &out, threads);
        o.scenes_in_flight = 1;
        let rep = ingest(Registry::builtin().get(ds).unwrap(), &o).unwrap();
        assert!(rep.meta.views as usize >= frames);
        stores.push(dir_bytes(&out));
    }
    assert!(stores[0] == stores[1], "{ds}: 1 and 3 threads write the same store");
}

#[test]
fn scannetpp_frames_in_parallel() {
    check("scannetpp", 12);
}

#[test]
fn waymo_frames_in_parallel() {
    check("waymo", 9);
}

#[test]
fn co3d_frames_in_parallel() {
    check("co3d", 10);
}
