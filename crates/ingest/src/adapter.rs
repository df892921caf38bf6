//! The dataset adapter contract and the adapter registry (rerun's importer pattern).
//!
//! An [`Adapter`] knows one dataset's raw layout and conventions. It lists the scenes under a
//! root ([`Adapter::list_scenes`], sorted, failing fast with [`AdapterError::Incompatible`]
//! when the root is not that dataset's layout) and streams a scene's views to a sink
//! ([`Adapter::read_scene`]) as [`RawView`]s already in geloc's conventions (OpenCV axes,
//! `world_from_cam`, pixel-centre intrinsics, z-depth with 0 = invalid). Frames that cannot
//! be used are reported as [`Skip`]s with their file and reason instead of failing the scene;
//! an `Err` from `read_scene` means the whole scene is unusable (the caller counts it, or
//! stops under `--strict`). Writing the view store is not the adapter's job.
//!
//! [`Registry::builtin`] holds every built-in adapter, sorted by name; [`Registry::register`]
//! adds custom ones.

use std::fmt;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use geloc_core::{CoreError, DepthMap, Intrinsics, WorldFromCam};

use crate::error::FormatError;
use crate::formats::image_size::ImageEncoding;
use crate::limits::Limits;

/// Where a view's depth came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DepthSource {
    /// The dataset's own ground truth.
    Dataset,
    /// A user-supplied folder (e.g. predicted depth); never metric.
    External,
    /// No depth.
    None,
}

/// The source bytes of a view's colour image, untouched.
#[derive(Clone, PartialEq, Eq)]
pub struct RgbImage {
    /// Encoded bytes as read from disk (or from a container such as a TFRecord).
    pub bytes: Vec<u8>,
    /// Their encoding.
    pub encoding: ImageEncoding,
}

impl fmt::Debug for RgbImage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "RgbImage({:?}, {} bytes)", self.encoding, self.bytes.len())
    }
}

/// One view in geloc's conventions, before it is written to the view store.
#[derive(Debug, Clone)]
pub struct RawView {
    /// Adapter name (`"co3d"`, `"realestate10k"`, ...).
    pub dataset: &'static str,
    /// Scene id, stable and sortable (e.g. `"test/0bf152ef84195293"`).
    pub scene: String,
    /// Frame id within the scene, stable and sortable.
    pub frame_id: String,
    /// Colour image bytes.
    pub rgb: RgbImage,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Depth at the image resolution, if any.
    pub depth: Option<DepthMap>,
    /// Where the depth came from.
    pub depth_source: DepthSource,
    /// Pinhole intrinsics, OpenCV pixel-centre convention.
    pub intrinsics: Intrinsics,
    /// Camera-to-world pose, OpenCV axes.
    pub world_from_cam: WorldFromCam,
    /// Whether poses and depth are in metres.
    pub metric: bool,
    /// Whether the dataset provides depth at all.
    pub has_depth: bool,
    /// The file the view was read from (image or container).
    pub source: PathBuf,
}

/// A scene an adapter can read.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct SceneRef {
    /// Adapter name.
    pub dataset: &'static str,
    /// Scene id (sort key).
    pub name: String,
    /// The dataset root it was listed from.
    pub root: PathBuf,
}

/// A frame that was not turned into a view, with the file and the reason.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Skip {
    /// Scene id.
    pub scene: String,
    /// Frame id, if the problem is frame-specific.
    pub frame_id: Option<String>,
    /// The file at fault (or that was expected).
    pub path: PathBuf,
    /// Machine-readable reason code (e.g. `"missing_image"`, `"invalid_pose"`).
    pub reason: &'static str,
    /// Human-readable detail.
    pub detail: String,
}

/// What an adapter hands to the sink while reading a scene.
#[derive(Debug)]
pub enum SceneItem {
    /// A usable view.
    View(Box<RawView>),
    /// A frame that was skipped.
    Skipped(Skip),
}

