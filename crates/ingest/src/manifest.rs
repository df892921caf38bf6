//! Dataset manifests (`manifests/<name>.toml`): split rules, scene selection, preprocessing
//! parameters and view-store options, plus their hashes (docs/VIEW_STORE.md documents the
//! schema). Every key is recorded and hashed; geloc acts on these, and lists the others as
//! uninterpreted (adapter-level parameters such as pair rules):
//!
//! ```toml
//! name = "megadepth"                 # or `dataset = ...`; must equal `--dataset`
//! description = "MegaDepth v1"       # optional
//! metric = false                     # optional; must agree with the adapter
//! has_depth = true                   # optional; must agree with the adapter
//!
//! [split]
//! default = "train"                  # split of scenes no rule matches (default "train")
//! val_scene_prefixes = ["0015", "0022"]  # shorthand: <split>_scene_prefixes, <split>_scenes,
//! # val_hex_mod = { digits = 16, modulus = 10, remainder = 0 }   # <split>_hex_mod
//! [[split.rule]]                     # explicit rules, tried first in file order; a rule
//! name = "test"                      #   matches if any of its criteria matches
//! scenes = ["0001"]                  # exact ids; also prefixes = [...], hex_mod = {...}
//!
//! [selection]
//! splits = ["train", "val"]          # splits to ingest (default: all)
//! exclude_scenes = []                # scene ids never ingested
//!
//! [preprocessing]                    # free-form; recorded in store.json and every record
//! min_valid_depth = 1
//!
//! [store]                            # strict: unknown keys are errors
//! rgb = "source"                     # or "jpeg_from_png"
//! jpeg_quality = 95                  # with "jpeg_from_png"
//! shard_mb = 256
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::store::{xxh3_hex, ManifestInfo, RgbPolicy, StoreOptions};

/// Largest manifest file accepted, in bytes.
pub const MAX_MANIFEST_BYTES: u64 = 1 << 20;

/// Errors reading a manifest.
#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    /// The file could not be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// Manifest path.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// The TOML does not parse or does not fit the schema.
    #[error("{}: {detail}", path.display())]
    Invalid {
        /// Manifest path.
        path: PathBuf,
        /// What is wrong (names the key).
        detail: String,
    },
}

/// `scene_id` matches when the integer value of its last `digits` hex characters modulo
/// `modulus` equals `remainder` (BlendedMVS: `seq_low % 10 == 0`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HexMod {
    /// Number of trailing hex digits (1..=16).
    pub digits: u32,
    /// Modulus (> 0).
    pub modulus: u64,
    /// Required remainder.
    pub remainder: u64,
}

impl HexMod {
    fn matches(&self, scene: &str) -> bool {
        let d = self.digits as usize;
        if scene.len() < d || self.modulus == 0 {
            return false;
        }
        scene
            .get(scene.len() - d..)
            .and_then(|tail| u64::from_str_radix(tail, 16).ok())
            .is_some_and(|v| v % self.modulus == self.remainder)
    }
}

/// One split rule.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SplitRule {
    /// Split name assigned to matching scenes.
    pub name: String,
    /// Exact scene ids.
    #[serde(default)]
    pub scenes: Vec<String>,
    /// Scene id prefixes.
    #[serde(default)]
    pub prefixes: Vec<String>,
    /// Trailing-hex modulo rule.
    #[serde(default)]
    pub hex_mod: Option<HexMod>,
}

impl SplitRule {
    /// Whether `scene` matches any criterion of the rule.
    pub fn matches(&self, scene: &str) -> bool {
        self.scenes.iter().any(|s| s == scene)
            || self.prefixes.iter().any(|p| scene.starts_with(p.as_str()))
            || self.hex_mod.as_ref().is_some_and(|h| h.matches(scene))
    }
}

fn default_split() -> String {
    "train".to_owned()
}

/// `[split]`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Splits {
    /// Split of scenes no rule matches.
    #[serde(default = "default_split")]
    pub default: String,
    /// Rules, first match wins.
    #[serde(default, rename = "rule")]
    pub rules: Vec<SplitRule>,
}

