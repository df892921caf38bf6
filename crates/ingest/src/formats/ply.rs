//! Stanford PLY triangle meshes (ScanNet++ `scans/mesh_aligned_0.05.ply`): `ascii 1.0`,
//! `binary_little_endian 1.0` and `binary_big_endian 1.0`.
//!
//! What is read: the `vertex` element's `x y z` (any numeric type, as f64) and, when all three
//! are present, `red green blue` (as u8; non-`uchar` types are clamped to 0..=255), and the
//! `face` element's list property `vertex_indices` (or `vertex_index`). Polygons with more than
//! three corners are fan-triangulated (`0 i i+1`). Every other element and property is parsed
//! and skipped, so files with extra data (normals, alpha, labels, `edge` elements) are read.
//!
//! Bounds: the header is at most [`MAX_HEADER_BYTES`]; before anything is allocated from a
//! declared element count, the count times the smallest possible record size must fit in the
//! bytes left (binary) or the tokens left (ASCII: at least two bytes per token), and the vertex
//! array must fit [`Limits::max_array_bytes`]; list lengths are checked against the bytes left
//! as they are read. A face index outside `0..vertex_count`, a face with fewer than three
//! corners, a non-finite coordinate or a non-integral index is an [`ErrorKind::Invalid`].

use std::path::Path;

use crate::error::{ErrorKind, Format, FormatError, WithPath};
use crate::formats::bytes::ByteReader;
use crate::limits::{read_file, Limits};

/// Largest accepted header, in bytes.
pub const MAX_HEADER_BYTES: usize = 64 * 1024;

/// A triangle mesh as stored (world coordinates of the file, no conversion).
#[derive(Debug, Clone, PartialEq)]
pub struct PlyMesh {
    /// Vertex positions.
    pub vertices: Vec<[f64; 3]>,
    /// Per-vertex colours, when the file has `red green blue`.
    pub colors: Option<Vec<[u8; 3]>>,
    /// Triangles (indices into `vertices`), polygons fan-triangulated, in file order.
    pub faces: Vec<[u32; 3]>,
}

/// PLY body encodings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Encoding {
    Ascii,
    BinaryLe,
    BinaryBe,
}

/// PLY scalar types.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn is_float(self) -> bool {
        matches!(self, Scalar::F32 | Scalar::F64)
    }
}

/// One property of an element.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Property {
    Scalar { ty: Scalar, name: String },
    List { count: Scalar, item: Scalar, name: String },
}

impl Property {
    fn name(&self) -> &str {
        match self {
            Property::Scalar { name, .. } | Property::List { name, .. } => name,
        }
    }
}

/// One element declaration.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Element {
    name: String,
    count: u64,
    props: Vec<Property>,
}

impl Element {
    /// Smallest possible record size in bytes (lists empty) and in ASCII tokens.
    fn min_record(&self) -> (u64, u64) {
        self.props.iter().fold((0, 0), |(b, t), p| match p {
            Property::Scalar { ty, .. } => (b + ty.size() as u64, t + 1),
            Property::List { count, .. } => (b + count.size() as u64, t + 1),
        })
    }
}

/// Reads and parses a PLY mesh file.
pub fn read_ply(path: &Path, limits: &Limits) -> Result<PlyMesh, FormatError> {
    let bytes = read_file(path, Format::Ply, limits)?;
    parse_ply(&bytes, limits).with_path(path, Format::Ply)
}

/// Parses PLY bytes.
pub fn parse_ply(bytes: &[u8], limits: &Limits) -> Result<PlyMesh, ErrorKind> {
    let (encoding, elements, body_start) = parse_header(bytes)?;
    let body = bytes.get(body_start..).unwrap_or(&[]);
    let mut src = match encoding {
        Encoding::Ascii => Source::Ascii(AsciiSource::new(body)?),
        Encoding::BinaryLe => Source::Binary(ByteReader::new(body), false),
        Encoding::BinaryBe => Source::Binary(ByteReader::new(body), true),
    };
    let mut mesh = PlyMesh { vertices: Vec::new(), colors: None, faces: Vec::new() };
    let mut vertex_count: Option<u64> = None;
    for el in &elements {
        src.ensure_records(&el.name, el.count, el.min_record())?;
        match el.name.as_str() {
            "vertex" if vertex_count.is_none() => {
                read_vertices(&mut src, el, limits, &mut mesh)?;
                vertex_count = Some(el.count);
            }
            "face" => {
                let nv = vertex_count.ok_or_else(|| {
                    ErrorKind::Invalid("face element before the vertex element".into())
                })?;
                read_faces(&mut src, el, nv, limits, &mut mesh)?;
            }
            // Records without properties occupy no bytes: nothing to skip (looping over a
            // declared count of 10^19 would hang; found by fuzz/fuzz_targets/ply.rs).
            _ if el.props.is_empty() => {}
            _ => {
                for _ in 0..el.count {
                    for p in &el.props {
                        skip_property(&mut src, p)?;
                    }
                }
            }
        }
    }
    if vertex_count.is_none() {
        return Err(ErrorKind::Invalid("no vertex element".into()));
    }
    Ok(mesh)
}

