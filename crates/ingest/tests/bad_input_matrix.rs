#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The bad-input matrix of docs/ROBUSTNESS.md: every file-level reader on the same list of
//! malformed inputs (empty file, truncations, wrong magic, bit flips, a directory where the
//! file should be, a missing file) plus reader-specific ones (huge declared lengths, wrong
//! sizes, NaN / infinity), each with the outcome it must have: `Ok`, or an error of a given
//! kind whose message names the file. A panic fails the test. Valid inputs are read from a
//! path with spaces and non-ASCII characters.
//!
//! Unreadable files: the tests run as root, for whom `chmod 000` does not stop a read, so a
//! directory stands in for an unreadable file (`open` succeeds, `read` fails with EISDIR).
//!
//! `GELOC_PRINT_MATRIX=1 cargo test -p geloc-ingest --test bad_input_matrix -- --nocapture`
//! prints every row (reader, case, outcome, message) as markdown.

use std::io::Write;
use std::path::{Path, PathBuf};

use geloc_ingest::formats::{
    cam_txt, colmap, exr, float3, hdf5, image_size, jgz, npy, npz, pfm, pincam, png16, re10k,
    tfrecord, traj, waymo_proto,
};
use geloc_ingest::store::rgb::{decode_rgb8, encode_jpeg, RgbEncoding};
use geloc_ingest::store::Rgb8;
use geloc_ingest::{ErrorKind, FormatError, Limits};

fn manifest() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn fx(name: &str) -> Vec<u8> {
    std::fs::read(manifest().join("tests/fixtures").join(name)).unwrap()
}

fn real(rel: &str) -> Vec<u8> {
    std::fs::read(manifest().join("../../../shared/data/real").join(rel)).unwrap()
}

fn limits() -> Limits {
    Limits {
        max_file_bytes: 16 << 20,
        max_array_bytes: 16 << 20,
        max_dim: 1 << 16,
        max_items: 1 << 20,
        max_record_bytes: 8 << 20,
    }
}

/// The outcome class of one read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Want {
    /// Accepted (what was read is printed in the matrix).
    Ok,
    /// Refused with this error kind (`Io`, `Truncated`, `BadMagic`, `TooLarge`, `Line`,
    /// `Crc`, `Unsupported`, `Invalid`, `Decode`; `Shard:<variant>` for the shard reader).
    Err(&'static str),
    /// Refused with an error of any kind (several positions, several detectors).
    Refused,
    /// Either (bit flips in payloads that carry no checksum): never a panic.
    Any,
}

type Outcome = Result<String, (String, String)>;

fn kind_name(k: &ErrorKind) -> &'static str {
    match k {
        ErrorKind::Io(_) => "Io",
        ErrorKind::Truncated { .. } => "Truncated",
        ErrorKind::BadMagic { .. } => "BadMagic",
        ErrorKind::TooLarge { .. } => "TooLarge",
        ErrorKind::Line { .. } => "Line",
        ErrorKind::Crc { .. } => "Crc",
        ErrorKind::Unsupported(_) => "Unsupported",
        ErrorKind::Invalid(_) => "Invalid",
        ErrorKind::Decode { .. } => "Decode",
    }
}

fn fe(e: FormatError) -> (String, String) {
    (kind_name(&e.kind).to_string(), e.to_string())
}

/// One reader: a valid file, how to read a path, and its expected outcomes.
struct Reader {
    name: &'static str,
    file: &'static str,
    valid: Vec<u8>,
    read: Box<dyn Fn(&Path) -> Outcome>,
    /// Outcomes of the generic cases, in the order of [`GENERIC`].
    generic: [Want; 7],
    /// Reader-specific cases: (case, bytes, outcome).
    special: Vec<(&'static str, Vec<u8>, Want)>,
}

/// The generic cases (see [`generic_bytes`]); the directory and missing-file cases follow.
const GENERIC: [&str; 7] = [
    "empty file",
    "truncated to 16 bytes",
    "truncated to half",
    "last byte cut",
    "wrong magic (first 4 bytes 'GELO')",
    "one bit flipped in the first 64 bytes (8 positions)",
    "one bit flipped past the first 64 bytes (8 positions)",
];

fn generic_bytes(i: usize, v: &[u8]) -> Vec<Vec<u8>> {
    match i {
        0 => vec![Vec::new()],
        1 => vec![v[..v.len().min(16)].to_vec()],
        2 => vec![v[..v.len() / 2].to_vec()],
        3 => vec![v[..v.len() - 1].to_vec()],
        4 => {
            let mut b = v.to_vec();
            for (x, y) in b.iter_mut().zip(b"GELO") {
                *x = *y;
            }
            vec![b]
        }
        _ => {
            let (lo, hi) = if i == 5 { (0, v.len().min(64)) } else { (64.min(v.len()), v.len()) };
            (0..8)
                .filter(|_| hi > lo)
                .map(|k| {
                    let mut b = v.to_vec();
                    let p = lo + (hi - lo) * (2 * k + 1) / 16;
                    b[p] ^= 1 << (k % 8);
                    b
                })
                .collect()
        }
    }
}

struct Matrix {
    dir: tempfile::TempDir,
    rows: Vec<String>,
    failures: Vec<String>,
}

impl Matrix {
    fn new() -> Self {
        Self { dir: tempfile::tempdir().unwrap(), rows: Vec::new(), failures: Vec::new() }
    }