impl Default for Splits {
    fn default() -> Self {
        Splits { default: default_split(), rules: Vec::new() }
    }
}

/// `[selection]`.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Selection {
    /// Splits to ingest (`None`: all).
    #[serde(default)]
    pub splits: Option<Vec<String>>,
    /// Scene ids never ingested.
    #[serde(default)]
    pub exclude_scenes: Vec<String>,
}

/// `rgb` values of `[store]`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RgbMode {
    /// Source bytes untouched.
    #[default]
    Source,
    /// PNG sources re-encoded as JPEG.
    JpegFromPng,
}

fn default_quality() -> u8 {
    95
}
fn default_shard_mb() -> u64 {
    256
}

/// `[store]`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoreSection {
    /// Image policy.
    #[serde(default)]
    pub rgb: RgbMode,
    /// JPEG quality for `jpeg_from_png` (1..=100).
    #[serde(default = "default_quality")]
    pub jpeg_quality: u8,
    /// Target shard size in MiB (>= 1).
    #[serde(default = "default_shard_mb")]
    pub shard_mb: u64,
}

impl Default for StoreSection {
    fn default() -> Self {
        StoreSection { rgb: RgbMode::Source, jpeg_quality: 95, shard_mb: 256 }
    }
}

/// A parsed manifest. Every key is recorded (in [`DatasetManifest::raw`], hashed); the keys
/// geloc acts on are parsed into the typed fields, the others are listed in
/// [`DatasetManifest::uninterpreted`] (adapter-level parameters such as pair rules).
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetManifest {
    /// Dataset (adapter) name (`name` or `dataset`).
    pub name: String,
    /// Free text.
    pub description: Option<String>,
    /// The dataset's `metric` flag, if the manifest states it (checked against the adapter).
    pub metric: Option<bool>,
    /// The dataset's `has_depth` flag, if stated (checked against the adapter).
    pub has_depth: Option<bool>,
    /// Split rules.
    pub split: Splits,
    /// Scene selection.
    pub selection: Selection,
    /// Free-form preprocessing parameters.
    pub preprocessing: BTreeMap<String, serde_json::Value>,
    /// View-store options.
    pub store: StoreSection,
    /// The whole manifest as JSON (sorted keys).
    pub raw: serde_json::Value,
    /// Dotted keys recorded but not acted on by geloc, sorted.
    pub uninterpreted: Vec<String>,
}

/// A manifest with its hashes.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedManifest {
    /// Where it was read from.
    pub path: PathBuf,
    /// The parsed content.
    pub manifest: DatasetManifest,
    /// Hashes recorded in the store.
    pub info: ManifestInfo,
}

fn want_str(v: &toml::Value, key: &str) -> Result<String, String> {
    v.as_str().map(str::to_owned).ok_or_else(|| format!("{key}: expected a string, got {v}"))
}

fn want_bool(v: &toml::Value, key: &str) -> Result<bool, String> {
    v.as_bool().ok_or_else(|| format!("{key}: expected true or false, got {v}"))
}

fn want_strings(v: &toml::Value, key: &str) -> Result<Vec<String>, String> {
    let arr = v.as_array().ok_or_else(|| format!("{key}: expected an array of strings"))?;
    arr.iter().enumerate().map(|(i, x)| want_str(x, &format!("{key}[{i}]"))).collect()
}

fn want_table<'a>(v: &'a toml::Value, key: &str) -> Result<&'a toml::Table, String> {
    v.as_table().ok_or_else(|| format!("{key}: expected a table"))
}

