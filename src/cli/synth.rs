//! `geloc synth`: render a deterministic synthetic scene with exact ground truth and write it
//! in the neutral layout of [`geloc_synth::neutral`] (RGB PNG, 16-bit millimetre depth PNG,
//! f32 depth EXR, one camera JSON per frame, scene.json), or, with `--layout <dataset>`, write
//! synthetic scenes in that dataset's native raw layout through [`geloc_layouts`].

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Args, ValueEnum};
use geloc_synth::{neutral, Rig, Scene, SceneSpec, SynthError};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;

use super::EXIT_BAD_INPUT;

const AFTER_HELP: &str = "\
Example:
  geloc synth --rig orbit --frames 8 --width 320 --height 240 --seed 1 --out out/orbit

Rigs: orbit (CO3D, WildRGB-D), indoor (ScanNet++, ARKitScenes), drive (Waymo, 5 cameras:
frame i is camera i % 5), scattered (Habitat, BlendedMVS, MegaDepth), walk (RealEstate10K;
depth is rendered although that dataset has none), stereo (StaticThings3D; frames 2k, 2k+1 are
a left/right pair, so --frames must be even).

Output: DIR/scene.json, DIR/rgb/NNNNNN.png, DIR/depth_mm/NNNNNN.png (uint16 millimetres,
0 = invalid; depths above 65.535 m are written as 0 and counted in cameras/NNNNNN.json),
DIR/depth_exr/NNNNNN.exr (f32 metres, channel Z), DIR/cameras/NNNNNN.json (K, world_from_cam
4x4 row-major, OpenCV axes). The same arguments always give byte-identical files.

Layouts: `geloc synth --layout <dataset> --scenes K --out DIR` writes K synthetic scenes in
the dataset's raw release layout (real file names, encodings, units and camera conventions)
plus DIR/_geloc_ground_truth/ (exact K, poses and depth per frame) for round-trip tests.
No --partition: some layouts write dataset-level index files that list every scene
(ARKitScenes metadata.csv, CO3D set_lists), so N writers of one root would race on them;
write the synthetic root once (seconds) and partition from `geloc ingest --partition i/N`
on (docs/SCALE.md).

Exit codes: 0 ok, 2 bad usage or bad input.";

fn after_help() -> String {
    let mut s = String::from(AFTER_HELP);
    s.push_str("\n\nAvailable layouts (--layout):");
    for l in geloc_layouts::registry() {
        s.push_str(&format!("\n  {:<16} {}", l.name(), l.description()));
    }
    s
}

fn layout_names() -> String {
    geloc_layouts::registry().iter().map(|l| l.name()).collect::<Vec<_>>().join(", ")
}

