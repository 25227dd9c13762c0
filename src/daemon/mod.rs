//! *I/O*: the daemon's thin layer around the pure engine — UDP/OSC in, label events out.
//!
//! Threads: one receiver (a current-thread tokio runtime: the UDP socket, control messages,
//! the model-file watch, periodic counters), `workers` CPU threads that own the performers
//! (sharded by a hash of the performer name, so one performer's frames stay in order on one
//! thread), and one writer that serialises events to the events file and `/mocap/label`.
//! Frames pass receiver → worker over bounded crossbeam channels; a full channel drops the frame
//! and counts it (`overload`) rather than stalling the socket, and one performer may hold at most
//! a quarter of a worker's queue, so a flooding sender cannot starve the others. Events pass
//! worker → writer the same way (`events` drops): a slow or gone consumer never blocks capture.
//!
//! Limits, each with its counter (see `docs/daemon.md`): datagram size (the 64 KiB UDP buffer),
//! bundle depth ([`osc::MAX_NESTING`], `too_deep`), performer name length
//! ([`osc::MAX_PERFORMER_NAME`], `name_too_long`), live performers ([`ServeConfig::max_performers`],
//! `performers_refused`), queue ([`ServeConfig::queue`], `overload`), sources
//! ([`ServeConfig::allow`], `not_allowed`).
//!
//! The engine is reached only through [`Engine`]: a model's raw channel names and a factory of
//! per-performer [`Spotter`]s, so the daemon serves any [`crate::recognizer::WindowClassifier`].

pub mod allow;
mod limit;
pub mod replay;
mod stats;

pub use allow::Cidr;
pub use stats::{Stats, StatsSnapshot};

use crate::osc;
use crate::recognizer::Event;
use crate::spotter::PerformerStream;
use anyhow::Context;
use crossbeam_channel::{bounded, Receiver, Sender, TrySendError};
use limit::{held_note, shown, LogLimit};
use std::collections::HashMap;
use std::hash::{Hash, Hasher};
use std::io::Write;
use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime};
use tracing::{info, warn};

/// A per-performer spotter as the daemon drives it: the library's [`crate::spotter::Spot`]
/// (implemented by [`crate::recognizer::Recognizer`], [`crate::segment::Segmenter`] and
/// [`crate::spotter::Spotter`]), under the name the daemon has always given it.
pub use crate::spotter::Spot as Spotter;

/// How the daemon cuts each performer's stream into candidates: the embeddable spotter's
/// [`crate::spotter::Spotting`], whose default the daemon shares.
pub use crate::spotter::Spotting;

/// One spotter for one performer on `model`, cut as `how` says (what the daemon gives each
/// performer; offline measurement uses it too).
pub fn make_spotter(
    model: &crate::model::Model,
    how: &Spotting,
) -> Result<Box<dyn Spotter>, String> {
    Ok(Box::new(crate::spotter::Spotter::new(model, how)?))
}

/// Makes one spotter per performer from a template built once at load: every performer
/// shares the template's copy of the model's prototypes, bounds' tables and thresholds
/// ([`crate::spotter::Spotter::another`]), so a join only allocates the performer's own
/// buffers, and many performers do not each fill the cache with their own copy.
fn spotter_factory(
    model: &crate::model::Model,
    how: &Spotting,
) -> Result<Box<dyn Fn() -> Box<dyn Spotter> + Send + Sync>, String> {
    let template = crate::spotter::Spotter::new(model, how)?;
    Ok(Box::new(move || {
        Box::new(template.another()) as Box<dyn Spotter>
    }))
}

/// A loaded model as the daemon sees it.
pub struct Engine {
    /// The raw channel names (`Joint.Channel`) the model takes, in its order.
    pub channels: Vec<String>,
    /// Seconds per frame of the model: frames sent at another rate are resampled to it.
    pub frame_time: f32,
    /// Builds a fresh spotter for one performer.
    pub make: Box<dyn Fn() -> Box<dyn Spotter> + Send + Sync>,
    /// What was loaded, for logs (file name, classes…).
    pub description: String,
}

/// Loads an [`Engine`] from a model file (the daemon calls it at start and on every reload).
pub type Loader = Arc<dyn Fn(&Path) -> anyhow::Result<Engine> + Send + Sync>;

/// The loader of real model files: [`crate::model::Model::load`] (which validates), one
/// [`crate::recognizer::Recognizer`] per performer with `config`.
pub fn model_loader(config: crate::recognizer::RecognizerConfig) -> Loader {
    spotting_loader(Spotting::Windows(config))
}

/// The loader of real model files with either way of spotting, one spotter per performer.
pub fn spotting_loader(how: Spotting) -> Loader {
    Arc::new(move |path: &Path| {
        let model = crate::model::Model::load(path)?;
        let labels: std::collections::BTreeSet<&str> = model.labels().collect();
        let description = format!(
            "{} clusters of {} classes, {} channels at {:.0} fps",
            model.clusters.len(),
            labels.len(),
            model.channels.len(),
            1.0 / model.frame_time
        );
        let channels = model.channels.clone();
        let frame_time = model.frame_time;
        let make = spotter_factory(&model, &how)
            .map_err(|e| anyhow::anyhow!("{}: unusable model: {e}", path.display()))?;
        Ok(Engine {
            channels,
            frame_time,
            make,
            description,
        })
    })
}

/// One event as the daemon reports it: the performer and the recogniser's event.
#[derive(Clone, Debug, PartialEq)]
pub struct EventRecord {
    /// Who moved.
    pub performer: Arc<str>,
    /// What was spotted.
    pub event: Event,
}

impl EventRecord {
    /// The event as one JSON object (one line of `--events`).
    pub fn to_json(&self) -> serde_json::Value {
        let e = &self.event;
        serde_json::json!({
            "performer": &*self.performer,
            "label": &*e.label,
            "cluster": e.cluster,
            "start_frame": e.start_frame,
            "end_frame": e.end_frame,
            "score": e.score,
            "emitted_frame": e.emitted_frame,
            "compute_us": e.compute_us,
        })
    }
}

