//! Development tool: writes a deterministic demo shard set (see `geloc_shard::sample`). Used by
//! the crash-safety test (which kills it mid-shard), the Python reader test and benchmarks.
//!
//! Usage: `geloc-shard-sample DIR [--records N] [--rgb-bytes B] [--target-bytes T]
//! [--delay-ms D] [--prefix P] [--no-fsync]`

use std::process::ExitCode;

use geloc_shard::sample::{demo_record, demo_schema};
use geloc_shard::{SetOptions, ShardSetWriter};

fn run(args: &[String]) -> Result<(), Box<dyn std::error::Error>> {
    let mut it = args.iter();
    let dir = it.next().ok_or("usage: geloc-shard-sample DIR [options]")?;
    let (mut records, mut rgb, mut delay_ms) = (40u64, 200usize, 0u64);
    let mut opts =
        SetOptions { prefix: "demo".into(), target_shard_bytes: 16 << 10, ..SetOptions::default() };
    while let Some(a) = it.next() {
        let mut val = || it.next().ok_or_else(|| format!("{a} needs a value"));
        match a.as_str() {
            "--records" => records = val()?.parse()?,
            "--rgb-bytes" => rgb = val()?.parse()?,
            "--target-bytes" => opts.target_shard_bytes = val()?.parse()?,
            "--delay-ms" => delay_ms = val()?.parse()?,
            "--prefix" => opts.prefix = val()?.clone(),
            "--no-fsync" => opts.fsync = false,
            other => return Err(format!("unknown option {other}").into()),
        }
    }
    let schema = demo_schema();
    let mut w = ShardSetWriter::create(dir, &schema, opts)?;
    for i in 0..records {
        w.push(&demo_record(&schema, i, rgb)?)?;
        if delay_ms > 0 {
            std::thread::sleep(std::time::Duration::from_millis(delay_ms));
        }
    }
    let m = w.finish()?;
    println!("{} records in {} shards", m.record_count, m.shards.len());
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