fn parse_split(t: &toml::Table, other: &mut Vec<String>) -> Result<Splits, String> {
    let mut out = Splits::default();
    let mut short: Vec<SplitRule> = Vec::new();
    for (k, v) in t {
        let key = format!("split.{k}");
        let rule = |name: &str| SplitRule {
            name: name.to_owned(),
            scenes: Vec::new(),
            prefixes: Vec::new(),
            hex_mod: None,
        };
        if k == "default" {
            out.default = want_str(v, &key)?;
        } else if k == "rule" {
            let arr = v.as_array().ok_or_else(|| format!("{key}: expected [[split.rule]]"))?;
            for (i, r) in arr.iter().enumerate() {
                let r: SplitRule =
                    r.clone().try_into().map_err(|e| format!("split.rule[{i}]: {e}"))?;
                out.rules.push(r);
            }
        } else if let Some(name) = k.strip_suffix("_scene_prefixes") {
            short.push(SplitRule { prefixes: want_strings(v, &key)?, ..rule(name) });
        } else if let Some(name) = k.strip_suffix("_scenes") {
            short.push(SplitRule { scenes: want_strings(v, &key)?, ..rule(name) });
        } else if let Some(name) = k.strip_suffix("_hex_mod") {
            let h: HexMod = v.clone().try_into().map_err(|e| format!("{key}: {e}"))?;
            short.push(SplitRule { hex_mod: Some(h), ..rule(name) });
        } else {
            other.push(key);
        }
    }
    // Explicit rules first (in file order), then the shorthand keys (in key order).
    out.rules.extend(short);
    Ok(out)
}

fn parse_selection(t: &toml::Table, other: &mut Vec<String>) -> Result<Selection, String> {
    let mut out = Selection::default();
    for (k, v) in t {
        let key = format!("selection.{k}");
        match k.as_str() {
            "splits" => out.splits = Some(want_strings(v, &key)?),
            "exclude_scenes" => out.exclude_scenes = want_strings(v, &key)?,
            _ => other.push(key),
        }
    }
    Ok(out)
}