fn parse_header(bytes: &[u8]) -> Result<(Encoding, Vec<Element>, usize), ErrorKind> {
    if !bytes.starts_with(b"ply\n") && !bytes.starts_with(b"ply\r\n") {
        let found = String::from_utf8_lossy(&bytes[..bytes.len().min(4)]).into_owned();
        return Err(ErrorKind::BadMagic { expected: "ply", found });
    }
    let window = &bytes[..bytes.len().min(MAX_HEADER_BYTES)];
    let marker = b"end_header";
    let pos = window.windows(marker.len()).position(|w| w == marker).ok_or_else(|| {
        if bytes.len() > MAX_HEADER_BYTES {
            ErrorKind::TooLarge {
                what: "PLY header bytes",
                got: bytes.len() as u64,
                limit: MAX_HEADER_BYTES as u64,
            }
        } else {
            ErrorKind::Truncated {
                what: "PLY header (end_header)",
                offset: 0,
                needed: bytes.len() as u64 + 1,
                available: bytes.len() as u64,
            }
        }
    })?;
    // The body starts after the newline that ends the `end_header` line.
    let after = pos + marker.len();
    let rest = &bytes[after..];
    let body_start = if rest.starts_with(b"\r\n") {
        after + 2
    } else if rest.starts_with(b"\n") {
        after + 1
    } else {
        return Err(ErrorKind::Invalid("end_header is not followed by a newline".into()));
    };
    let text = std::str::from_utf8(&bytes[..pos])
        .map_err(|_| ErrorKind::Invalid("PLY header is not ASCII/UTF-8".into()))?;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let ln = i + 1;
        let toks: Vec<&str> = line.split_ascii_whitespace().collect();
        match toks.as_slice() {
            [] | ["comment", ..] | ["obj_info", ..] => {}
            ["format", f, ver] => {
                if *ver != "1.0" {
                    return Err(ErrorKind::line(ln, format!("unsupported PLY version {ver}")));
                }
                encoding = Some(match *f {
                    "ascii" => Encoding::Ascii,
                    "binary_little_endian" => Encoding::BinaryLe,
                    "binary_big_endian" => Encoding::BinaryBe,
                    other => return Err(ErrorKind::line(ln, format!("unknown format {other:?}"))),
                });
            }
            ["element", name, count] => {
                let count = count
                    .parse::<u64>()
                    .map_err(|_| ErrorKind::line(ln, format!("bad element count {count:?}")))?;
                elements.push(Element { name: (*name).into(), count, props: Vec::new() });
            }
            ["property", "list", c, it, name] => {
                let el = elements
                    .last_mut()
                    .ok_or_else(|| ErrorKind::line(ln, "property before any element"))?;
                let (Some(count), Some(item)) = (Scalar::parse(c), Scalar::parse(it)) else {
                    return Err(ErrorKind::line(ln, format!("unknown list types {c} {it}")));
                };
                if count.is_float() {
                    return Err(ErrorKind::line(ln, "list count type must be an integer"));
                }
                el.props.push(Property::List { count, item, name: (*name).into() });
            }
            ["property", ty, name] => {
                let el = elements
                    .last_mut()
                    .ok_or_else(|| ErrorKind::line(ln, "property before any element"))?;
                let ty = Scalar::parse(ty)
                    .ok_or_else(|| ErrorKind::line(ln, format!("unknown property type {ty}")))?;
                el.props.push(Property::Scalar { ty, name: (*name).into() });
            }
            _ => return Err(ErrorKind::line(ln, format!("unrecognised header line {line:?}"))),
        }
    }
    let encoding = encoding.ok_or_else(|| ErrorKind::Invalid("no format line".into()))?;
    Ok((encoding, elements, body_start))
}