/// Where the daemon writes events.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum EventsOut {
    /// Nowhere (only the tap and `/mocap/label`).
    None,
    /// Standard output.
    Stdout,
    /// A file, created or truncated.
    File(PathBuf),
}

/// How to run the daemon.
pub struct ServeConfig {
    /// UDP address to listen on (port 0: any free port; see [`Handle::local_addr`]).
    pub listen: SocketAddr,
    /// The model file.
    pub model: PathBuf,
    /// Turns the model file into an engine.
    pub loader: Loader,
    /// CPU worker threads.
    pub workers: usize,
    /// JSON-lines events output.
    pub events: EventsOut,
    /// Also send `/mocap/label` here.
    pub osc_out: Option<SocketAddr>,
    /// Also hand every event to this channel (the demo, tests, embedding programs).
    pub tap: Option<Sender<EventRecord>>,
    /// Period of the counters log line (`None`: never).
    pub stats_every: Option<Duration>,
    /// Reload the model when the file's modification time changes.
    pub watch: bool,
    /// Frames buffered per worker before new frames are dropped as `overload`.
    pub queue: usize,
    /// Most performers alive at once; a new name beyond it evicts the longest-silent performer
    /// (silent over [`EVICT_WHEN_FULL_AFTER`]) or is refused (`performers_refused`).
    pub max_performers: usize,
    /// A performer silent this long is flushed and forgotten (`evicted`).
    pub idle_timeout: Duration,
    /// A performer silent this long has its pending gesture decided (`silence_flushes`); it
    /// stays for later frames.
    pub flush_after: Duration,
    /// Source addresses that may send (empty: any).
    pub allow: Vec<Cidr>,
    /// How long after a stop the workers still classify frames queued before it; the rest
    /// are dropped (`at_stop`) so a stop under any load takes about this long.
    pub stop_grace: Duration,
    /// How long after a stop the pending gestures may still be decided: each worker decides
    /// its performers' one after another on a thread of its own and stops waiting at this
    /// deadline; what was not decided by then is dropped (`pending_at_stop`, logged). A
    /// pending segment of the real Bandai model takes 0.2–0.5 s to classify, so deciding
    /// every one of a dozen performers would hold a stop for seconds.
    pub stop_budget: Duration,
    /// Frames per second performers send at unless their `/mocap/rate` says otherwise
    /// (`None`: the model's rate); other rates are resampled to the model's.
    pub input_fps: Option<f32>,
    /// What performers' position channels are multiplied by unless their `/mocap/scale` says
    /// otherwise (1: they send the model's unit).
    pub position_scale: f32,
}

/// A full performer table evicts a performer silent at least this long to make room.
pub const EVICT_WHEN_FULL_AFTER: Duration = Duration::from_secs(1);

impl ServeConfig {
    /// Defaults for everything but the model: 127.0.0.1:9000, one worker per core (at most 4),
    /// events on stdout, counters every 10 s.
    pub fn new(model: PathBuf, loader: Loader) -> Self {
        ServeConfig {
            listen: SocketAddr::from(([127, 0, 0, 1], 9000)),
            model,
            loader,
            workers: std::thread::available_parallelism().map_or(1, |n| n.get().min(4)),
            events: EventsOut::Stdout,
            osc_out: None,
            tap: None,
            stats_every: Some(Duration::from_secs(10)),
            watch: false,
            queue: 8192,
            max_performers: 64,
            idle_timeout: Duration::from_secs(30),
            flush_after: Duration::from_millis(400),
            allow: Vec::new(),
            stop_grace: Duration::from_millis(300),
            stop_budget: Duration::from_millis(750),
            input_fps: None,
            position_scale: 1.0,
        }
    }
}

enum Control {
    Shutdown,
    Reload,
}

enum Work {
    Skeleton(Arc<str>, Vec<String>),
    /// A frame, with its performer's count of frames queued (decremented when taken).
    Frame(Arc<str>, Option<i64>, Vec<f32>, Arc<AtomicUsize>),
    Rate(Arc<str>, f32),
    Scale(Arc<str>, f32),
    Engine(Arc<Engine>),
    Shutdown,
}

/// What the threads share about limits and stopping.
struct Shared {
    max_performers: usize,
    live: AtomicUsize,
    idle_timeout: Duration,
    flush_after: Duration,
    /// The rate performers send at until they say (`ServeConfig::input_fps`).
    input_fps: Option<f32>,
    /// The position scale performers get until they say (`ServeConfig::position_scale`).
    position_scale: f32,
    /// Compare how fast each performer's frame numbers advance with the rate assumed for it
    /// (off when datagrams are replayed offline, with no clock between them).
    check_rate: bool,
    /// Set once at a stop: frames met after it are dropped unclassified.
    stop_at: OnceLock<Instant>,
    /// Set with `stop_at`: pending gestures not decided by then are dropped.
    stop_deadline: OnceLock<Instant>,
}

/// A running daemon.
pub struct Handle {
    addr: SocketAddr,
    control: tokio::sync::mpsc::UnboundedSender<Control>,
    threads: Vec<JoinHandle<()>>,
    writer: Option<(JoinHandle<()>, Receiver<()>)>,
    stats: Arc<Stats>,
}

impl Handle {
    /// The address actually bound.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The live counters.
    pub fn stats(&self) -> &Arc<Stats> {
        &self.stats
    }

    /// Asks for a model reload (what SIGHUP does).
    pub fn reload(&self) {
        let _ = self.control.send(Control::Reload);
    }

    /// Stops receiving, classifies what was queued for up to [`ServeConfig::stop_grace`]
    /// (the rest is counted as `at_stop`), decides every pending gesture, writes the events
    /// and waits for the threads. A writer stuck on a consumer that does not read is given
    /// 0.5 s and then left behind (its unwritten events counted as `events`). Returns the
    /// final counters.
    pub fn shutdown(self) -> StatsSnapshot {
        let _ = self.control.send(Control::Shutdown);
        for t in self.threads {
            let _ = t.join();
        }
        if let Some((t, done)) = self.writer {
            match done.recv_timeout(Duration::from_millis(500)) {
                Ok(()) | Err(crossbeam_channel::RecvTimeoutError::Disconnected) => {
                    let _ = t.join();
                }
                Err(crossbeam_channel::RecvTimeoutError::Timeout) => {
                    warn!("the events consumer is not reading; stopping without it");
                }
            }
        }
        self.stats.snapshot()
    }
}

