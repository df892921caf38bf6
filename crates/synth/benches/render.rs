//! Criterion benchmark: render one 640x480 frame of each rig on one thread.
//!
//! Run: `cargo bench -p geloc-synth --bench render`. Scene generation is outside the timed
//! loop; the timed body is `Scene::render_frame` (serial, the calling thread only).

#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use std::time::Duration;

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use geloc_synth::{Rig, Scene, SceneSpec};

fn bench_render(c: &mut Criterion) {
    let mut group = c.benchmark_group("render_640x480");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(4))
        .warm_up_time(Duration::from_secs(1));
    for rig in Rig::ALL {
        let scene = Scene::generate(&SceneSpec::new(rig, 10, 640, 480, 1)).unwrap();
        group.bench_function(rig.name(), |b| {
            b.iter(|| black_box(scene.render_frame(black_box(3)).unwrap()))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_render);
criterion_main!(benches);
