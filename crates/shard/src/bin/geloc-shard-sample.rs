//! Development tool: writes a deterministic demo shard set (see `geloc_shard::sample`). Used by
//! the crash-safety test (which kills it mid-shard), the Python reader test and benchmarks.
//!
//! Usage: `geloc-shard-sample DIR [--records N] [--rgb-bytes B] [--target-bytes T]
//! [--delay-ms D] [--prefix P] [--no-fsync] [--expect-json PATH]`
//!
//! `--expect-json` also writes every record as JSON (key; per field the shape, the raw bytes
//! in hex and the decoded values) straight from memory, for the independent Python reader.

use std::process::ExitCode;

use geloc_shard::sample::{demo_record, demo_schema};
use geloc_shard::{DType, Element, OwnedRecord, Schema, SetOptions, ShardSetWriter};
use serde_json::{json, Value};

fn values(dtype: DType, raw: &[u8]) -> Value {
    fn nums<T: Element + Into<Value>>(raw: &[u8]) -> Value {
        Value::Array(T::from_le(raw).into_iter().map(Into::into).collect())
    }
    match dtype {
        DType::U8 => nums::<u8>(raw),
        DType::I8 => nums::<i8>(raw),
        DType::U16 => nums::<u16>(raw),
        DType::I16 => nums::<i16>(raw),
        DType::U32 => nums::<u32>(raw),
        DType::I32 => nums::<i32>(raw),
        DType::U64 => nums::<u64>(raw),
        DType::I64 => nums::<i64>(raw),
        DType::F16 => Value::Array(
            half::f16::from_le(raw).into_iter().map(|v| json!(f64::from(v.to_f32()))).collect(),
        ),
        DType::F32 => {
            Value::Array(f32::from_le(raw).into_iter().map(|v| json!(f64::from(v))).collect())
        }
        DType::F64 => nums::<f64>(raw),
        DType::Utf8 => Value::String(String::from_utf8_lossy(raw).into_owned()),
        DType::Bytes => Value::Null,
    }
}

fn record_json(schema: &Schema, rec: &OwnedRecord) -> Value {
    let fields: serde_json::Map<String, Value> = schema
        .fields
        .iter()
        .zip(&rec.fields)
        .map(|(spec, v)| {
            let hex: String = v.raw.iter().map(|b| format!("{b:02x}")).collect();
            let entry = json!({"shape": v.shape, "hex": hex, "values": values(spec.dtype, &v.raw)});
            (spec.name.clone(), entry)
        })
        .collect();
    json!({"key": rec.key, "fields": fields})
}

fn run(args: &[String]) -> Result<(), Box<dyn std::error::Error>> {
    let mut it = args.iter();
    let dir = it.next().ok_or("usage: geloc-shard-sample DIR [options]")?;
    let (mut records, mut rgb, mut delay_ms) = (40u64, 200usize, 0u64);
    let mut expect: Option<String> = None;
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
            "--expect-json" => expect = Some(val()?.clone()),
            other => return Err(format!("unknown option {other}").into()),
        }
    }
    let schema = demo_schema();
    let mut w = ShardSetWriter::create(dir, &schema, opts)?;
    let mut all = Vec::new();
    for i in 0..records {
        let rec = demo_record(&schema, i, rgb)?;
        w.push(&rec)?;
        if expect.is_some() {
            all.push(record_json(&schema, &rec));
        }
        if delay_ms > 0 {
            std::thread::sleep(std::time::Duration::from_millis(delay_ms));
        }
    }
    let m = w.finish()?;
    if let Some(path) = expect {
        std::fs::write(path, serde_json::to_vec(&json!({"records": all}))?)?;
    }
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