/// Runs the loader with a guard: a loader that panics on a file it should have refused is an
/// error like any other, and never takes the receiver thread down with it.
fn load_guarded(loader: &Loader, path: &Path) -> anyhow::Result<Engine> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| loader(path))).unwrap_or_else(|_| {
        Err(anyhow::anyhow!(
            "{}: the model loader panicked on this file",
            path.display()
        ))
    })
}

/// Keeps large allocations on their own zero pages (glibc): a performer's classifier
/// buffers are sized for the longest candidate up front (megabytes, zeroed) and touched
/// only as far as its candidates reach. glibc raises its mmap threshold to the size of any
/// large block freed (the model file's text, 25 MB for the Bandai model), after which such
/// buffers come from the heap and `calloc` clears them: measured on the 58-cluster model,
/// a join then took 0.8–0.95 ms of the worker and 1.4–1.9 MiB of RSS instead of 0.10 ms
/// and 0.15 MiB. Setting the threshold fixes it (and turns the raising off).
fn keep_large_allocations_lazy() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only sets a malloc parameter; any value is valid to pass.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, 128 * 1024);
        }
    }
}

/// Loads the model, binds the socket and starts the threads; returns once listening.
///
/// On Linux with glibc it fixes malloc's mmap threshold at 128 KiB for the process (see
/// `keep_large_allocations_lazy`): what makes a new performer cheap.
pub fn spawn(cfg: ServeConfig) -> anyhow::Result<Handle> {
    keep_large_allocations_lazy();
    let engine = Arc::new(
        load_guarded(&cfg.loader, &cfg.model)
            .with_context(|| format!("loading the model {}", cfg.model.display()))?,
    );
    let socket = UdpSocket::bind(cfg.listen)
        .with_context(|| format!("binding UDP {} (is another daemon running?)", cfg.listen))?;
    socket.set_nonblocking(true)?;
    let addr = socket.local_addr()?;
    let stats = Arc::new(Stats::default());

    let out: Box<dyn Write + Send> = match &cfg.events {
        EventsOut::None => Box::new(std::io::sink()),
        EventsOut::Stdout => Box::new(std::io::stdout()),
        EventsOut::File(p) => Box::new(std::io::BufWriter::new(
            std::fs::File::create(p)
                .with_context(|| format!("creating the events file {}", p.display()))?,
        )),
    };
    let osc_out = match cfg.osc_out {
        Some(to) => {
            let s = UdpSocket::bind(if to.is_ipv4() {
                SocketAddr::from(([0, 0, 0, 0], 0))
            } else {
                SocketAddr::from(([0u16; 8], 0))
            })?;
            // A send that would block is a counted failure, never a stalled writer.
            s.set_nonblocking(true)?;
            Some((s, to))
        }
        None => None,
    };

    let shared = Arc::new(Shared {
        max_performers: cfg.max_performers.max(1),
        live: AtomicUsize::new(0),
        idle_timeout: cfg.idle_timeout,
        flush_after: cfg.flush_after,
        input_fps: cfg.input_fps,
        position_scale: cfg.position_scale,
        check_rate: true,
        stop_at: OnceLock::new(),
        stop_deadline: OnceLock::new(),
    });
    let (ev_tx, ev_rx) = bounded::<EventRecord>(4096);
    let mut threads = Vec::new();
    let tap = cfg.tap.clone();
    let wstats = stats.clone();
    let (done_tx, done_rx) = bounded::<()>(1);
    let writer_thread = std::thread::Builder::new()
        .name("mw-writer".into())
        .spawn(move || {
            writer(ev_rx, out, osc_out, tap, wstats);
            let _ = done_tx.send(());
        })?;

    let mut work_txs = Vec::new();
    for w in 0..cfg.workers.max(1) {
        let (tx, rx) = bounded::<Work>(cfg.queue.max(16));
        let (engine, ev_tx, stats, shared) =
            (engine.clone(), ev_tx.clone(), stats.clone(), shared.clone());
        threads.push(
            std::thread::Builder::new()
                .name(format!("mw-worker-{w}"))
                .spawn(move || Worker::new(engine, ev_tx, &stats, &shared).run(rx))?,
        );
        work_txs.push(tx);
    }
    drop(ev_tx);

    let (ctl_tx, ctl_rx) = tokio::sync::mpsc::unbounded_channel();
    let rstats = stats.clone();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_io()
        .enable_time()
        .build()?;
    let recv = Receiver_ {
        share: (cfg.queue.max(16) / 4).max(16),
        allow: cfg.allow.clone(),
        shared: shared.clone(),
        stop_grace: cfg.stop_grace,
        stop_budget: cfg.stop_budget,
        work: work_txs,
        stats: rstats,
        model: cfg.model.clone(),
        loader: cfg.loader.clone(),
        stats_every: cfg.stats_every,
        watch: cfg.watch,
        bad_log: LogLimit::new(Duration::from_secs(1)),
    };
    threads.push(
        std::thread::Builder::new()
            .name("mw-receiver".into())
            .spawn(move || rt.block_on(recv.run(socket, ctl_rx)))?,
    );
    info!(
        "motionwarp serve ready: listening on {addr} (model {}, {}; {} workers)",
        cfg.model.display(),
        engine.description,
        cfg.workers.max(1)
    );
    Ok(Handle {
        addr,
        control: ctl_tx,
        threads,
        writer: Some((writer_thread, done_rx)),
        stats,
    })
}

/// A performer name as the receiver interns it, with its count of frames queued.
#[derive(Clone)]
struct Name {
    name: Arc<str>,
    queued: Arc<AtomicUsize>,
}

