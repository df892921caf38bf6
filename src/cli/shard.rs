//! `geloc shard`: inspect and verify geloc shard files and shard sets (docs/FORMAT.md).

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, Subcommand};
use geloc_shard::format::MAGIC;
use geloc_shard::{verify_manifest, Manifest, ReadOptions, ShardError, ShardReader, MANIFEST_NAME};

use super::EXIT_CHECK_FAILED;

const AFTER_HELP: &str = "\
Examples:
  geloc shard inspect out/views/views-00000.gshd
  geloc shard verify out/views            (a directory holding manifest.json)
  geloc shard verify out/views/manifest.json
  geloc shard verify out/views/views-00003.gshd

verify checks the header and metadata digests, every record's xxh3 and field encoding, and
for a manifest also each shard's record count, size and whole-file xxh3 and that keys are
unique across shards. Each bad record is printed as `BAD <shard> record <id>: <error>`.

Exit codes: 0 ok, 1 a check failed, 2 bad usage or unreadable input.";

/// Arguments of `geloc shard`.
#[derive(Debug, Args)]
#[command(after_help = AFTER_HELP)]
pub struct ShardArgs {
    #[command(subcommand)]
    command: ShardCommand,
}

#[derive(Debug, Subcommand)]
enum ShardCommand {
    /// Print the header, schema, record count, key range and sizes of a shard file or of
    /// every shard of a manifest.
    Inspect {
        /// A `.gshd` file, a manifest.json, or a directory holding one.
        path: PathBuf,
    },
    /// Check every checksum (and the manifest's digests); exit 1 listing each bad record.
    Verify {
        /// A `.gshd` file, a manifest.json, or a directory holding one.
        path: PathBuf,
    },
}

/// Run `geloc shard`.
pub fn run(args: ShardArgs) -> anyhow::Result<ExitCode> {
    match args.command {
        ShardCommand::Inspect { path } => inspect(&path),
        ShardCommand::Verify { path } => verify(&path),
    }
}

enum Target {
    Shard(PathBuf),
    Manifest(PathBuf),
}

fn classify(path: &Path) -> anyhow::Result<Target> {
    if path.is_dir() {
        return Ok(Target::Manifest(path.join(MANIFEST_NAME)));
    }
    let mut head = [0u8; 8];
    let mut f = std::fs::File::open(path)
        .map_err(|e| anyhow::anyhow!("{}: cannot open: {e}", path.display()))?;
    let n = f.read(&mut head).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let is_json = path.extension().is_some_and(|e| e == "json");
    if !is_json || MAGIC.starts_with(&head[..n]) || head[..n].starts_with(MAGIC) {
        Ok(Target::Shard(path.to_path_buf()))
    } else {
        Ok(Target::Manifest(path.to_path_buf()))
    }
}

fn inspect(path: &Path) -> anyhow::Result<ExitCode> {
    match classify(path)? {
        Target::Shard(p) => inspect_shard(&p)?,
        Target::Manifest(m) => {
            let manifest = Manifest::load(&m)?;
            println!("manifest {}", m.display());
            println!("  records {}  shards {}", manifest.record_count, manifest.shards.len());
            let dir = m.parent().unwrap_or(Path::new("."));
            for s in &manifest.shards {
                println!();
                inspect_shard(&dir.join(&s.file))?;
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn inspect_shard(path: &Path) -> anyhow::Result<()> {
    let r = ShardReader::open(path)?;
    let (h, f) = (r.header(), r.footer());
    println!("shard {}", path.display());
    println!("  version {}.{}  file {} bytes  records {}", h.major, h.minor, f.file_len, r.len());
    let data = f.index_offset - h.data_offset;
    println!(
        "  data {} bytes at {}  index at {}  keys {} bytes",
        data, h.data_offset, f.index_offset, f.keys_len
    );
    let schema = r.schema();
    println!("  schema '{}' ({} fields)", schema.name, schema.fields.len());
    let (mut stored, mut raw) = (vec![0u64; schema.fields.len()], vec![0u64; schema.fields.len()]);
    let mut bad = 0u64;
    for id in 0..r.len() {
        let Ok(rec) = r.get(id) else {
            bad += 1;
            continue;
        };
        for (i, (s, w)) in stored.iter_mut().zip(raw.iter_mut()).enumerate() {
            if let Ok(fv) = rec.field_at(i) {
                *s += fv.stored().len() as u64;
                *w += fv.raw_len();
            }
        }
    }
    for (i, fs) in schema.fields.iter().enumerate() {
        let shape: Vec<String> =
            fs.shape.iter().map(|d| d.map_or("*".to_owned(), |n| n.to_string())).collect();
        let comp = match fs.compression {
            geloc_shard::Compression::None => "none".to_owned(),
            geloc_shard::Compression::Zstd(l) => format!("zstd:{l}"),
        };
        println!(
            "    {:<16} {:<5} [{}] {:<7} stored {} raw {} bytes",
            fs.name,
            fs.dtype.name(),
            shape.join(","),
            comp,
            stored[i],
            raw[i]
        );
    }
    if let (Some(first), Some(last)) = (r.first_key(), r.last_key()) {
        println!("  keys '{first}' .. '{last}'");
    }
    if bad > 0 {
        println!("  {bad} records failed to read (run `geloc shard verify`)");
    }
    Ok(())
}

fn report(path: &Path, record: Option<u64>, err: &ShardError) {
    match record {
        Some(id) => println!("BAD {} record {id}: {err}", path.display()),
        None => println!("BAD {}: {err}", path.display()),
    }
}

fn verify(path: &Path) -> anyhow::Result<ExitCode> {
    let opts = ReadOptions::default();
    let (problems, records) = match classify(path)? {
        Target::Shard(p) => match ShardReader::open_with(&p, opts) {
            Ok(r) => {
                let rep = r.verify_all();
                for (id, e) in &rep.bad {
                    report(&p, Some(*id), e);
                }
                (rep.bad.len(), rep.records)
            }
            Err(ShardError::Io { path, source }) => {
                anyhow::bail!("{}: {source}", path.display())
            }
            Err(e) => {
                report(&p, None, &e);
                (1, 0)
            }
        },
        Target::Manifest(m) => match verify_manifest(&m, opts) {
            Ok(problems) => {
                for pr in &problems {
                    report(&pr.path, pr.record, &pr.error);
                }
                let n = Manifest::load(&m).map(|x| x.record_count).unwrap_or(0);
                (problems.len(), n)
            }
            Err(ShardError::Io { path, source }) => {
                anyhow::bail!("{}: {source}", path.display())
            }
            Err(e) => {
                report(&m, None, &e);
                (1, 0)
            }
        },
    };
    if problems == 0 {
        println!("OK {}: {records} records verified", path.display());
        Ok(ExitCode::SUCCESS)
    } else {
        println!("FAILED {}: {problems} problems", path.display());
        Ok(ExitCode::from(EXIT_CHECK_FAILED))
    }
}