/// The consumer of a scene's items, in frame order; `ControlFlow::Break` asks the adapter to
/// stop.
///
/// An adapter hands items over one at a time ([`Sink::send`]) or builds them in parallel
/// ([`Sink::send_parallel`]: per-frame work on the current rayon pool, in bounded batches,
/// delivered in input order, so the result does not depend on the thread count). The ingest
/// run's sink also encodes each view inside the parallel part; [`Sink::new`] wraps a plain
/// closure (tests, tools), which receives the items as they are.
pub struct Sink<'a> {
    inner: SinkInner<'a>,
}

enum SinkInner<'a> {
    Plain(&'a mut (dyn FnMut(SceneItem) -> ControlFlow<()> + 'a)),
    Staged {
        prepare: &'a (dyn Fn(SceneItem) -> Staged + Sync + 'a),
        accept: &'a mut (dyn FnMut(Staged) -> ControlFlow<()> + 'a),
    },
}

/// A scene item after the ingest run's per-item stage ([`Sink::staged`]).
pub(crate) enum Staged {
    /// An encoded view.
    View(Box<crate::store::EncodedView>),
    /// A view counted and dropped (dry runs), by frame id.
    Counted(String),
    /// A skipped frame (by the adapter or by the stage).
    Skip(Box<crate::ingest_log::SkipEntry>),
}

impl fmt::Debug for Sink<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let kind = match self.inner {
            SinkInner::Plain(_) => "plain",
            SinkInner::Staged { .. } => "staged",
        };
        f.debug_struct("Sink").field("kind", &kind).finish()
    }
}

/// Inputs per thread of one [`Sink::send_parallel`] batch: the results of a batch are held
/// until the batch ends, so this bounds the items in flight, and with several per thread an
/// idle thread finds work to steal.
const BATCH_PER_THREAD: usize = 4;

/// The inputs of one [`Sink::send_parallel`] batch on the current rayon pool.
pub(crate) fn batch_len() -> usize {
    BATCH_PER_THREAD * rayon::current_num_threads().max(1)
}

impl<'a> Sink<'a> {
    /// A sink that hands every item to `f`, in order.
    pub fn new(f: &'a mut (dyn FnMut(SceneItem) -> ControlFlow<()> + 'a)) -> Self {
        Sink { inner: SinkInner::Plain(f) }
    }

    /// The ingest run's sink: `prepare` (encoding) runs inside the parallel part of
    /// [`Sink::send_parallel`], `accept` receives the results in order.
    pub(crate) fn staged(
        prepare: &'a (dyn Fn(SceneItem) -> Staged + Sync + 'a),
        accept: &'a mut (dyn FnMut(Staged) -> ControlFlow<()> + 'a),
    ) -> Self {
        Sink { inner: SinkInner::Staged { prepare, accept } }
    }

    /// Delivers one item.
    pub fn send(&mut self, item: SceneItem) -> ControlFlow<()> {
        match &mut self.inner {
            SinkInner::Plain(f) => f(item),
            SinkInner::Staged { prepare, accept } => accept(prepare(item)),
        }
    }

    /// Builds the items of `inputs` with `make` on the current rayon pool and delivers them
    /// in input order (each input's items in the order `make` returns them). Inputs are
    /// taken in batches of a few per thread; when the sink asks to stop, the rest of the
    /// batch is dropped and no further batch is started.
    pub fn send_parallel<T: Send>(
        &mut self,
        inputs: Vec<T>,
        make: impl Fn(T) -> Vec<SceneItem> + Sync,
    ) -> ControlFlow<()> {
        use rayon::prelude::*;
        let batch = batch_len();
        let mut rest = inputs.into_iter();
        loop {
            let inputs: Vec<T> = rest.by_ref().take(batch).collect();
            if inputs.is_empty() {
                return ControlFlow::Continue(());
            }
            match &mut self.inner {
                SinkInner::Plain(f) => {
                    let out: Vec<Vec<SceneItem>> =
                        inputs.into_par_iter().with_max_len(1).map(&make).collect();
                    for item in out.into_iter().flatten() {
                        f(item)?;
                    }
                }
                SinkInner::Staged { prepare, accept } => {
                    let prepare = &**prepare;
                    let out: Vec<Vec<Staged>> = inputs
                        .into_par_iter()
                        .with_max_len(1)
                        .map(|t| make(t).into_iter().map(prepare).collect())
                        .collect();
                    for item in out.into_iter().flatten() {
                        accept(item)?;
                    }
                }
            }
        }
    }
}