/// Names interned before the table is cleared (senders of ever-new names cannot grow it).
const MAX_INTERNED: usize = 4096;

/// Most datagrams taken from the socket after a stop (those a flood keeps arriving are not).
const MAX_DRAIN: usize = 4096;

#[allow(non_camel_case_types)]
struct Receiver_ {
    /// Most frames one performer may have queued on its worker.
    share: usize,
    allow: Vec<Cidr>,
    shared: Arc<Shared>,
    stop_grace: Duration,
    stop_budget: Duration,
    work: Vec<Sender<Work>>,
    stats: Arc<Stats>,
    model: PathBuf,
    loader: Loader,
    stats_every: Option<Duration>,
    watch: bool,
    bad_log: LogLimit,
}

fn shard(performer: &str, n: usize) -> usize {
    // SipHash with fixed keys: the same performer always lands on the same worker.
    let mut h = std::collections::hash_map::DefaultHasher::new();
    performer.hash(&mut h);
    (h.finish() % n as u64) as usize
}

fn mtime(p: &Path) -> Option<SystemTime> {
    std::fs::metadata(p).and_then(|m| m.modified()).ok()
}

impl Receiver_ {
    async fn run(
        self,
        socket: UdpSocket,
        mut control: tokio::sync::mpsc::UnboundedReceiver<Control>,
    ) {
        let socket = match tokio::net::UdpSocket::from_std(socket) {
            Ok(s) => s,
            Err(e) => {
                warn!("cannot register the UDP socket with tokio: {e}");
                return self.stop();
            }
        };
        let mut buf = vec![0u8; 65536];
        let period = self.stats_every.unwrap_or(Duration::from_secs(3600));
        let mut stats_tick = tokio::time::interval_at(tokio::time::Instant::now() + period, period);
        let mut watch_tick = tokio::time::interval(Duration::from_secs(1));
        let mut seen_mtime = mtime(&self.model);
        let mut names: HashMap<String, Name> = HashMap::new();
        loop {
            tokio::select! {
                biased;
                c = control.recv() => match c {
                    Some(Control::Reload) => self.reload(),
                    Some(Control::Shutdown) | None => break,
                },
                r = socket.recv_from(&mut buf) => match r {
                    Ok((n, from)) => self.datagram(&buf[..n], from, &mut names),
                    Err(e) => warn!("UDP receive failed: {e}"),
                },
                _ = stats_tick.tick(), if self.stats_every.is_some() => {
                    self.stats.snapshot().log();
                }
                _ = watch_tick.tick(), if self.watch => {
                    let m = mtime(&self.model);
                    if m.is_some() && m != seen_mtime {
                        seen_mtime = m;
                        info!("model file {} changed", self.model.display());
                        self.reload();
                    }
                }
            }
        }
        // Datagrams already queued in the socket were sent before the stop: take them, but
        // not the ones a flood keeps adding.
        let now = Instant::now();
        let _ = self.shared.stop_at.set(now + self.stop_grace);
        if let Some(deadline) = now.checked_add(self.stop_budget) {
            let _ = self.shared.stop_deadline.set(deadline);
        }
        // Through the std socket: tokio's try_recv_from answers WouldBlock until its reactor
        // has seen the socket readable, so datagrams that came since the last poll would be
        // left behind.
        if let Ok(socket) = socket.into_std() {
            for _ in 0..MAX_DRAIN {
                let Ok((n, from)) = socket.recv_from(&mut buf) else {
                    break;
                };
                self.datagram(&buf[..n], from, &mut names);
            }
        }
        self.stop();
    }

    fn stop(&self) {
        for w in &self.work {
            // Blocking send: the worker must see the shutdown after every frame queued before it.
            let _ = w.send(Work::Shutdown);
        }
    }

    fn reload(&self) {
        match load_guarded(&self.loader, &self.model) {
            Ok(engine) => {
                info!(
                    "model reloaded from {} ({})",
                    self.model.display(),
                    engine.description
                );
                let engine = Arc::new(engine);
                for w in &self.work {
                    let _ = w.send(Work::Engine(engine.clone()));
                }
                self.stats.reloads.inc();
            }
            Err(e) => {
                warn!(
                    "model reload refused, the old model keeps serving: {}: {e:#}",
                    self.model.display()
                );
                self.stats.reloads_refused.inc();
            }
        }
    }

    fn datagram(&self, d: &[u8], from: SocketAddr, names: &mut HashMap<String, Name>) {
        self.stats.packets.inc();
        if !allow::allowed(&self.allow, from.ip()) {
            self.stats.not_allowed.inc();
            return;
        }
        for item in osc::decode(d) {
            let input = match item {
                Ok(i) => i,
                Err(e) => {
                    self.stats.count_packet_error(e.reason());
                    // One line per bad packet would let a broken sender flood the log.
                    if let Some(held) = self.bad_log.allow() {
                        warn!(
                            "from {from}: {} (dropped; counted in the stats){}",
                            limit::cut(&e.to_string()),
                            held_note(held)
                        );
                    }
                    continue;
                }
            };
            let name = match names.get(input.performer()) {
                Some(n) => n.clone(),
                None => {
                    if names.len() >= MAX_INTERNED {
                        names.clear();
                    }
                    let n = Name {
                        name: Arc::from(input.performer()),
                        queued: Arc::new(AtomicUsize::new(0)),
                    };
                    names.insert(input.performer().to_string(), n.clone());
                    n
                }
            };
            let w = &self.work[shard(&name.name, self.work.len())];
            let msg = match input {
                osc::Input::Skeleton { channels, .. } => Work::Skeleton(name.name, channels),
                osc::Input::Rate { fps, .. } => Work::Rate(name.name, fps),
                osc::Input::Scale { scale, .. } => Work::Scale(name.name, scale),
                osc::Input::Frame { index, values, .. } => {
                    self.stats.frames.inc();
                    // Fair share: a performer with a quarter of the queue waiting gets no more.
                    if name.queued.load(Ordering::Relaxed) >= self.share {
                        self.stats.overload.inc();
                        continue;
                    }
                    name.queued.fetch_add(1, Ordering::Relaxed);
                    Work::Frame(name.name, index, values, name.queued)
                }
            };
            match w.try_send(msg) {
                Ok(()) => {}
                Err(TrySendError::Full(m)) => {
                    if let Work::Frame(_, _, _, q) = m {
                        q.fetch_sub(1, Ordering::Relaxed);
                    }
                    self.stats.overload.inc();
                }
                Err(TrySendError::Disconnected(_)) => {}
            }
        }
    }
}