    /// Runs every case of `r`; fails listing every case whose outcome differs.
    fn check(r: Reader) {
        let mut m = Matrix::new();
        m.reader(&r);
        assert!(m.failures.is_empty(), "{}:\n{}", r.name, m.failures.join("\n"));
    }

    /// Reads `bytes` written at a path with spaces and non-ASCII characters.
    fn run(&mut self, r: &Reader, case: &str, bytes: Option<&[u8]>, want: Want) {
        let d = self.dir.path().join(format!("scène {} 深度", r.name));
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join(r.file);
        let _ = std::fs::remove_file(&p);
        let _ = std::fs::remove_dir_all(&p);
        match bytes {
            Some(b) => std::fs::write(&p, b).unwrap(),
            None if case.starts_with("directory") => std::fs::create_dir_all(&p).unwrap(),
            None => {}
        }
        let got = (r.read)(&p);
        let shown = match &got {
            Ok(s) => format!("Ok ({s})"),
            Err((k, m)) => format!("Err {k}: {}", m.replace('|', "/")),
        };
        self.rows.push(format!("| {} | {case} | {shown} |", r.name));
        match (want, &got) {
            (Want::Ok, Ok(_)) | (Want::Any, _) => {}
            (Want::Err(k), Err((gk, _))) if k == gk => {}
            (Want::Refused, Err(_)) => {}
            _ => self.failures.push(format!("{case}: expected {want:?}, got {shown}")),
        }
        if let Err((_, m)) = &got {
            // The message names the file (for npz members: the archive path plus member).
            let base = p.display().to_string();
            if !m.contains(&base) {
                self.failures.push(format!("{case}: message does not name {base}: {m}"));
            }
        }
    }

    fn reader(&mut self, r: &Reader) {
        self.run(r, "valid file (path with spaces, non-ASCII)", Some(&r.valid), Want::Ok);
        for (i, case) in GENERIC.iter().enumerate() {
            for b in generic_bytes(i, &r.valid) {
                self.run(r, case, Some(&b), r.generic[i]);
            }
        }
        self.run(r, "directory in place of the file (unreadable)", None, Want::Err(io_kind(r)));
        let missing = if r.name == "shard" { "Shard:Io" } else { "Io" };
        self.run(r, "missing file", None, Want::Err(missing));
        for (case, b, want) in &r.special {
            self.run(r, case, Some(b), *want);
        }
    }
}

impl Drop for Matrix {
    fn drop(&mut self) {
        if std::env::var_os("GELOC_PRINT_MATRIX").is_some() {
            let mut out = std::io::stdout().lock();
            for row in &self.rows {
                writeln!(out, "{row}").unwrap();
            }
        }
    }
}

fn io_kind(r: &Reader) -> &'static str {
    match r.name {
        "shard" => "Shard:Io",
        // hdf5-reader reports the failed read as its own error: Decode, message "I/O error".
        "HDF5" => "Decode",
        _ => "Io",
    }
}