/// Where values come from: a binary cursor (flag: big-endian) or ASCII tokens.
enum Source<'a> {
    Binary(ByteReader<'a>, bool),
    Ascii(AsciiSource<'a>),
}

/// Whitespace-separated tokens of an ASCII body.
struct AsciiSource<'a> {
    tokens: std::str::SplitAsciiWhitespace<'a>,
    body_len: u64,
    consumed: u64,
}

impl<'a> AsciiSource<'a> {
    fn new(body: &'a [u8]) -> Result<Self, ErrorKind> {
        let text = std::str::from_utf8(body)
            .map_err(|_| ErrorKind::Invalid("ASCII PLY body is not UTF-8".into()))?;
        Ok(Self { tokens: text.split_ascii_whitespace(), body_len: body.len() as u64, consumed: 0 })
    }

    fn next(&mut self, what: &'static str) -> Result<&'a str, ErrorKind> {
        let t = self.tokens.next().ok_or(ErrorKind::Truncated {
            what,
            offset: self.consumed,
            needed: 1,
            available: 0,
        })?;
        self.consumed += t.len() as u64 + 1;
        Ok(t)
    }
}

impl Source<'_> {
    /// Checks that `count` records of at least `min` (bytes, tokens) can still be present.
    fn ensure_records(&self, el: &str, count: u64, min: (u64, u64)) -> Result<(), ErrorKind> {
        let (need, have) = match self {
            Source::Binary(r, _) => (count.saturating_mul(min.0), r.remaining() as u64),
            Source::Ascii(a) => (
                count.saturating_mul(min.1).saturating_mul(2),
                a.body_len.saturating_sub(a.consumed) + 1,
            ),
        };
        if need > have {
            return Err(ErrorKind::Invalid(format!(
                "element {el:?} declares {count} records, which cannot fit in the {have} bytes left"
            )));
        }
        Ok(())
    }

    /// Reads one scalar as f64 (integers exactly).
    fn value(&mut self, ty: Scalar, what: &'static str) -> Result<f64, ErrorKind> {
        match self {
            Source::Ascii(a) => {
                let t = a.next(what)?;
                let v = if ty.is_float() {
                    t.parse::<f64>().ok()
                } else {
                    t.parse::<i64>().ok().map(|i| i as f64)
                };
                v.ok_or_else(|| ErrorKind::Invalid(format!("{what}: bad number {t:?}")))
            }
            Source::Binary(r, be) => {
                let b = r.take(ty.size(), what)?;
                let be = *be;
                let mut a8 = [0u8; 8];
                a8[..b.len()].copy_from_slice(b);
                if be {
                    a8[..b.len()].reverse();
                }
                Ok(match ty {
                    Scalar::I8 => f64::from(a8[0] as i8),
                    Scalar::U8 => f64::from(a8[0]),
                    Scalar::I16 => f64::from(i16::from_le_bytes([a8[0], a8[1]])),
                    Scalar::U16 => f64::from(u16::from_le_bytes([a8[0], a8[1]])),
                    Scalar::I32 => f64::from(i32::from_le_bytes([a8[0], a8[1], a8[2], a8[3]])),
                    Scalar::U32 => f64::from(u32::from_le_bytes([a8[0], a8[1], a8[2], a8[3]])),
                    Scalar::F32 => f64::from(f32::from_le_bytes([a8[0], a8[1], a8[2], a8[3]])),
                    Scalar::F64 => f64::from_le_bytes(a8),
                })
            }
        }
    }

    /// Reads a list length and checks the items can be present.
    fn list_len(&mut self, count: Scalar, item: Scalar) -> Result<u64, ErrorKind> {
        let n = self.value(count, "PLY list length")?;
        if !(0.0..=u32::MAX as f64).contains(&n) || n.fract() != 0.0 {
            return Err(ErrorKind::Invalid(format!("bad list length {n}")));
        }
        let n = n as u64;
        self.ensure_records("list", n, (item.size() as u64, 1))?;
        Ok(n)
    }
}

fn skip_property(src: &mut Source<'_>, p: &Property) -> Result<(), ErrorKind> {
    match p {
        Property::Scalar { ty, .. } => {
            src.value(*ty, "PLY property")?;
        }
        Property::List { count, item, .. } => {
            let n = src.list_len(*count, *item)?;
            for _ in 0..n {
                src.value(*item, "PLY list item")?;
            }
        }
    }
    Ok(())
}