struct Performer {
    /// Feed, rate change, spotter and numbering ([`PerformerStream`]).
    stream: PerformerStream<Box<dyn Spotter>>,
    declared: Option<Vec<String>>,
    rounds: u64,
    /// When its last message came.
    seen: Instant,
    /// Its pending gesture was decided after it went silent (cleared by its next frame).
    flushed: bool,
    /// Frames it has taken (up to 2: all that [`Performer::stray`] asks).
    taken: u8,
    /// It declared its rate (`/mocap/rate`): its pace is not checked.
    said_rate: bool,
    /// The first frame index and arrival of the span its pace is measured over.
    clock: Option<(i64, Instant)>,
    /// Its pace was measured (once per performer).
    timed: bool,
}

/// Wall time over which a performer's frame numbers are compared with the rate assumed for
/// it, once.
const PACE_SPAN: Duration = Duration::from_secs(2);

/// Frame numbers advancing this many times faster or slower than the rate assumed are
/// reported (bursts and jitter of a bridge at the right rate stay well inside).
const PACE_TOLERANCE: f64 = 1.3;

impl Performer {
    fn new(engine: &Engine, fps: Option<f32>, position_scale: f32) -> Self {
        Performer {
            stream: PerformerStream::new(&engine.channels, engine.frame_time, (engine.make)())
                .with_rate(fps)
                .with_position_scale(position_scale),
            declared: None,
            rounds: 0,
            seen: Instant::now(),
            flushed: false,
            taken: 0,
            said_rate: false,
            clock: None,
            timed: false,
        }
    }

    /// Declared no skeleton nor rate and took at most one frame: what a flood of names (a
    /// bridge misconfigured, a hostile sender) leaves behind, and what a full table evicts
    /// first.
    fn stray(&self) -> bool {
        self.declared.is_none() && self.stream.rate().is_none() && self.taken <= 1
    }
}

/// How fast a performer's frame numbers advance against the clock, in frames a second,
/// measured over the first [`PACE_SPAN`] of its frames from `clock` (its first frame's index
/// and arrival; `fresh`: this frame starts the span again, after a silence or a restart).
/// `Some` when the span is complete.
fn pace_of(
    clock: &mut Option<(i64, Instant)>,
    index: i64,
    now: Instant,
    fresh: bool,
) -> Option<f64> {
    match *clock {
        Some((i0, t0)) if !fresh => {
            let dt = now.saturating_duration_since(t0);
            (dt >= PACE_SPAN).then(|| index.saturating_sub(i0) as f64 / dt.as_secs_f64())
        }
        _ => {
            *clock = Some((index, now));
            None
        }
    }
}

/// How often a worker looks for silent performers when no message comes.
const SWEEP: Duration = Duration::from_millis(50);

/// One CPU thread's performers.
struct Worker<'a> {
    performers: HashMap<Arc<str>, Performer>,
    engine: Arc<Engine>,
    events: Sender<EventRecord>,
    stats: &'a Stats,
    shared: &'a Shared,
    // A burst of new names must not become a burst of log lines.
    new_log: LogLimit,
    missing_log: LogLimit,
    refused_log: LogLimit,
    events_log: LogLimit,
    gap_log: LogLimit,
}

impl<'a> Worker<'a> {
    fn new(
        engine: Arc<Engine>,
        events: Sender<EventRecord>,
        stats: &'a Stats,
        shared: &'a Shared,
    ) -> Self {
        let second = || LogLimit::new(Duration::from_secs(1));
        Worker {
            performers: HashMap::new(),
            engine,
            events,
            stats,
            shared,
            new_log: second(),
            missing_log: second(),
            refused_log: LogLimit::new(Duration::from_secs(10)),
            events_log: LogLimit::new(Duration::from_secs(10)),
            gap_log: LogLimit::new(Duration::from_secs(10)),
        }
    }

    fn run(mut self, rx: Receiver<Work>) {
        let mut swept = Instant::now();
        loop {
            match rx.recv_timeout(SWEEP) {
                Ok(Work::Shutdown) => break,
                Ok(msg) => self.handle(msg),
                Err(crossbeam_channel::RecvTimeoutError::Timeout) => {}
                Err(crossbeam_channel::RecvTimeoutError::Disconnected) => break,
            }
            if swept.elapsed() >= SWEEP {
                swept = Instant::now();
                self.sweep(swept);
            }
        }
        match self.shared.stop_deadline.get() {
            Some(&deadline) => {
                self.flush_until(deadline);
            }
            // Offline (replay into the engine): everything is decided, however long it takes.
            None => {
                let names: Vec<Arc<str>> = self.performers.keys().cloned().collect();
                for name in names {
                    self.flush(&name);
                }
            }
        }
    }