const E: fn(&'static str) -> Want = Want::Err;

fn pfm_reader() -> Reader {
    let valid = fx("grey_le.pfm");
    let header_end = {
        let mut n = 0;
        let mut pos = 0;
        while n < 3 {
            if valid[pos] == b'\n' {
                n += 1;
            }
            pos += 1;
        }
        pos
    };
    let header = std::str::from_utf8(&valid[..header_end]).unwrap().to_string();
    let dims: Vec<&str> = header.lines().nth(1).unwrap().split_whitespace().collect();
    let (w, h): (usize, usize) = (dims[0].parse().unwrap(), dims[1].parse().unwrap());
    let with_header = |hdr: String| {
        let mut b = hdr.into_bytes();
        b.extend_from_slice(&valid[header_end..]);
        b
    };
    let mut nan = valid.clone();
    nan[header_end..header_end + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    nan[header_end + 4..header_end + 8].copy_from_slice(&f32::INFINITY.to_le_bytes());
    Reader {
        name: "PFM",
        file: "depth.pfm",
        valid: valid.clone(),
        read: Box::new(|p| {
            pfm::read_pfm(p, &limits())
                .map(|i| {
                    let bad = i.data.iter().filter(|v| !v.is_finite()).count();
                    format!("{}x{}x{}, {bad} non-finite", i.width, i.height, i.channels)
                })
                .map_err(fe)
        }),
        generic: [
            E("Truncated"),
            E("Truncated"),
            E("Truncated"),
            E("Truncated"),
            E("BadMagic"),
            Want::Any,
            Want::Ok,
        ],
        special: vec![
            (
                "declared 60000 x 60000 (huge)",
                with_header("Pf\n60000 60000\n-1\n".into()),
                E("TooLarge"),
            ),
            (
                "declared 1 x 1 more row (wrong size)",
                with_header(format!("Pf\n{w} {}\n-1\n", h + 1)),
                E("Truncated"),
            ),
            (
                "declared one row less (trailing bytes)",
                with_header(format!("Pf\n{w} {}\n-1\n", h - 1)),
                E("Invalid"),
            ),
            ("scale NaN", with_header(format!("Pf\n{w} {h}\nnan\n")), E("Invalid")),
            ("NaN and +inf samples (zeroed later by DepthMap)", nan, Want::Ok),
        ],
    }
}

fn float3_reader() -> Reader {
    let valid = fx("depth_2d.float3");
    let text_end = {
        // "float\n2\nW\nH\n"
        let mut n = 0;
        let mut pos = 0;
        while n < 4 {
            if valid[pos] == b'\n' {
                n += 1;
            }
            pos += 1;
        }
        pos
    };
    let hdr = std::str::from_utf8(&valid[..text_end]).unwrap().to_string();
    let l: Vec<&str> = hdr.lines().collect();
    let body = |h: String| {
        let mut b = h.into_bytes();
        b.extend_from_slice(&valid[text_end..]);
        b
    };
    let mut nan = valid.clone();
    nan[text_end..text_end + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    Reader {
        name: "float3",
        file: "depth.float3",
        valid: valid.clone(),
        read: Box::new(|p| {
            float3::read_float3(p, &limits())
                .map(|f| {
                    let bad = f.data.iter().filter(|v| !v.is_finite()).count();
                    format!("shape {:?}, {bad} non-finite", f.shape)
                })
                .map_err(fe)
        }),
        generic: [
            E("BadMagic"),
            E("Truncated"),
            E("Truncated"),
            E("Truncated"),
            E("BadMagic"),
            Want::Any,
            Want::Ok,
        ],
        special: vec![
            ("declared 4 dimensions", body("float\n4\n1\n1\n".into()), E("Unsupported")),
            (
                "declared 1e9 x 1e9 (huge)",
                body("float\n2\n1000000000\n1000000000\n".into()),
                E("TooLarge"),
            ),
            (
                "declared one more row (wrong size)",
                body(format!("float\n2\n{}\n{}\n", l[2], l[3].parse::<u64>().unwrap() + 1)),
                E("Truncated"),
            ),
            ("NaN sample (zeroed later by DepthMap)", nan, Want::Ok),
        ],
    }
}

fn npy_reader() -> Reader {
    let valid = fx("f4.npy");
    let hdr_len = u16::from_le_bytes([valid[8], valid[9]]) as usize;
    let hdr = std::str::from_utf8(&valid[10..10 + hdr_len]).unwrap().to_string();
    let with_shape = |shape: &str| {
        let start = hdr.find("'shape': (").unwrap() + "'shape': (".len();
        let end = start + hdr[start..].find(')').unwrap();
        let mut h = format!("{}{}{}", &hdr[..start], shape, &hdr[end..]);
        let h2 = h.trim_end().to_string();
        h = h2;
        while (10 + h.len() + 1) % 64 != 0 {
            h.push(' ');
        }
        h.push('\n');
        let mut b = valid[..8].to_vec();
        b.extend_from_slice(&(h.len() as u16).to_le_bytes());
        b.extend_from_slice(h.as_bytes());
        b.extend_from_slice(&valid[10 + hdr_len..]);
        b
    };
    let mut huge_hdr = valid.clone();
    huge_hdr[8..10].copy_from_slice(&u16::MAX.to_le_bytes());
    let mut nan = valid.clone();
    let d = 10 + hdr_len;
    nan[d..d + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    Reader {
        name: "npy",
        file: "a.npy",
        valid: valid.clone(),
        read: Box::new(|p| {
            npy::read_npy(p, &limits())
                .map(|a| {
                    let bad = a.to_f64().map_or(0, |v| v.iter().filter(|x| !x.is_finite()).count());
                    format!("shape {:?}, {bad} non-finite", a.shape)
                })
                .map_err(fe)
        }),
        // f4.npy's header is 128 bytes: flips past byte 64 land in the header dict or the
        // data.
        generic: [
            E("BadMagic"),
            E("Truncated"),
            E("Truncated"),
            E("Truncated"),
            E("BadMagic"),
            Want::Any,
            Want::Any,
        ],
        special: vec![
            ("shape (2**40,) (huge)", with_shape("1099511627776,"), E("TooLarge")),
            (
                "shape (2**31, 2**31, 2**31) (overflowing product)",
                with_shape("2147483648, 2147483648, 2147483648"),
                E("TooLarge"),
            ),
            ("header length 65535 (past the end)", huge_hdr, E("Truncated")),
            ("NaN element (zeroed later by DepthMap)", nan, Want::Ok),
        ],
    }
}

fn png16_reader() -> Reader {
    let img = png16::Gray16 { width: 40, height: 30, data: (0..1200).map(|v| v * 50).collect() };
    let mut valid = Vec::new();
    png16::encode_png16(&mut valid, &img).unwrap();
    // IHDR at bytes 8..33: length, "IHDR", width, height, ..., CRC over type + data.
    let ihdr = |w: u32, h: u32| {
        let mut b = valid.clone();
        b[16..20].copy_from_slice(&w.to_be_bytes());
        b[20..24].copy_from_slice(&h.to_be_bytes());
        let mut crc = flate2::Crc::new();
        crc.update(&b[12..29]);
        b[29..33].copy_from_slice(&crc.sum().to_be_bytes());
        b
    };
    Reader {
        name: "PNG16",
        file: "depth.png",
        valid: valid.clone(),
        read: Box::new(|p| {
            png16::read_png16(p, &limits()).map(|g| format!("{}x{}", g.width, g.height)).map_err(fe)
        }),
        // Cutting the last byte only cuts the IEND chunk's CRC: the image data is complete.
        generic: [
            E("BadMagic"),
            E("Decode"),
            E("Decode"),
            Want::Ok,
            E("BadMagic"),
            Want::Refused,
            E("Decode"),
        ],
        special: vec![
            ("IHDR 2^31-1 x 2^31-1 (huge, CRC fixed)", ihdr(0x7fff_ffff, 0x7fff_ffff), E("Decode")),
            ("IHDR 41 x 30 (wrong size, CRC fixed)", ihdr(41, 30), E("Decode")),
        ],
    }
}

fn jpeg_reader() -> Reader {
    let data: Vec<u8> = (0..64 * 48 * 3).map(|i| (i * 7 % 251) as u8).collect();
    let valid = encode_jpeg(&Rgb8 { width: 64, height: 48, data }, 90).unwrap();
    // SOF0 height/width: patch them to a huge size.
    let sof = valid.windows(2).position(|w| w == [0xff, 0xc0]).unwrap();
    let mut huge = valid.clone();
    huge[sof + 5..sof + 7].copy_from_slice(&0xffffu16.to_be_bytes());
    huge[sof + 7..sof + 9].copy_from_slice(&0xffffu16.to_be_bytes());
    Reader {
        name: "JPEG",
        file: "rgb.jpg",
        valid: valid.clone(),
        read: Box::new(|p| {
            // What ingest and the shard builder do: bounded read, header size, bounded decode.
            let l = limits();
            let b =
                geloc_ingest::limits::read_file(p, geloc_ingest::Format::Image, &l).map_err(fe)?;
            let err = |k: &str, m: String| (k.to_string(), format!("{}: image: {m}", p.display()));
            let (_, w, h) =
                image_size::image_dimensions(&b).map_err(|e| err(kind_name(&e), e.to_string()))?;
            let img = decode_rgb8(&b, RgbEncoding::Jpeg, 1 << 20).map_err(|m| err("Decode", m))?;
            Ok(format!("{w}x{h}, decoded {} bytes", img.data.len()))
        }),
        // A JPEG cut in the entropy-coded data decodes (the decoder pads the missing
        // blocks): the adapters' completeness check (EOI marker) is what refuses it, see
        // `adapter_skips_corrupt_scene_and_strict_stops`.
        generic: [
            E("BadMagic"),
            E("Truncated"),
            Want::Ok,
            Want::Ok,
            E("BadMagic"),
            Want::Any,
            Want::Any,
        ],
        special: vec![("SOF 65535 x 65535 (huge)", huge, E("Decode"))],
    }
}

fn exr_reader() -> Reader {
    let valid = exr::encode_exr_depth(40, 30, &vec![1.5; 1200], true).unwrap();
    let key = b"dataWindow\0box2i\0";
    let at = valid.windows(key.len()).position(|w| w == key).unwrap() + key.len() + 4;
    let mut huge = valid.clone();
    huge[at + 8..at + 12].copy_from_slice(&(1i32 << 30).to_le_bytes());
    let nan = exr::encode_exr_depth(40, 30, &[f32::NAN, f32::INFINITY].repeat(600), false).unwrap();
    Reader {
        name: "EXR",
        file: "depth.exr",
        valid,
        read: Box::new(|p| {
            exr::read_exr_depth(p, &limits())
                .map(|d| {
                    let bad = d.data.iter().filter(|v| !v.is_finite()).count();
                    format!("{}x{} '{}', {bad} non-finite", d.width, d.height, d.channel)
                })
                .map_err(fe)
        }),
        generic: [
            E("BadMagic"),
            E("Decode"),
            E("Decode"),
            E("Decode"),
            E("BadMagic"),
            Want::Any,
            Want::Any,
        ],
        special: vec![
            ("dataWindow x max 2^30 (huge)", huge, E("Decode")),
            ("NaN and +inf samples (zeroed later by DepthMap)", nan, Want::Ok),
        ],
    }
}

fn hdf5_reader() -> Reader {
    let valid = fx("depth_contiguous.h5");
    Reader {
        name: "HDF5",
        file: "depth.h5",
        valid,
        read: Box::new(|p| {
            hdf5::read_megadepth_depth(p, &limits())
                .map(|a| format!("{}x{}", a.width, a.height))
                .map_err(fe)
        }),
        generic: [
            E("Decode"),
            E("Decode"),
            E("Decode"),
            Want::Any,
            E("Decode"),
            Want::Any,
            Want::Any,
        ],
        special: vec![("gzip-chunked dataset (valid)", fx("depth_chunked_gzip.h5"), Want::Ok)],
    }
}

fn npz_reader() -> Reader {
    let valid = fx("deflate.npz");
    // The central directory's uncompressed size of the first member -> 0xfffffff0.
    let cd = valid.windows(4).position(|w| w == b"PK\x01\x02").unwrap();
    let mut huge = valid.clone();
    huge[cd + 24..cd + 28].copy_from_slice(&0xffff_fff0u32.to_le_bytes());
    Reader {
        name: "npz",
        file: "pairs.npz",
        valid,
        read: Box::new(|p| {
            npz::read_npz(p, &limits()).map(|v| format!("{} arrays", v.len())).map_err(fe)
        }),
        generic: [
            E("BadMagic"),
            E("Decode"),
            E("Decode"),
            E("Decode"),
            E("BadMagic"),
            Want::Any,
            Want::Any,
        ],
        special: vec![
            ("member declares 4 GiB uncompressed (huge)", huge, E("TooLarge")),
            ("stored (uncompressed) members (valid)", fx("stored.npz"), Want::Ok),
        ],
    }
}

fn jgz_reader() -> Reader {
    let valid = fx("frame_annotations.jgz");
    let gz = |json: &[u8]| {
        let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
        e.write_all(json).unwrap();
        e.finish().unwrap()
    };
    let mut bomb = b"[".to_vec();
    bomb.extend(std::iter::repeat_n(b' ', 40 << 20));
    bomb.push(b']');
    Reader {
        name: "jgz",
        file: "frame_annotations.jgz",
        valid,
        read: Box::new(|p| {
            jgz::read_frame_annotations(p, &limits())
                .map(|v| format!("{} frames", v.len()))
                .map_err(fe)
        }),
        generic: [
            E("BadMagic"),
            E("Decode"),
            E("Decode"),
            E("Decode"),
            E("BadMagic"),
            Want::Any,
            E("Decode"),
        ],
        special: vec![
            ("gzip bomb: 40 MiB of JSON (over the 16 MiB limit)", gz(&bomb), E("TooLarge")),
            ("valid gzip, JSON of the wrong shape", gz(br#"{"frames": 3}"#), E("Decode")),
            ("valid gzip, NaN literal in JSON", gz(br#"[{"frame_number": NaN}]"#), E("Decode")),
        ],
    }
}

/// A COLMAP model directory whose `file` is under test, the other two files valid.
fn colmap_reader(text: bool) -> Reader {
    let (dir, enc, file, ext) = if text {
        ("colmap/maupertuis/reconstruction", colmap::Encoding::Text, "cameras.txt", "txt")
    } else {
        ("colmap/test_colmap_bin/dense/0/sparse", colmap::Encoding::Binary, "cameras.bin", "bin")
    };
    let valid = real(&format!("{dir}/{file}"));
    let read = move |p: &Path| -> Outcome {
        let d = p.parent().unwrap();
        for other in ["images", "points3D"] {
            let name = format!("{other}.{ext}");
            std::fs::write(d.join(&name), real(&format!("{dir}/{name}"))).unwrap();
        }
        colmap::read_model_as(d, enc, &limits())
            .map(|m| {
                format!(
                    "{} cameras, {} images, {} points",
                    m.cameras.len(),
                    m.images.len(),
                    m.points3d.len()
                )
            })
            .map_err(fe)
    };
    if text {
        let t = String::from_utf8(valid.clone()).unwrap();
        Reader {
            name: "COLMAP text",
            file: "cameras.txt",
            valid,
            read: Box::new(read),
            // A cut cameras.txt still parses (text has no count); the images then refer to
            // a camera that is not defined, which refuses the model.
            generic: [
                E("Invalid"),
                E("Invalid"),
                E("Invalid"),
                Want::Ok,
                E("Line"),
                Want::Any,
                Want::Any,
            ],
            special: vec![
                ("focal NaN", t.replace("1847.53", "nan").into_bytes(), E("Line")),
                ("focal inf", t.replace("1847.53", "inf").into_bytes(), E("Line")),
                ("width -1919", t.replace(" 1919 ", " -1919 ").into_bytes(), E("Line")),
                (
                    "width 2^40 (huge)",
                    t.replace(" 1919 ", " 1099511627776 ").into_bytes(),
                    E("Line"),
                ),
                ("unknown model", t.replace("SIMPLE_PINHOLE", "FISHEYE_X").into_bytes(), E("Line")),
            ],
        }
    } else {
        let mut huge = valid.clone();
        huge[..8].copy_from_slice(&(1u64 << 40).to_le_bytes());
        Reader {
            name: "COLMAP binary",
            file: "cameras.bin",
            valid,
            read: Box::new(read),
            generic: [Want::Any, Want::Any, Want::Any, Want::Any, Want::Any, Want::Any, Want::Any],
            special: vec![("num_cameras 2^40 (huge)", huge, E("TooLarge"))],
        }
    }
}

fn text_reader(
    name: &'static str,
    file: &'static str,
    valid: &str,
    read: Box<dyn Fn(&Path) -> Outcome>,
    generic: [Want; 7],
    special: Vec<(&'static str, String, Want)>,
) -> Reader {
    Reader {
        name,
        file,
        valid: valid.as_bytes().to_vec(),
        read,
        generic,
        special: special.into_iter().map(|(c, t, w)| (c, t.into_bytes(), w)).collect(),
    }
}

const CAM: &str = "extrinsic\n1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n\nintrinsic\n500 0 320\n0 500 240\n0 0 1\n\n0.5 0.01 192 2.4\n";
const PINCAM: &str = "256 192 211.5 211.6 127.25 95.75\n";
const TRAJ: &str = "1.0 0.1 0.2 0.3 1 2 3\n2.0 0 0 0 4 5 6\n3.0 0.01 0.02 0.03 7 8 9\n";

fn bad_input_readers_of_pose_text() -> Vec<Reader> {
    let a = Want::Any;
    let re = String::from_utf8(real("realestate10k/0bf152ef84195293.txt")).unwrap();
    let re_line2 = re.lines().nth(1).unwrap().to_string();
    let mut re_nan = re.clone();
    let toks: Vec<&str> = re_line2.split_whitespace().collect();
    re_nan = re_nan.replacen(&re_line2, &re_line2.replacen(toks[1], "nan", 1), 1);
    vec![
        text_reader(
            "pincam",
            "frame.pincam",
            PINCAM,
            Box::new(|p| {
                pincam::read_pincam(p, &limits())
                    .map(|c| format!("{}x{} fx {}", c.width, c.height, c.fx))
                    .map_err(fe)
            }),
            [E("Invalid"), a, a, Want::Ok, E("Line"), a, a],
            vec![
                ("fx NaN", PINCAM.replace("211.5", "nan"), E("Line")),
                ("fx inf", PINCAM.replace("211.5", "inf"), E("Line")),
                ("width 2^40 (huge)", PINCAM.replace("256", "1099511627776"), E("TooLarge")),
                ("five values (wrong size)", "256 192 211.5 211.6 127.25\n".into(), E("Line")),
            ],
        ),
        text_reader(
            "traj",
            "lowres_wide.traj",
            TRAJ,
            Box::new(|p| {
                traj::read_traj(p, &limits()).map(|t| format!("{} poses", t.len())).map_err(fe)
            }),
            [Want::Ok, a, a, Want::Ok, E("Line"), a, a],
            vec![
                ("translation NaN", TRAJ.replace("4 5 6", "nan 5 6"), E("Line")),
                ("timestamp inf", TRAJ.replace("2.0", "inf"), E("Line")),
                ("six values (wrong size)", TRAJ.replace(" 7 8 9", " 7 8"), E("Line")),
            ],
        ),
        text_reader(
            "RealEstate10K",
            "0bf152ef84195293.txt",
            &re,
            Box::new(|p| {
                re10k::read_re10k(p, &limits())
                    .map(|c| format!("{} frames", c.frames.len()))
                    .map_err(fe)
            }),
            [a, a, a, Want::Ok, a, a, a],
            vec![
                ("fx NaN", re_nan, E("Line")),
                (
                    "frame line with 18 values (wrong size)",
                    re.replacen(&re_line2, &toks[..18].join(" "), 1),
                    E("Line"),
                ),
            ],
        ),
        text_reader(
            "MVSNet cam.txt",
            "00000000_cam.txt",
            CAM,
            Box::new(|p| {
                cam_txt::read_cam_txt(p, &limits())
                    .map(|c| format!("fx {}", c.intrinsic[0][0]))
                    .map_err(fe)
            }),
            [E("Invalid"), a, a, Want::Ok, a, a, a],
            vec![
                ("fx NaN", CAM.replace("500 0 320", "nan 0 320"), E("Line")),
                ("extrinsic entry inf", CAM.replace("0 1 0 0", "0 inf 0 0"), E("Line")),
                (
                    "intrinsic row of 2 values (wrong size)",
                    CAM.replace("0 500 240", "0 500"),
                    E("Line"),
                ),
            ],
        ),
    ]
}

fn tfrecord_bytes(payloads: &[&[u8]]) -> Vec<u8> {
    let mut b = Vec::new();
    for p in payloads {
        tfrecord::write_record(&mut b, p).unwrap();
    }
    b
}

fn tfrecord_reader() -> Reader {
    let valid = tfrecord_bytes(&[b"first record", &[7u8; 300], b"third"]);
    let mut huge = Vec::new();
    let len = (1u64 << 40).to_le_bytes();
    huge.extend_from_slice(&len);
    huge.extend_from_slice(&tfrecord::masked_crc32c(&len).to_le_bytes());
    huge.extend_from_slice(&[0u8; 64]);
    let mut short_len = valid.clone();
    let l = 5u64.to_le_bytes();
    short_len[..8].copy_from_slice(&l);
    short_len[8..12].copy_from_slice(&tfrecord::masked_crc32c(&l).to_le_bytes());
    Reader {
        name: "TFRecord",
        file: "segment.tfrecord",
        valid,
        read: Box::new(|p| {
            let r = tfrecord::TfRecordReader::open(p, &limits()).map_err(fe)?;
            let mut n = 0;
            for rec in r {
                rec.map_err(fe)?;
                n += 1;
            }
            Ok(format!("{n} records"))
        }),
        generic: [
            Want::Ok,
            E("Truncated"),
            E("Truncated"),
            E("Truncated"),
            E("Crc"),
            E("Crc"),
            E("Crc"),
        ],
        special: vec![
            ("length 2^40 with a valid length CRC (huge)", huge, E("TooLarge")),
            ("length 5 with a valid length CRC (wrong size)", short_len, E("Crc")),
        ],
    }
}

fn waymo_reader() -> Reader {
    let tf = real("waymo/pvps_data_one_frame.tfrecord");
    let frame = tfrecord::TfRecordReader::new(tf.as_slice(), Path::new("w"), &limits())
        .next()
        .unwrap()
        .unwrap();
    // A protobuf field 1 (context, length-delimited) claiming 2^40 bytes.
    let mut huge_pb = vec![0x0a];
    let mut v = 1u64 << 40;
    while v >= 0x80 {
        huge_pb.push((v as u8) | 0x80);
        v >>= 7;
    }
    huge_pb.push(v as u8);
    huge_pb.extend_from_slice(&[0u8; 32]);
    let mut flipped = frame.clone();
    flipped[0] ^= 0x07; // field 1 wire type 2 -> 5
    Reader {
        name: "Waymo Frame",
        file: "segment.tfrecord",
        valid: tf,
        read: Box::new(|p| {
            waymo_proto::read_frames(p, &limits())
                .map(|f| format!("{} frames", f.len()))
                .map_err(fe)
        }),
        generic: [
            Want::Ok,
            E("Truncated"),
            E("Truncated"),
            E("Truncated"),
            E("Crc"),
            E("Crc"),
            E("Crc"),
        ],
        special: vec![
            (
                "protobuf field claiming 2^40 bytes (valid CRCs)",
                tfrecord_bytes(&[&huge_pb]),
                E("Invalid"),
            ),
            ("protobuf wire type flipped (valid CRCs)", tfrecord_bytes(&[&flipped]), E("Invalid")),
            (
                "valid record, then garbage payload",
                tfrecord_bytes(&[&frame, b"\xff\xff\xff"]),
                E("Invalid"),
            ),
        ],
    }
}

fn shard_reader() -> Reader {
    let golden = manifest().join("../shard/tests/golden/v1.gshd");
    let valid = std::fs::read(golden).unwrap();
    let shard_err = |e: geloc_shard::ShardError| {
        let dbg = format!("{e:?}");
        let variant: String = dbg.chars().take_while(|c| c.is_alphanumeric()).collect();
        (format!("Shard:{variant}"), e.to_string())
    };
    let mut huge_count = valid.clone();
    let n = huge_count.len();
    huge_count[n - 64..n - 56].copy_from_slice(&(1u64 << 40).to_le_bytes());
    Reader {
        name: "shard",
        file: "views-00000.gshd",
        valid,
        read: Box::new(move |p| {
            let r = geloc_shard::ShardReader::open(p).map_err(shard_err)?;
            let v = r.verify_all();
            if !v.bad.is_empty() {
                return Err(("Shard:Checksum".into(), format!("{}: {:?}", p.display(), v.bad)));
            }
            Ok(format!("{} records verified", r.len()))
        }),
        generic: [
            E("Shard:Truncated"),
            E("Shard:Truncated"),
            E("Shard:Truncated"),
            E("Shard:Truncated"),
            Want::Any,
            Want::Any,
            Want::Any,
        ],
        special: vec![("footer record count 2^40 (huge)", huge_count, Want::Any)],
    }
}

#[test]
fn pfm() {
    Matrix::check(pfm_reader());
}

#[test]
fn float3() {
    Matrix::check(float3_reader());
}

#[test]
fn npy() {
    Matrix::check(npy_reader());
}

#[test]
fn npz() {
    Matrix::check(npz_reader());
}

#[test]
fn png16() {
    Matrix::check(png16_reader());
}

#[test]
fn jpeg() {
    Matrix::check(jpeg_reader());
}

#[test]
fn exr() {
    Matrix::check(exr_reader());
}

#[test]
fn hdf5() {
    Matrix::check(hdf5_reader());
}

#[test]
fn jgz() {
    Matrix::check(jgz_reader());
}

#[test]
fn colmap_text() {
    Matrix::check(colmap_reader(true));
}

#[test]
fn colmap_binary() {
    Matrix::check(colmap_reader(false));
}

#[test]
fn pose_text_formats() {
    for r in bad_input_readers_of_pose_text() {
        Matrix::check(r);
    }
}

#[test]
fn tfrecord() {
    Matrix::check(tfrecord_reader());
}

#[test]
fn waymo_frame() {
    Matrix::check(waymo_reader());
}

#[test]
fn shard() {
    Matrix::check(shard_reader());
}

/// Adapter level: a corrupt file in one scene skips that scene (or frame), counted in the
/// ingest log with the file named; the other scenes are ingested. Under `--strict` the run
/// stops at the first skip with an error naming the file, and commits nothing.
#[test]
fn adapter_skips_corrupt_scene_and_strict_stops() {
    use geloc_ingest::ingest_log::SkipKind;
    use geloc_ingest::run::{ingest, IngestError, IngestOptions};

    let d = tempfile::tempdir().unwrap();
    let root = d.path().join("raw megadepth é");
    let spec = geloc_layouts::LayoutSpec {
        scenes: 4,
        frames: 4,
        width: Some(96),
        height: Some(72),
        seed: 5,
    };
    geloc_layouts::get("megadepth").unwrap().write(&spec, &root).unwrap();
    let adapter = geloc_ingest::Registry::builtin().get("megadepth").unwrap();
    let scenes: Vec<String> = adapter
        .list_scenes(&root, &Limits::default())
        .unwrap()
        .into_iter()
        .map(|s| s.name)
        .collect();
    assert_eq!(scenes.len(), 4);
    // Scene 1: its COLMAP model's cameras file cut in half (scene-level error).
    let sparse = root.join(&scenes[1]).join("sparse");
    let cams = ["cameras.bin", "cameras.txt"]
        .map(|f| sparse.join(f))
        .into_iter()
        .find(|p| p.is_file())
        .unwrap();
    let b = std::fs::read(&cams).unwrap();
    std::fs::write(&cams, &b[..b.len() / 2]).unwrap();
    // Scene 2: one depth map replaced by garbage (frame-level error).
    let depths = root.join(&scenes[2]).join("depths");
    let mut h5: Vec<PathBuf> =
        std::fs::read_dir(&depths).unwrap().map(|e| e.unwrap().path()).collect();
    h5.sort();
    std::fs::write(&h5[0], b"not an HDF5 file").unwrap();

    let mut o = IngestOptions::new(&root, d.path().join("store"));
    o.threads = 1;
    o.fsync = false;
    let rep = ingest(adapter, &o).unwrap();
    let log = &rep.log;
    let skip_of = |scene: &str| log.skips.iter().find(|s| s.scene == scene).unwrap();
    let s1 = skip_of(&scenes[1]);
    assert_eq!(s1.kind, SkipKind::Scene, "{s1:?}");
    assert!(s1.file.contains("cameras") || s1.detail.contains("cameras"), "{s1:?}");
    let s2 = skip_of(&scenes[2]);
    assert_eq!(s2.kind, SkipKind::Frame, "{s2:?}");
    let h5_name = h5[0].file_name().unwrap().to_string_lossy().into_owned();
    assert!(s2.file.contains(&h5_name) || s2.detail.contains(&h5_name), "{s2:?}");
    let counts = &log.datasets["megadepth"];
    assert_eq!(counts.scenes_skipped, 1, "{counts:?}");
    assert_eq!(counts.skipped_frames, 1, "{counts:?}");
    assert_eq!(counts.scenes_written, 3, "{counts:?}");
    for (i, s) in scenes.iter().enumerate() {
        let key = log.scenes.keys().find(|k| k.ends_with(s.as_str())).unwrap();
        let c = &log.scenes[key];
        match i {
            1 => assert!(c.scene_skipped && c.views == 0, "{c:?}"),
            2 => assert_eq!((c.views, c.skipped_frames), (3, 1), "{c:?}"),
            _ => assert_eq!((c.views, c.skipped_frames), (4, 0), "{c:?}"),
        }
    }
    println!("skips: {:#?}", log.skips);
    // The log is also on disk, next to the store.
    let on_disk = std::fs::read_to_string(d.path().join("store/ingest_log.json")).unwrap();
    assert!(on_disk.contains(&h5_name), "ingest_log.json does not name {h5_name}");

    let mut strict = IngestOptions::new(&root, d.path().join("strict"));
    strict.strict = true;
    strict.threads = 1;
    strict.fsync = false;
    match ingest(adapter, &strict) {
        Err(e @ IngestError::Strict { .. }) => {
            let msg = e.to_string();
            println!("--strict: {msg}");
            assert!(msg.contains("cameras"), "the error names the file: {msg}");
        }
        other => panic!("--strict must stop at the corrupt scene: {other:?}"),
    }
    assert!(
        !d.path().join("strict").join(geloc_shard::MANIFEST_NAME).exists(),
        "nothing committed"
    );
}

/// Regression (cargo-fuzz `ply` target, timeout): an element without properties declaring
/// 10^19 records must not loop over them.
#[test]
fn ply_element_without_properties_and_huge_count_returns_at_once() {
    let b = b"ply\nformat ascii 1.0\nelement 1vertex 9999999999999999999\nelement vertex 1\n\
property float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n";
    let m = geloc_ingest::formats::ply::parse_ply(b, &limits()).unwrap();
    assert_eq!(m.vertices.len(), 1);
}
