//! `geloc synth --layout` and `geloc ingest` without the CLI binary, for
//! scripts/bench_ingest.sh when the `geloc` binary is not built (`--driver example`): the same
//! library calls ([`geloc_layouts::Layout::write`], [`geloc_ingest::run::ingest`] with the
//! CLI's defaults: no manifest, fsync on, no progress bar). `GELOC_BENCH_NO_FSYNC=1` turns
//! fsync off, to measure its share of the wall time (never for real stores).
//!
//! Usage: `ingest_run synth <dataset> <scenes> <frames> <out> [<W>x<H>]` or
//! `ingest_run ingest <dataset> <root> <out> <threads>`.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use geloc_ingest::run::{ingest, IngestOptions};
use geloc_ingest::Registry;
use geloc_layouts::LayoutSpec;

fn main() {
    geloc_ingest::alloc::tune_allocator();
    let a: Vec<String> = std::env::args().skip(1).collect();
    match a.iter().map(String::as_str).collect::<Vec<_>>()[..] {
        ["synth", ds, scenes, frames, out, ref size @ ..] if size.len() <= 1 => {
            let (width, height) = match size.first() {
                Some(s) => {
                    let (w, h) = s.split_once('x').expect("size WxH");
                    (Some(w.parse().expect("width")), Some(h.parse().expect("height")))
                }
                None => (None, None),
            };
            let layout = geloc_layouts::get(ds).unwrap_or_else(|| {
                eprintln!("no layout {ds}");
                std::process::exit(2)
            });
            let spec = LayoutSpec {
                scenes: scenes.parse().unwrap(),
                frames: frames.parse().unwrap(),
                width,
                height,
                seed: 1,
            };
            layout.write(&spec, std::path::Path::new(out)).unwrap();
        }
        ["ingest", ds, root, out, threads] => {
            let adapter = Registry::builtin().get(ds).expect("adapter");
            let mut opts = IngestOptions::new(root, out);
            opts.threads = threads.parse().unwrap();
            opts.progress = false;
            // For measuring what fsync costs (never for real stores).
            opts.fsync = std::env::var_os("GELOC_BENCH_NO_FSYNC").is_none();
            let rep = ingest(adapter, &opts).unwrap();
            println!("{rep:?}");
        }
        _ => panic!(
            "usage: ingest_run synth DS SCENES FRAMES OUT [WxH] | ingest DS ROOT OUT THREADS"
        ),
    }
}