/// Errors that make a scene (or a whole root) unusable.
#[derive(Debug, thiserror::Error)]
pub enum AdapterError {
    /// The root is not this adapter's layout (fail fast, try another adapter).
    #[error("{dataset}: {} is not a {dataset} layout: {reason}", root.display())]
    Incompatible {
        /// Adapter name.
        dataset: &'static str,
        /// Root tried.
        root: PathBuf,
        /// Why.
        reason: String,
    },
    /// A required file is missing.
    #[error("{}: missing {what}", path.display())]
    Missing {
        /// Expected path.
        path: PathBuf,
        /// What it should hold.
        what: &'static str,
    },
    /// A file could not be parsed.
    #[error(transparent)]
    Format(#[from] FormatError),
    /// Parsed values violate geloc's invariants (e.g. a non-orthonormal rotation).
    #[error("{}: {source}", path.display())]
    Core {
        /// File the values came from.
        path: PathBuf,
        /// The violated invariant.
        source: CoreError,
    },
    /// Two adapters with the same name were registered.
    #[error("an adapter named {0:?} is already registered")]
    Duplicate(&'static str),
    /// Reading a directory failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// Directory or file.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
}

/// One dataset's reader.
pub trait Adapter: Send + Sync {
    /// CLI name (`geloc ingest --dataset <name>`), lowercase.
    fn name(&self) -> &'static str;
    /// One line for `geloc ingest --list`.
    fn description(&self) -> &'static str;
    /// Whether the dataset is metric.
    fn metric(&self) -> bool;
    /// Whether the dataset has depth.
    fn has_depth(&self) -> bool;
    /// Scenes under `root`, sorted by name; `Incompatible` if `root` is not this layout.
    fn list_scenes(&self, root: &Path, limits: &Limits) -> Result<Vec<SceneRef>, AdapterError>;
    /// Streams the views of one scene to `sink`, in frame-id (byte) order: the run skips a
    /// view whose id is not above the previous one (`duplicate_frame_id`,
    /// `frame_out_of_order`). An `Err` after some views ends the scene; those views stay.
    fn read_scene(
        &self,
        scene: &SceneRef,
        limits: &Limits,
        sink: &mut Sink<'_>,
    ) -> Result<(), AdapterError>;
}

/// A set of adapters keyed by unique name, iterated in name order.
#[derive(Clone, Default)]
pub struct Registry {
    adapters: Vec<Arc<dyn Adapter>>,
}

impl fmt::Debug for Registry {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_list().entries(self.names()).finish()
    }
}

impl Registry {
    /// An empty registry.
    pub fn new() -> Self {
        Self::default()
    }

    /// The built-in adapters.
    pub fn builtin() -> &'static Registry {
        static BUILTIN: OnceLock<Registry> = OnceLock::new();
        BUILTIN.get_or_init(|| {
            let mut r = Registry::new();
            let builtins: Vec<Arc<dyn Adapter>> = vec![
                crate::adapters::processed::builtin_arkitscenes(),
                crate::adapters::processed::builtin_co3d(),
                crate::adapters::processed::builtin_megadepth(),
                crate::adapters::processed::builtin_scannetpp(),
                Arc::new(crate::adapters::blendedmvs::BlendedMvs),
                Arc::new(crate::adapters::habitat::Habitat),
                Arc::new(crate::adapters::staticthings3d::StaticThings3D::default()),
                Arc::new(crate::adapters::wildrgbd::WildRgbd::default()),
                Arc::new(crate::adapters::realestate10k::RealEstate10K::new()),
                crate::adapters::processed::builtin_waymo(),
            ];
            for a in builtins {
                // Built-in names are distinct literals; a clash would be a programming error
                // caught by the registry test.
                let _ = r.register(a);
            }
            r
        })
    }