/// Arguments of `geloc synth`.
#[derive(Debug, Args)]
#[command(after_help = after_help())]
pub struct SynthArgs {
    /// Scene family and camera motion (neutral layout).
    #[arg(long, value_enum, required_unless_present = "layout", conflicts_with = "layout")]
    rig: Option<RigArg>,
    /// Write the scenes in this dataset's native raw layout instead (names listed below).
    #[arg(long, value_name = "DATASET")]
    layout: Option<String>,
    /// Number of scenes to write with --layout.
    #[arg(long, default_value_t = 2)]
    scenes: usize,
    /// Number of frames to render (per scene with --layout).
    #[arg(long, default_value_t = 8)]
    frames: usize,
    /// Image width in pixels [default: 320; with --layout, the dataset's typical size].
    #[arg(long)]
    width: Option<usize>,
    /// Image height in pixels [default: 240; with --layout, the dataset's typical size].
    #[arg(long)]
    height: Option<usize>,
    /// Seed of the scene and cameras.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output directory (created; existing files of the layout are overwritten).
    #[arg(long)]
    out: PathBuf,
    /// Do not cut sensor-style depth holes.
    #[arg(long)]
    no_holes: bool,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum RigArg {
    Orbit,
    Indoor,
    Drive,
    Scattered,
    Walk,
    Stereo,
}

impl From<RigArg> for Rig {
    fn from(r: RigArg) -> Self {
        match r {
            RigArg::Orbit => Rig::Orbit,
            RigArg::Indoor => Rig::Indoor,
            RigArg::Drive => Rig::Drive,
            RigArg::Scattered => Rig::Scattered,
            RigArg::Walk => Rig::Walk,
            RigArg::Stereo => Rig::Stereo,
        }
    }
}

/// Run `geloc synth`.
pub fn run(args: SynthArgs) -> anyhow::Result<ExitCode> {
    if let Some(name) = &args.layout {
        return run_layout(name, &args);
    }
    let Some(rig) = args.rig else {
        eprintln!("error: one of --rig or --layout is required");
        return Ok(ExitCode::from(EXIT_BAD_INPUT));
    };
    let spec = SceneSpec {
        rig: rig.into(),
        frames: args.frames,
        width: args.width.unwrap_or(320),
        height: args.height.unwrap_or(240),
        seed: args.seed,
        holes: !args.no_holes,
    };
    if let Err(e) = spec.validate() {
        eprintln!("error: {e}");
        return Ok(ExitCode::from(EXIT_BAD_INPUT));
    }
    let scene = Scene::generate(&spec).context("generating the scene")?;
    neutral::create_layout(&args.out)?;

    let bar = ProgressBar::with_draw_target(Some(spec.frames as u64), ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:40}] {pos}/{len} frames ({eta})")
            .map_err(|e| anyhow::anyhow!("progress template: {e}"))?
            .progress_chars("=> "),
    );
    bar.set_prefix(format!("synth {}", spec.rig));
    let records = (0..scene.len())
        .into_par_iter()
        .map(|i| {
            let frame = scene.render_frame(i)?;
            let record = neutral::write_frame(&args.out, &frame)?;
            bar.inc(1);
            Ok(record)
        })
        .collect::<Result<Vec<_>, SynthError>>()?;
    bar.finish_and_clear();
    let summary = neutral::write_scene_json(&args.out, &scene, &records)?;
    let valid: usize = records.iter().map(|r| r.depth.valid_pixels).sum();
    let total = spec.frames * spec.width * spec.height;
    println!(
        "wrote {} frames ({}x{}, rig {}, seed {}) to {}: {:.1}% of pixels have depth, \
         {} depths above 65.535 m written as 0 in the mm PNGs",
        spec.frames,
        spec.width,
        spec.height,
        spec.rig,
        spec.seed,
        args.out.display(),
        100.0 * valid as f64 / total as f64,
        summary.mm_overflow_total
    );
    Ok(ExitCode::SUCCESS)
}

/// `geloc synth --layout NAME`: write synthetic scenes in a dataset's native layout.
fn run_layout(name: &str, args: &SynthArgs) -> anyhow::Result<ExitCode> {
    let Some(layout) = geloc_layouts::get(name) else {
        eprintln!("error: unknown layout {name:?}; available layouts: {}", layout_names());
        return Ok(ExitCode::from(EXIT_BAD_INPUT));
    };
    if args.scenes == 0 || args.frames < 2 {
        eprintln!("error: --layout needs --scenes >= 1 and --frames >= 2");
        return Ok(ExitCode::from(EXIT_BAD_INPUT));
    }
    let spec = geloc_layouts::LayoutSpec {
        scenes: args.scenes,
        frames: args.frames,
        width: args.width,
        height: args.height,
        seed: args.seed,
    };
    match layout.write(&spec, &args.out) {
        Ok(s) => {
            println!(
                "wrote {} scenes, {} frames, {} files in the {} layout to {}",
                s.scenes,
                s.frames,
                s.files,
                layout.name(),
                args.out.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Err(
            e @ (geloc_layouts::LayoutError::InvalidSpec(_) | geloc_layouts::LayoutError::Synth(_)),
        ) => {
            eprintln!("error: {e}");
            Ok(ExitCode::from(EXIT_BAD_INPUT))
        }
        Err(e) => Err(e).with_context(|| format!("writing the {name} layout")),
    }
}