    /// At a stop: decides the pending gestures one performer after another on a thread of
    /// its own, and emits what it decides until `deadline`; then stops waiting, leaving
    /// that thread to finish the classification it is in (the process exits, or it ends
    /// alone), and counts the performers whose gesture it did not decide in time
    /// (`pending_at_stop`, one log line). Returns that count.
    fn flush_until(&mut self, deadline: Instant) -> u64 {
        let pending: Vec<(Arc<str>, Performer)> = self
            .performers
            .drain()
            .filter(|(_, p)| p.stream.spotter().pending())
            .collect();
        let total = pending.len() as u64;
        if total == 0 {
            return 0;
        }
        // One message per performer, with all its events: a performer is decided or not.
        let (tx, rx) = crossbeam_channel::unbounded::<(Arc<str>, Vec<Event>)>();
        let late = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let stop = late.clone();
        let spawned = std::thread::Builder::new()
            .name("mw-stop-flush".into())
            .spawn(move || {
                for (name, mut p) in pending {
                    if stop.load(Ordering::Relaxed) {
                        return;
                    }
                    let mut events = Vec::new();
                    while let Some(e) = p.stream.flush() {
                        events.push(e);
                    }
                    if tx.send((name, events)).is_err() {
                        return;
                    }
                }
            });
        if let Err(e) = spawned {
            warn!("stop: cannot start a thread to decide the pending gestures ({e}); dropped");
            self.stats.pending_dropped.add(total);
            return total;
        }
        let mut done = 0;
        while done < total {
            let Ok((name, events)) = rx.recv_deadline(deadline) else {
                break;
            };
            for e in events {
                self.emit(&name, e);
            }
            done += 1;
        }
        late.store(true, Ordering::Relaxed);
        let dropped = total - done;
        if dropped > 0 {
            self.stats.pending_dropped.add(dropped);
            warn!(
                "stop: {dropped} of {total} pending gestures dropped undecided, past the stop \
                 budget (pending_at_stop)"
            );
        }
        dropped
    }

    /// Reports (once per performer) frame numbers that advance at another pace than the rate
    /// assumed for a performer that never said its rate: a bridge at 120 fps read as 30 fps
    /// gives motions four times too slow, and nothing else would say so.
    fn check_pace(&self, name: &Arc<str>, measured: f64, fps: Option<f32>) {
        let model = 1.0 / self.engine.frame_time as f64;
        let assumed = fps.map_or(model, f64::from);
        let ratio = measured / assumed;
        if (1.0 / PACE_TOLERANCE..=PACE_TOLERANCE).contains(&ratio) {
            return;
        }
        self.stats.off_pace.inc();
        let whose = if fps.is_some() {
            "serve --input-fps"
        } else {
            "the model's"
        };
        warn!(
            "performer {}: its frame numbers advance {measured:.1} a second, but it is read \
             at {assumed:.1} fps ({whose} rate; it sent no /mocap/rate): if it sends at \
             another rate, say so with /mocap/rate or serve --input-fps (a replay faster or \
             slower than real time also does this; counted as off_pace)",
            shown(name)
        );
    }

    /// Hands one event to the writer; a full writer queue drops it (counted), it never waits.
    fn emit(&self, p: &Arc<str>, e: Event) {
        self.stats.events.inc();
        let r = EventRecord {
            performer: p.clone(),
            event: e,
        };
        if let Err(TrySendError::Full(_)) = self.events.try_send(r) {
            self.stats.events_dropped.inc();
            if let Some(held) = self.events_log.allow() {
                warn!(
                    "the events consumer falls behind: events dropped (counted){}",
                    held_note(held)
                );
            }
        }
    }

    /// Decides the pending gesture of one performer.
    fn flush(&mut self, name: &Arc<str>) {
        let Some(p) = self.performers.get_mut(name) else {
            return;
        };
        let mut out = Vec::new();
        while let Some(e) = p.stream.flush() {
            out.push(e);
        }
        for e in out {
            self.emit(name, e);
        }
    }

    fn remove(&mut self, name: &Arc<str>) {
        self.flush(name);
        if self.performers.remove(name).is_some() {
            self.shared.live.fetch_sub(1, Ordering::Relaxed);
            self.stats.evicted.inc();
        }
    }

    /// Decides the gestures of performers gone silent and forgets the idle ones.
    fn sweep(&mut self, now: Instant) {
        let mut idle = Vec::new();
        let mut silent = Vec::new();
        for (name, p) in &self.performers {
            let quiet = now.saturating_duration_since(p.seen);
            if quiet >= self.shared.idle_timeout {
                idle.push(name.clone());
            } else if quiet >= self.shared.flush_after && !p.flushed {
                silent.push(name.clone());
            }
        }
        for name in silent {
            // Counted before the events go out, so a reader of the events sees the count.
            self.stats.silence_flushes.inc();
            if let Some(p) = self.performers.get_mut(&name) {
                p.flushed = true;
            }
            self.flush(&name);
        }
        for name in idle {
            self.remove(&name);
        }
    }

