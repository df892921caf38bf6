//! Determinism: same spec -> identical scene and frames; different seeds differ; rendering
//! does not depend on the rayon thread count.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use geloc_synth::{Frame, Rig, Scene, SceneSpec};

fn render(spec: &SceneSpec) -> Vec<Frame> {
    Scene::generate(spec).unwrap().render_all().unwrap()
}

#[test]
fn same_seed_gives_identical_frames_and_different_seeds_differ() {
    for rig in Rig::ALL {
        let spec = SceneSpec::new(rig, 6, 48, 36, 42);
        let (a, b) = (render(&spec), render(&spec));
        assert_eq!(a, b, "{rig}: two renders of the same spec differ");
        let c = render(&SceneSpec { seed: 43, ..spec });
        assert!(
            a.iter().zip(&c).any(|(x, y)| x.rgb != y.rgb),
            "{rig}: seeds 42 and 43 render alike"
        );
        assert!(
            a.iter().zip(&c).any(|(x, y)| x.world_from_cam != y.world_from_cam),
            "{rig}: seeds 42 and 43 give the same cameras"
        );
    }
}

#[test]
fn output_does_not_depend_on_thread_count() {
    for rig in [Rig::Drive, Rig::Stereo, Rig::Orbit] {
        let scene = Scene::generate(&SceneSpec::new(rig, 10, 64, 48, 9)).unwrap();
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| scene.render_all().unwrap())
        };
        let one = run(1);
        assert_eq!(one, run(2), "{rig}: 1 vs 2 threads");
        let serial: Vec<Frame> = (0..scene.len()).map(|i| scene.render_frame(i).unwrap()).collect();
        assert_eq!(one, serial, "{rig}: parallel vs serial");
    }
}
