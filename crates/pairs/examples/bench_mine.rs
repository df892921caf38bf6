//! Mining benchmark (run by scripts/bench_pairs.sh): pairs scored per second on one core, and
//! total mining time for synthetic drive scenes (geloc-synth `Rig::Drive`, a trajectory whose
//! length grows with the view count) of the given sizes.
//!
//! Usage: bench_mine [--width W] [--height H] [--threads T] N1 N2 ...

use std::time::Instant;

use geloc_pairs::mine::{mine_scene, Candidates, Keep, MineConfig};
use geloc_pairs::views::{InMemoryScene, MemoryView, ViewMeta};
use geloc_synth::{Rig, Scene, SceneSpec};

fn scene(frames: usize, w: usize, h: usize) -> Result<InMemoryScene, Box<dyn std::error::Error>> {
    let s = Scene::generate(&SceneSpec::new(Rig::Drive, frames, w, h, 42))?;
    let views = s
        .render_all()?
        .into_iter()
        .map(|f| MemoryView {
            meta: ViewMeta {
                id: format!("{:07}", f.index),
                k: f.intrinsics,
                world_from_cam: f.world_from_cam,
                width: f.width,
                height: f.height,
            },
            depth: Some(f.depth),
        })
        .collect();
    Ok(InMemoryScene { dataset: "synth".into(), scene: format!("drive-{frames}"), views })
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let (mut w, mut h, mut threads, mut sizes) = (64usize, 48usize, 0usize, Vec::new());
    while let Some(a) = args.next() {
        match a.as_str() {
            "--width" => w = args.next().ok_or("--width needs a value")?.parse()?,
            "--height" => h = args.next().ok_or("--height needs a value")?.parse()?,
            "--threads" => threads = args.next().ok_or("--threads needs a value")?.parse()?,
            n => sizes.push(n.parse::<usize>()?),
        }
    }
    // 1. Scoring throughput on one core: brute force over a 200-view scene.
    let s = scene(200, w, h)?;
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let all = MineConfig { candidates: Candidates::All, keep: Keep::All, ..MineConfig::default() };
    let t = Instant::now();
    let (_, st) = one.install(|| mine_scene(&s, &all))?;
    let secs = t.elapsed().as_secs_f64();
    println!(
        "score_1core views=200 image={w}x{h} pairs_scored={} seconds={secs:.3} pairs_per_second_per_core={:.0}",
        st.scored,
        st.scored as f64 / secs
    );
    // 2. Mining time vs scene size with the default (pruned) configuration.
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
    let mut prev: Option<(usize, f64)> = None;
    for n in sizes {
        let t0 = Instant::now();
        let s = scene(n, w, h)?;
        let render = t0.elapsed().as_secs_f64();
        let t = Instant::now();
        let (_, st) = pool.install(|| mine_scene(&s, &MineConfig::default()))?;
        let secs = t.elapsed().as_secs_f64();
        let growth = prev.map_or(String::from("-"), |(pn, ps)| {
            format!("{:.2}", (secs / ps).ln() / (n as f64 / pn as f64).ln())
        });
        println!(
            "mine views={n} threads={} candidates={} scored={} kept={} seconds={secs:.3} render_seconds={render:.1} growth_exponent={growth}",
            pool.current_num_threads(),
            st.candidates,
            st.scored,
            st.kept
        );
        prev = Some((n, secs));
    }
    Ok(())
}