    /// Makes room for and builds a new performer, or refuses it (counted, logged rarely). Room
    /// is made from this worker's performers only (the table is shared, the performers are not).
    fn admit(&mut self, name: &Arc<str>, why: &str) -> bool {
        let max = self.shared.max_performers;
        let take = |n: usize| (n < max).then_some(n + 1);
        if self
            .shared
            .live
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, take)
            .is_err()
        {
            // Full: a stray (no skeleton, one frame) of this worker makes room at once, so
            // a flood of names cannot hold the table against a real performer that
            // follows; else the longest-silent performer if it has been quiet a while.
            let now = Instant::now();
            let victim = self
                .performers
                .iter()
                .map(|(n, p)| (p.stray(), now.saturating_duration_since(p.seen), n))
                .filter(|(stray, q, _)| *stray || *q >= EVICT_WHEN_FULL_AFTER)
                .max_by_key(|(stray, q, _)| (*stray, *q))
                .map(|(_, _, n)| n.clone());
            let admitted = match victim {
                Some(v) => {
                    self.remove(&v);
                    self.shared
                        .live
                        .fetch_update(Ordering::AcqRel, Ordering::Acquire, take)
                        .is_ok()
                }
                None => false,
            };
            if !admitted {
                self.stats.performers_refused.inc();
                if let Some(held) = self.refused_log.allow() {
                    warn!(
                        "performer {} refused: {max} performers are live (--max-performers){}",
                        shown(name),
                        held_note(held)
                    );
                }
                return false;
            }
        }
        if let Some(held) = self.new_log.allow() {
            info!("new performer {} ({why}){}", shown(name), held_note(held));
        }
        self.stats.performers.inc();
        self.performers.insert(
            name.clone(),
            Performer::new(
                &self.engine,
                self.shared.input_fps,
                self.shared.position_scale,
            ),
        );
        true
    }

    fn handle(&mut self, msg: Work) {
        match msg {
            Work::Skeleton(name, channels) => {
                if !self.performers.contains_key(&name)
                    && !self.admit(&name, &format!("skeleton of {} channels", channels.len()))
                {
                    return;
                }
                let Some(p) = self.performers.get_mut(&name) else {
                    return;
                };
                p.seen = Instant::now();
                let mut out = Vec::new();
                let change = p.stream.skeleton(&channels, &mut |e| out.push(e));
                p.declared = Some(channels);
                // A new skeleton may number its frames afresh: its pace is measured anew.
                p.clock = None;
                for e in out {
                    self.emit(&name, e);
                }
                self.report_skeleton(&name, change);
            }
            Work::Frame(name, index, values, queued) => {
                queued.fetch_sub(1, Ordering::Relaxed);
                if self
                    .shared
                    .stop_at
                    .get()
                    .is_some_and(|&t| Instant::now() > t)
                {
                    self.stats.stop_dropped.inc();
                    return;
                }
                if !self.performers.contains_key(&name) {
                    // A fresh feed takes only frames of the model's width: refuse the rest
                    // before anything is built for a name that may never send a usable frame.
                    if values.len() != self.engine.channels.len() {
                        self.stats.count_drop(crate::stream::DropReason::NoSkeleton);
                        return;
                    }
                    if !self.admit(&name, "frames before any skeleton") {
                        return;
                    }
                }
                let stats = self.stats;
                let check_rate = self.shared.check_rate;
                let Some(p) = self.performers.get_mut(&name) else {
                    return;
                };
                let mut out = Vec::new();
                let mut gap = None;
                let mut pace = None;
                match p.stream.push(index, &values, &mut |e| out.push(e)) {
                    Ok(a) => {
                        let now = Instant::now();
                        let resumed = p.flushed;
                        p.seen = now;
                        p.flushed = false;
                        p.taken = p.taken.saturating_add(1).min(2);
                        stats.frames_taken.inc();
                        if a.missed > 0 {
                            stats.missed.add(a.missed);
                            stats.gaps.inc();
                            gap = Some((a.index, a.missed));
                        }
                        if check_rate && !p.said_rate && !p.timed {
                            let fresh = resumed || a.restarted;
                            pace = pace_of(&mut p.clock, a.index, now, fresh)
                                .map(|f| (f, p.stream.rate()));
                            p.timed = pace.is_some();
                        }
                        let (rounds, us) = p.stream.spotter().rounds();
                        if rounds != p.rounds {
                            p.rounds = rounds;
                            stats.round_us.record(us);
                        }
                    }
                    Err(reason) => stats.count_drop(reason),
                }
                if let Some((index, missed)) = gap {
                    if let Some(held) = self.gap_log.allow() {
                        warn!(
                            "performer {}: {missed} frames before frame {index} never came \
                             (counted as missed): sent faster than the daemon reads (replay \
                             --speed max), or lost on the network{}",
                            shown(&name),
                            held_note(held)
                        );
                    }
                }
                if let Some((measured, fps)) = pace {
                    self.check_pace(&name, measured, fps);
                }
                for e in out {
                    self.emit(&name, e);
                }
            }
            Work::Rate(name, fps) => {
                if !self.performers.contains_key(&name)
                    && !self.admit(&name, &format!("rate of {fps} fps"))
                {
                    return;
                }
                let Some(p) = self.performers.get_mut(&name) else {
                    return;
                };
                p.seen = Instant::now();
                p.said_rate = true;
                let mut out = Vec::new();
                if !p.stream.set_rate(Some(fps), &mut |e| out.push(e)) {
                    return;
                }
                info!(
                    "performer {} sends {fps} fps (the model {:.0} fps){}",
                    shown(&name),
                    1.0 / self.engine.frame_time,
                    if p.stream.resampled() {
                        ": resampled"
                    } else {
                        ""
                    }
                );
                for e in out {
                    self.emit(&name, e);
                }
            }
            Work::Scale(name, scale) => {
                if !self.performers.contains_key(&name)
                    && !self.admit(&name, &format!("position scale {scale}"))
                {
                    return;
                }
                let Some(p) = self.performers.get_mut(&name) else {
                    return;
                };
                p.seen = Instant::now();
                // Positions jump at a unit change: the movement in progress is decided before
                // it, and windows do not span it.
                let mut out = Vec::new();
                if !p.stream.set_position_scale(scale, &mut |e| out.push(e)) {
                    return;
                }
                info!("performer {}: positions scaled by {scale}", shown(&name));
                for e in out {
                    self.emit(&name, e);
                }
            }
            Work::Engine(new) => {
                self.engine = new;
                let names: Vec<Arc<str>> = self.performers.keys().cloned().collect();
                for name in names {
                    self.flush(&name);
                    let Some(p) = self.performers.get_mut(&name) else {
                        continue;
                    };
                    let declared = p.declared.take();
                    let (said_rate, timed) = (p.said_rate, p.timed);
                    *p = Performer::new(
                        &self.engine,
                        p.stream.rate(),
                        p.stream.feed().position_scale(),
                    );
                    (p.said_rate, p.timed) = (said_rate, timed);
                    if let Some(d) = declared {
                        // A fresh spotter: nothing is pending to decide.
                        let change = p.stream.skeleton(&d, &mut |_| {});
                        p.declared = Some(d);
                        self.report_skeleton(&name, change);
                    }
                }
            }
            Work::Shutdown => {}
        }
    }

    /// Logs (rate-limited) what a skeleton declaration lacks: a few channels, which read 0, or
    /// so many that the skeleton is refused and its frames are dropped (counted as
    /// `unusable_skeleton`).
    fn report_skeleton(&self, name: &str, change: crate::stream::SkeletonChange) {
        if let Some(u) = change.refused {
            if let Some(held) = self.missing_log.allow() {
                warn!(
                    "performer {} refused: {u}; its frames are dropped (counted as \
                     unusable_skeleton) until it declares a usable skeleton{}",
                    shown(name),
                    held_note(held)
                );
            }
        } else if let Some(missing) = change.newly_missing {
            if let Some(held) = self.missing_log.allow() {
                warn!(
                    "performer {} lacks {} of the model's channels; they read 0: {}{}",
                    shown(name),
                    missing.len(),
                    limit::cut(&missing.join(", ")),
                    held_note(held)
                );
            }
        }
    }
}