    /// Adds an adapter; fails if the name is taken.
    pub fn register(&mut self, adapter: Arc<dyn Adapter>) -> Result<(), AdapterError> {
        let name = adapter.name();
        match self.adapters.binary_search_by(|a| a.name().cmp(name)) {
            Ok(_) => Err(AdapterError::Duplicate(name)),
            Err(pos) => {
                self.adapters.insert(pos, adapter);
                Ok(())
            }
        }
    }

    /// The adapter called `name`.
    pub fn get(&self, name: &str) -> Option<&dyn Adapter> {
        self.adapters
            .binary_search_by(|a| a.name().cmp(name))
            .ok()
            .and_then(|i| self.adapters.get(i))
            .map(|a| a.as_ref())
    }

    /// Adapter names, sorted.
    pub fn names(&self) -> Vec<&'static str> {
        self.adapters.iter().map(|a| a.name()).collect()
    }

    /// Adapters in name order.
    pub fn iter(&self) -> impl Iterator<Item = &dyn Adapter> {
        self.adapters.iter().map(|a| a.as_ref())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Fake(&'static str);

    impl Adapter for Fake {
        fn name(&self) -> &'static str {
            self.0
        }
        fn description(&self) -> &'static str {
            "test adapter"
        }
        fn metric(&self) -> bool {
            true
        }
        fn has_depth(&self) -> bool {
            true
        }
        fn list_scenes(&self, root: &Path, _: &Limits) -> Result<Vec<SceneRef>, AdapterError> {
            Err(AdapterError::Incompatible {
                dataset: self.0,
                root: root.to_path_buf(),
                reason: "fake".into(),
            })
        }
        fn read_scene(
            &self,
            _: &SceneRef,
            _: &Limits,
            _: &mut Sink<'_>,
        ) -> Result<(), AdapterError> {
            Ok(())
        }
    }

    #[test]
    fn registry_sorted_unique() {
        let mut r = Registry::new();
        for n in ["zeta", "alpha", "mid"] {
            r.register(Arc::new(Fake(n))).unwrap();
        }
        assert_eq!(r.names(), vec!["alpha", "mid", "zeta"]);
        assert!(matches!(r.register(Arc::new(Fake("mid"))), Err(AdapterError::Duplicate("mid"))));
        assert_eq!(r.get("zeta").unwrap().name(), "zeta");
        assert!(r.get("nope").is_none());
        let e = r.get("alpha").unwrap().list_scenes(Path::new("/x"), &Limits::default());
        assert!(e.unwrap_err().to_string().contains("/x is not a alpha layout"));
    }

    #[test]
    fn builtin_registry_has_distinct_adapters() {
        let b = Registry::builtin();
        assert!(b.names().contains(&"realestate10k"));
        let mut names = b.names();
        names.dedup();
        assert_eq!(names.len(), b.iter().count());
    }

    fn skip(i: usize) -> SceneItem {
        SceneItem::Skipped(Skip {
            scene: "s".into(),
            frame_id: Some(format!("{i:04}")),
            path: PathBuf::from(format!("{i}.png")),
            reason: "missing_image",
            detail: String::new(),
        })
    }

    fn id(item: &SceneItem) -> String {
        match item {
            SceneItem::Skipped(s) => s.frame_id.clone().unwrap_or_default(),
            SceneItem::View(v) => v.frame_id.clone(),
        }
    }

    #[test]
    fn send_parallel_keeps_input_order_and_bounds_the_batch() {
        use std::sync::atomic::{AtomicUsize, Ordering};
        for threads in [1, 2, 4] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let (live, peak) = (AtomicUsize::new(0), AtomicUsize::new(0));
            let mut got = Vec::new();
            let mut f = |item: SceneItem| {
                // Every item of a batch is built before the first is delivered.
                live.store(0, Ordering::SeqCst);
                got.push(id(&item));
                ControlFlow::Continue(())
            };
            let flow = pool.install(|| {
                Sink::new(&mut f).send_parallel((0..50).collect(), |i: usize| {
                    peak.fetch_max(live.fetch_add(1, Ordering::SeqCst) + 1, Ordering::SeqCst);
                    // Later inputs finish first, to exercise reordering.
                    std::thread::sleep(std::time::Duration::from_micros((50 - i as u64) * 20));
                    vec![skip(2 * i), skip(2 * i + 1)]
                })
            });
            assert_eq!(flow, ControlFlow::Continue(()));
            let want: Vec<String> = (0..100).map(|i| format!("{i:04}")).collect();
            assert_eq!(got, want, "{threads} threads");
            let batch = BATCH_PER_THREAD * threads;
            assert!(peak.load(Ordering::SeqCst) <= batch, "{threads} threads: batch exceeded");
        }
    }

    #[test]
    fn send_parallel_stops_when_asked_and_stages_in_parallel() {
        use std::sync::atomic::{AtomicUsize, Ordering};
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let made = AtomicUsize::new(0);
        let mut got = Vec::new();
        let mut f = |item: SceneItem| {
            got.push(id(&item));
            if got.len() == 3 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        };
        let flow = pool.install(|| {
            Sink::new(&mut f).send_parallel((0..100).collect(), |i: usize| {
                made.fetch_add(1, Ordering::SeqCst);
                vec![skip(i)]
            })
        });
        assert_eq!(flow, ControlFlow::Break(()));
        assert_eq!(got, ["0000", "0001", "0002"]);
        assert_eq!(made.load(Ordering::SeqCst), 2 * BATCH_PER_THREAD, "one batch only");

        // A staged sink: `prepare` runs on the pool's threads, `accept` in order.
        let threads = std::sync::Mutex::new(std::collections::BTreeSet::new());
        let prepare = |item: SceneItem| {
            threads.lock().unwrap().insert(format!("{:?}", std::thread::current().id()));
            std::thread::sleep(std::time::Duration::from_millis(2));
            match item {
                SceneItem::Skipped(s) => Staged::Skip(Box::new(crate::ingest_log::SkipEntry {
                    scene: s.scene,
                    frame_id: s.frame_id,
                    kind: crate::ingest_log::SkipKind::Frame,
                    reason: s.reason.into(),
                    file: String::new(),
                    detail: s.detail,
                })),
                SceneItem::View(v) => Staged::Counted(v.frame_id.clone()),
            }
        };
        let mut order = Vec::new();
        let mut accept = |s: Staged| {
            if let Staged::Skip(e) = s {
                order.push(e.frame_id.unwrap_or_default());
            }
            ControlFlow::Continue(())
        };
        let flow = pool.install(|| {
            let mut sink = Sink::staged(&prepare, &mut accept);
            let _ = sink.send(skip(99));
            sink.send_parallel((0..16).collect(), |i: usize| vec![skip(i)])
        });
        let want: Vec<String> =
            std::iter::once(99).chain(0..16).map(|i| format!("{i:04}")).collect();
        assert_eq!(flow, ControlFlow::Continue(()));
        assert_eq!(order, want);
        assert_eq!(threads.lock().unwrap().len(), 2, "prepare ran on both threads");
    }

    #[test]
    fn scratch_pool_lends_and_reuses() {
        let pool: crate::adapters::common::ScratchPool<Vec<u8>> = Default::default();
        pool.with(|v| v.extend_from_slice(b"abc"));
        // The returned buffer is lent again (its contents are the borrower's business).
        assert_eq!(pool.with(|v| v.len()), 3);
        let nested = pool.with(|a| pool.with(|b| (a.len(), b.len())));
        assert_eq!(nested, (3, 0), "a second borrower gets a fresh buffer");
    }
}