fn read_vertices(
    src: &mut Source<'_>,
    el: &Element,
    limits: &Limits,
    mesh: &mut PlyMesh,
) -> Result<(), ErrorKind> {
    let idx = |n: &str| el.props.iter().position(|p| p.name() == n);
    let (Some(ix), Some(iy), Some(iz)) = (idx("x"), idx("y"), idx("z")) else {
        return Err(ErrorKind::Invalid("vertex element lacks x, y or z".into()));
    };
    let rgb = match (idx("red"), idx("green"), idx("blue")) {
        (Some(r), Some(g), Some(b)) => Some([r, g, b]),
        _ => None,
    };
    limits.check_items("PLY vertices", el.count)?;
    let n = limits.array_bytes(&[el.count], 24)? / 24;
    let mut verts = Vec::with_capacity(n as usize);
    let mut colors = rgb.map(|_| Vec::with_capacity(n as usize));
    let mut row = vec![0.0f64; el.props.len()];
    for k in 0..el.count {
        for (slot, p) in row.iter_mut().zip(&el.props) {
            match p {
                Property::Scalar { ty, .. } => *slot = src.value(*ty, "PLY vertex property")?,
                Property::List { .. } => skip_property(src, p)?,
            }
        }
        let v = [row[ix], row[iy], row[iz]];
        if v.iter().any(|c| !c.is_finite()) {
            return Err(ErrorKind::Invalid(format!("vertex {k} has a non-finite coordinate")));
        }
        verts.push(v);
        if let (Some(cs), Some(ch)) = (colors.as_mut(), rgb) {
            cs.push(ch.map(|i| row[i].clamp(0.0, 255.0) as u8));
        }
    }
    mesh.vertices = verts;
    mesh.colors = colors;
    Ok(())
}

fn read_faces(
    src: &mut Source<'_>,
    el: &Element,
    vertex_count: u64,
    limits: &Limits,
    mesh: &mut PlyMesh,
) -> Result<(), ErrorKind> {
    let li = el
        .props
        .iter()
        .position(|p| {
            matches!(p, Property::List { name, .. } if name == "vertex_indices" || name == "vertex_index")
        })
        .ok_or_else(|| ErrorKind::Invalid("face element lacks a vertex_indices list".into()))?;
    limits.check_items("PLY faces", el.count)?;
    // Bounded: ensure_records checked count * min record size against the bytes left.
    let mut faces = Vec::with_capacity(el.count as usize);
    let mut poly: Vec<u32> = Vec::new();
    for k in 0..el.count {
        for (pi, p) in el.props.iter().enumerate() {
            let Property::List { count, item, .. } = p else {
                skip_property(src, p)?;
                continue;
            };
            if pi != li {
                skip_property(src, p)?;
                continue;
            }
            let n = src.list_len(*count, *item)?;
            if n < 3 {
                return Err(ErrorKind::Invalid(format!("face {k} has {n} vertices (< 3)")));
            }
            poly.clear();
            for _ in 0..n {
                let v = src.value(*item, "PLY face index")?;
                if v.fract() != 0.0 || v < 0.0 || v >= vertex_count as f64 {
                    return Err(ErrorKind::Invalid(format!(
                        "face {k}: vertex index {v} out of range 0..{vertex_count}"
                    )));
                }
                poly.push(v as u32);
            }
            for i in 1..poly.len() - 1 {
                faces.push([poly[0], poly[i], poly[i + 1]]);
            }
            limits.check_items("PLY triangles", faces.len() as u64)?;
        }
    }
    mesh.faces = faces;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ascii_quad_is_fan_triangulated() {
        let s = "ply\nformat ascii 1.0\ncomment x\nelement vertex 4\nproperty float x\n\
                 property float y\nproperty float z\nelement face 1\n\
                 property list uchar int vertex_indices\nend_header\n\
                 0 0 1\n1 0 1\n1 1 1\n0 1 1\n4 0 1 2 3\n";
        let m = parse_ply(s.as_bytes(), &Limits::default()).unwrap();
        assert_eq!(m.vertices.len(), 4);
        assert_eq!(m.faces, vec![[0, 1, 2], [0, 2, 3]]);
        assert!(m.colors.is_none());
    }
}
