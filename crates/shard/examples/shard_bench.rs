//! Benchmark driver for scripts/bench_shard.sh (not a test).
//!
//! * `shard_bench write DIR RECORDS BYTES`: writes RECORDS records whose main field is BYTES
//!   of pseudo-random data (generated before timing) as a shard set with fsync; prints
//!   `write_seconds=<s> bytes=<total file bytes>` (a trailing `nofsync` skips fsync, to
//!   separate CPU from device time when profiling).
//! * `shard_bench rawwrite SRC DST`: the floor of any write(2)-based writer: loads the shard
//!   files of SRC into memory, then writes them to DST in 64 KiB `write` calls and fsyncs;
//!   prints `rawwrite_seconds=<s>`.
//! * `shard_bench read DIR RUNS SEED`: reads every record of the set in a shuffled order,
//!   alternately through `ShardSet::get` (mmap, xxh3 verified, field decoded) and through
//!   plain `pread` of the same byte ranges; prints the median seconds of each.

use std::os::unix::fs::FileExt;
use std::time::Instant;

use geloc_shard::sample::{bytes, splitmix64};
use geloc_shard::{
    DType, FieldSpec, ReadOptions, RecordBuilder, Schema, SetOptions, ShardSet, ShardSetWriter,
    MANIFEST_NAME,
};

type Res<T> = Result<T, Box<dyn std::error::Error>>;

fn write(dir: &str, records: u64, size: usize, fsync: bool) -> Res<()> {
    let schema = Schema::new(
        "bench",
        vec![FieldSpec::bytes("jpeg"), FieldSpec::array("K", DType::F64, &[Some(4)])],
    )?;
    let mut recs = Vec::with_capacity(records as usize);
    for i in 0..records {
        let mut b = RecordBuilder::new(&schema, format!("bench/{:04}/{:06}", i / 100, i));
        b.bytes("jpeg", &bytes(splitmix64(i), size))?.array(
            "K",
            &[4],
            &[500.0, 500.0, 320.0, 240.0],
        )?;
        recs.push(b.build()?);
    }
    let t = Instant::now();
    let opts = SetOptions { prefix: "bench".into(), fsync, ..SetOptions::default() };
    let mut w = ShardSetWriter::create(dir, &schema, opts)?;
    for r in &recs {
        w.push(r)?;
    }
    let pushed = t.elapsed().as_secs_f64();
    let m = w.finish()?;
    let secs = t.elapsed().as_secs_f64();
    let total: u64 = m.shards.iter().map(|s| s.bytes).sum();
    println!("write_seconds={secs:.6} bytes={total} push_seconds={pushed:.6}");
    Ok(())
}

fn rawwrite(src: &str, dst: &str) -> Res<()> {
    use std::io::Write;
    let mut files = Vec::new();
    for e in std::fs::read_dir(src)? {
        let p = e?.path();
        if p.extension().is_some_and(|x| x == "gshd") {
            files.push((p.file_name().ok_or("name")?.to_owned(), std::fs::read(&p)?));
        }
    }
    files.sort();
    std::fs::create_dir_all(dst)?;
    let t = Instant::now();
    for (name, bytes) in &files {
        let mut f = std::fs::File::create(std::path::Path::new(dst).join(name))?;
        for chunk in bytes.chunks(64 << 10) {
            f.write_all(chunk)?;
        }
        f.sync_all()?;
    }
    println!("rawwrite_seconds={:.6}", t.elapsed().as_secs_f64());
    Ok(())
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn read(dir: &str, runs: usize, seed: u64) -> Res<()> {
    let manifest = std::path::Path::new(dir).join(MANIFEST_NAME);
    let set = ShardSet::open(&manifest, ReadOptions::default())?;
    let n = set.len();
    let mut order: Vec<u64> = (0..n).collect();
    for i in (1..order.len()).rev() {
        let j = (splitmix64(seed ^ i as u64) % (i as u64 + 1)) as usize;
        order.swap(i, j);
    }
    let ranges: Vec<(usize, u64, u64)> = order
        .iter()
        .map(|&g| {
            let (s, local) = set.locate(g).ok_or("bad id")?;
            let e = set.shards()[s].entry(local)?;
            Ok((s, e.offset, e.length))
        })
        .collect::<Res<_>>()?;
    let files: Vec<std::fs::File> =
        set.shards().iter().map(|r| std::fs::File::open(r.path())).collect::<Result<_, _>>()?;
    let max_len = ranges.iter().map(|r| r.2).max().unwrap_or(0) as usize;
    let (mut t_shard, mut t_pread, mut sink) = (Vec::new(), Vec::new(), 0u64);
    for _ in 0..runs {
        let t = Instant::now();
        for &g in &order {
            let rec = set.get(g)?;
            let jpeg = rec.field_at(0)?.bytes()?;
            sink = sink
                .wrapping_add(jpeg.len() as u64 + u64::from(jpeg.first().copied().unwrap_or(0)));
        }
        t_shard.push(t.elapsed().as_secs_f64());
        let mut buf = vec![0u8; max_len];
        let t = Instant::now();
        for &(s, off, len) in &ranges {
            let b = &mut buf[..len as usize];
            files[s].read_exact_at(b, off)?;
            sink = sink.wrapping_add(u64::from(b[0]));
        }
        t_pread.push(t.elapsed().as_secs_f64());
    }
    let (a, b) = (median(t_shard), median(t_pread));
    println!("records={n} runs={runs} shard_read_median_s={a:.6} pread_median_s={b:.6} ratio_pread_over_shard={:.3} sink={sink}", b / a);
    Ok(())
}

fn main() -> Res<()> {
    let a: Vec<String> = std::env::args().skip(1).collect();
    match a.iter().map(String::as_str).collect::<Vec<_>>().as_slice() {
        ["write", dir, n, size] => write(dir, n.parse()?, size.parse()?, true),
        ["write", dir, n, size, "nofsync"] => write(dir, n.parse()?, size.parse()?, false),
        ["rawwrite", src, dst] => rawwrite(src, dst),
        ["read", dir, runs, seed] => read(dir, runs.parse()?, seed.parse()?),
        _ => Err("usage: shard_bench write DIR RECORDS BYTES | read DIR RUNS SEED".into()),
    }
}