impl DatasetManifest {
    /// Parse TOML text; `path` is used in messages.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ManifestError> {
        let invalid = |detail: String| ManifestError::Invalid { path: path.to_path_buf(), detail };
        let table: toml::Table = toml::from_str(text).map_err(|e| invalid(e.to_string()))?;
        let m = Self::from_table(&table).map_err(invalid)?;
        m.validate().map_err(invalid)?;
        Ok(m)
    }

    fn from_table(t: &toml::Table) -> Result<Self, String> {
        let mut other = Vec::new();
        let (mut name, mut description, mut metric, mut has_depth) = (None, None, None, None);
        let (mut split, mut selection) = (Splits::default(), Selection::default());
        let (mut preprocessing, mut store) = (BTreeMap::new(), StoreSection::default());
        for (k, v) in t {
            match k.as_str() {
                "name" | "dataset" => {
                    let n = want_str(v, k)?;
                    if name.as_ref().is_some_and(|m| *m != n) {
                        return Err(format!("{k}: {n:?} disagrees with the other name key"));
                    }
                    name = Some(n);
                }
                "description" => description = Some(want_str(v, k)?),
                "metric" => metric = Some(want_bool(v, k)?),
                "has_depth" => has_depth = Some(want_bool(v, k)?),
                "split" => split = parse_split(want_table(v, k)?, &mut other)?,
                "selection" => selection = parse_selection(want_table(v, k)?, &mut other)?,
                "preprocessing" => {
                    let tbl = want_table(v, k)?;
                    for (pk, pv) in tbl {
                        let j = serde_json::to_value(pv).map_err(|e| format!("{k}.{pk}: {e}"))?;
                        preprocessing.insert(pk.clone(), j);
                    }
                }
                "store" => store = v.clone().try_into().map_err(|e| format!("store: {e}"))?,
                _ => other.push(k.clone()),
            }
        }
        let name = name.ok_or("name: missing (or `dataset`)")?;
        let raw = serde_json::to_value(t).map_err(|e| format!("not representable as JSON: {e}"))?;
        other.sort();
        Ok(DatasetManifest {
            name,
            description,
            metric,
            has_depth,
            split,
            selection,
            preprocessing,
            store,
            raw,
            uninterpreted: other,
        })
    }

    fn validate(&self) -> Result<(), String> {
        if self.name.is_empty() {
            return Err("name: must not be empty".into());
        }
        for (i, r) in self.split.rules.iter().enumerate() {
            if r.name.is_empty() {
                return Err(format!("split.rule[{i}].name: must not be empty"));
            }
            if r.scenes.is_empty() && r.prefixes.is_empty() && r.hex_mod.is_none() {
                return Err(format!(
                    "split.rule[{i}] ({}): needs scenes, prefixes or hex_mod",
                    r.name
                ));
            }
            if let Some(h) = &r.hex_mod {
                if !(1..=16).contains(&h.digits) || h.modulus == 0 || h.remainder >= h.modulus {
                    return Err(format!(
                        "split rule {:?} hex_mod: need 1 <= digits <= 16, modulus > 0, \
                         remainder < modulus (got {h:?})",
                        r.name
                    ));
                }
            }
        }
        if !(1..=100).contains(&self.store.jpeg_quality) {
            return Err(format!("store.jpeg_quality: {} not in 1..=100", self.store.jpeg_quality));
        }
        if self.store.shard_mb == 0 || self.store.shard_mb > 1 << 20 {
            return Err(format!("store.shard_mb: {} not in 1..=1048576", self.store.shard_mb));
        }
        Ok(())
    }

    /// Read, parse and hash a manifest file.
    pub fn load(path: &Path) -> Result<LoadedManifest, ManifestError> {
        let io = |source| ManifestError::Io { path: path.to_path_buf(), source };
        let len = std::fs::metadata(path).map_err(io)?.len();
        if len > MAX_MANIFEST_BYTES {
            return Err(ManifestError::Invalid {
                path: path.to_path_buf(),
                detail: format!("{len} bytes, larger than {MAX_MANIFEST_BYTES}"),
            });
        }
        let bytes = std::fs::read(path).map_err(io)?;
        let text = std::str::from_utf8(&bytes).map_err(|e| ManifestError::Invalid {
            path: path.to_path_buf(),
            detail: format!("not UTF-8: {e}"),
        })?;
        let manifest = Self::parse(text, path)?;
        let file = path.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default();
        let info = ManifestInfo {
            file,
            file_xxh3: xxh3_hex(&bytes),
            config_xxh3: xxh3_hex(manifest.canonical_json().as_bytes()),
        };
        Ok(LoadedManifest { path: path.to_path_buf(), manifest, info })
    }

    /// Compact JSON of the whole manifest with sorted keys: what the configuration hash
    /// covers (comments and formatting of the TOML do not change it).
    pub fn canonical_json(&self) -> String {
        self.raw.to_string()
    }

    /// The split of `scene`.
    pub fn split_of(&self, scene: &str) -> String {
        self.split
            .rules
            .iter()
            .find(|r| r.matches(scene))
            .map_or_else(|| self.split.default.clone(), |r| r.name.clone())
    }

    /// Whether `scene` is ingested.
    pub fn selects(&self, scene: &str) -> bool {
        if self.selection.exclude_scenes.iter().any(|s| s == scene) {
            return false;
        }
        match &self.selection.splits {
            None => true,
            Some(splits) => {
                let s = self.split_of(scene);
                splits.contains(&s)
            }
        }
    }

    /// The view-store options this manifest asks for.
    pub fn store_options(&self) -> StoreOptions {
        let rgb = match self.store.rgb {
            RgbMode::Source => RgbPolicy::Source,
            RgbMode::JpegFromPng => RgbPolicy::JpegFromPng { quality: self.store.jpeg_quality },
        };
        StoreOptions { target_shard_bytes: self.store.shard_mb << 20, rgb }
    }

    /// The preprocessing table as JSON.
    pub fn preprocessing_json(&self) -> serde_json::Value {
        serde_json::Value::Object(self.preprocessing.clone().into_iter().collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = r#"
name = "blendedmvs"
[split]
default = "train"
[[split.rule]]
name = "val"
hex_mod = { digits = 16, modulus = 10, remainder = 0 }
[[split.rule]]
name = "test"
prefixes = ["ffff"]
scenes = ["exact"]
[selection]
splits = ["train", "val"]
exclude_scenes = ["5a000000000000000000000b"]
[preprocessing]
mask_bg = false
crop = [512, 384]
[store]
rgb = "jpeg_from_png"
shard_mb = 8
"#;

    #[test]
    fn parses_rules_selection_and_store() {
        let m = DatasetManifest::parse(TEXT, Path::new("m.toml")).unwrap();
        // seq_low = 0x...0a = 10 -> val; 0x...0b = 11 -> train.
        assert_eq!(m.split_of("5a000000000000000000000a"), "val");
        assert_eq!(m.split_of("5a000000000000000000000c"), "train");
        assert_eq!(m.split_of("ffff0000"), "test");
        assert_eq!(m.split_of("exact"), "test");
        assert_eq!(m.split_of("zz"), "train");
        assert!(m.selects("5a000000000000000000000a"));
        assert!(!m.selects("5a000000000000000000000b"), "excluded");
        assert!(!m.selects("ffff0000"), "test split not selected");
        let o = m.store_options();
        assert_eq!(o.target_shard_bytes, 8 << 20);
        assert_eq!(o.rgb, RgbPolicy::JpegFromPng { quality: 95 });
        assert_eq!(m.preprocessing_json().to_string(), r#"{"crop":[512,384],"mask_bg":false}"#);
    }

    #[test]
    fn shorthand_split_keys_and_uninterpreted_keys() {
        let t = r#"
dataset = "megadepth"
metric = false
[split]
val_scene_prefixes = ["0015", "0022"]
train = "all_other_scenes"
[selection]
pairs_file = "megadepth_pairs.npz"
[pairs]
max_delta = 30
"#;
        let m = DatasetManifest::parse(t, Path::new("m.toml")).unwrap();
        assert_eq!((m.name.as_str(), m.metric, m.has_depth), ("megadepth", Some(false), None));
        assert_eq!(m.split_of("0015/dense0"), "val");
        assert_eq!(m.split_of("0016/dense0"), "train");
        assert_eq!(m.uninterpreted, vec!["pairs", "selection.pairs_file", "split.train"]);
        assert!(m.canonical_json().contains("\"max_delta\":30"));
        let both = "name = \"a\"\ndataset = \"b\"\n";
        assert!(DatasetManifest::parse(both, Path::new("m.toml")).is_err());
    }

    #[test]
    fn hashes_ignore_comments_but_not_content() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.toml");
        std::fs::write(&p, TEXT).unwrap();
        let a = DatasetManifest::load(&p).unwrap();
        std::fs::write(&p, format!("# comment\n{TEXT}")).unwrap();
        let b = DatasetManifest::load(&p).unwrap();
        assert_ne!(a.info.file_xxh3, b.info.file_xxh3);
        assert_eq!(a.info.config_xxh3, b.info.config_xxh3);
        std::fs::write(&p, TEXT.replace("shard_mb = 8", "shard_mb = 9")).unwrap();
        let c = DatasetManifest::load(&p).unwrap();
        assert_ne!(a.info.config_xxh3, c.info.config_xxh3);
        assert_eq!(a.info.file, "x.toml");
    }

    #[test]
    fn bad_manifests_name_the_key() {
        let p = Path::new("bad.toml");
        let e = DatasetManifest::parse("name = 1\n", p).unwrap_err().to_string();
        assert!(e.contains("bad.toml") && e.contains("name: expected a string"), "{e}");
        let e = DatasetManifest::parse("description = \"d\"\n", p).unwrap_err().to_string();
        assert!(e.contains("name: missing"), "{e}");
        let e = DatasetManifest::parse("name = \"x\"\n[store]\nbogus = 1\n", p).unwrap_err();
        assert!(e.to_string().contains("bogus"), "{e}");
        let e = DatasetManifest::parse("name = \"x\"\n[[split.rule]]\nname = \"val\"\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("split.rule[0]"), "{e}");
        let t = "name = \"x\"\n[split]\nv_hex_mod = { digits = 40, modulus = 10, remainder = 0 }\n";
        assert!(DatasetManifest::parse(t, p).unwrap_err().to_string().contains("hex_mod"));
        let e = DatasetManifest::parse("name = \"x\"\n[store]\njpeg_quality = 0\n", p).unwrap_err();
        assert!(e.to_string().contains("jpeg_quality"));
    }
}