/// Events waiting for the events file or pipe before new ones are dropped (counted as
/// `events`): the file may be a pipe nobody reads.
const FILE_QUEUE: usize = 4096;

/// Fans events out: `/mocap/label` (non-blocking UDP) and the tap at once, the events file or
/// pipe through a queue of its own on another thread, so a slow or stuck reader of the file
/// never holds back the other outputs.
fn writer(
    rx: Receiver<EventRecord>,
    out: Box<dyn Write + Send>,
    osc_out: Option<(UdpSocket, SocketAddr)>,
    tap: Option<Sender<EventRecord>>,
    stats: Arc<Stats>,
) {
    let (file_tx, file_rx) = bounded::<String>(FILE_QUEUE);
    let fstats = stats.clone();
    let file = std::thread::Builder::new()
        .name("mw-events".into())
        .spawn(move || write_lines(file_rx, out, &fstats));
    let osc_log = LogLimit::new(Duration::from_secs(10));
    let file_log = LogLimit::new(Duration::from_secs(10));
    for r in rx {
        if let Some((s, to)) = &osc_out {
            let e = &r.event;
            let d = osc::encode_label(&r.performer, &e.label, e.start_frame, e.end_frame, e.score);
            if let Err(err) = s.send_to(&d, to) {
                stats.write_errors.inc();
                if let Some(held) = osc_log.allow() {
                    warn!(
                        "cannot send /mocap/label to {to}: {err} (counted){}",
                        held_note(held)
                    );
                }
            }
        }
        if file.is_ok() {
            if let Err(TrySendError::Full(_)) = file_tx.try_send(r.to_json().to_string()) {
                stats.events_dropped.inc();
                if let Some(held) = file_log.allow() {
                    warn!(
                        "the events file or pipe is not read fast enough: events dropped \
                         (counted){}",
                        held_note(held)
                    );
                }
            }
        }
        if let Some(t) = &tap {
            let _ = t.send(r);
        }
    }
    drop(file_tx);
    if let Ok(f) = file {
        let _ = f.join();
    }
}

fn write_lines(rx: Receiver<String>, mut out: Box<dyn Write + Send>, stats: &Stats) {
    let log = LogLimit::new(Duration::from_secs(10));
    for line in rx {
        if let Err(e) = writeln!(out, "{line}").and_then(|_| out.flush()) {
            stats.write_errors.inc();
            if let Some(held) = log.allow() {
                warn!("cannot write an event: {e} (counted){}", held_note(held));
            }
        }
    }
    let _ = out.flush();
}

/// Runs datagrams through the receiver's decoding and one worker's handling, in-process and
/// without threads or sockets (what the daemon's fuzz target drives); events are discarded.
/// Returns the counters.
#[doc(hidden)]
pub fn run_datagrams(engine: &Arc<Engine>, datagrams: &[&[u8]]) -> StatsSnapshot {
    run_datagrams_events(engine, datagrams, None).0
}

/// [`run_datagrams`] with performers sending at `input_fps` unless they say (as `serve
/// --input-fps`), keeping the events (each performer flushed at the end, as after an idle
/// timeout).
#[doc(hidden)]
pub fn run_datagrams_events(
    engine: &Arc<Engine>,
    datagrams: &[&[u8]],
    input_fps: Option<f32>,
) -> (StatsSnapshot, Vec<EventRecord>) {
    run_datagrams_scaled(engine, datagrams, input_fps, 1.0)
}

/// [`run_datagrams_events`] with performers' positions multiplied by `position_scale` unless
/// they say (as `serve --position-scale`).
#[doc(hidden)]
pub fn run_datagrams_scaled(
    engine: &Arc<Engine>,
    datagrams: &[&[u8]],
    input_fps: Option<f32>,
    position_scale: f32,
) -> (StatsSnapshot, Vec<EventRecord>) {
    let stats = Arc::new(Stats::default());
    let shared = Arc::new(Shared {
        max_performers: 4,
        live: AtomicUsize::new(0),
        idle_timeout: Duration::from_secs(30),
        flush_after: Duration::from_millis(400),
        input_fps,
        position_scale,
        check_rate: false,
        stop_at: OnceLock::new(),
        stop_deadline: OnceLock::new(),
    });
    let (tx, rx) = bounded::<Work>(64);
    let (ev_tx, ev_rx) = bounded::<EventRecord>(1024);
    let recv = Receiver_ {
        share: 16,
        allow: Vec::new(),
        shared: shared.clone(),
        stop_grace: Duration::ZERO,
        stop_budget: Duration::MAX,
        work: vec![tx],
        stats: stats.clone(),
        model: PathBuf::new(),
        loader: Arc::new(|p: &Path| anyhow::bail!("{}: no reloads here", p.display())),
        stats_every: None,
        watch: false,
        bad_log: LogLimit::new(Duration::from_secs(1)),
    };
    let mut worker = Worker::new(engine.clone(), ev_tx, &stats, &shared);
    let mut names = HashMap::new();
    let from = SocketAddr::from(([127, 0, 0, 1], 9));
    let mut events = Vec::new();
    for d in datagrams {
        recv.datagram(d, from, &mut names);
        while let Ok(m) = rx.try_recv() {
            worker.handle(m);
        }
        events.extend(ev_rx.try_iter());
    }
    // Far in the future: every performer is flushed and evicted, as after an idle timeout.
    worker.sweep(Instant::now() + Duration::from_secs(3600));
    events.extend(ev_rx.try_iter());
    (stats.snapshot(), events)
}

#[cfg(test)]
mod tests;
