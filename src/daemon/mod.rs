//! *I/O*: the daemon's thin layer around the pure engine — UDP/OSC in, label events out.
//!
//! Threads: one receiver (a current-thread tokio runtime: the UDP socket, control messages,
//! the model-file watch, periodic counters), `workers` CPU threads that own the performers
//! (sharded by a hash of the performer name, so one performer's frames stay in order on one
//! thread), and one writer that serialises events to the events file and `/mocap/label`.
//! Frames pass receiver → worker over bounded crossbeam channels; a full channel drops the frame
//! and counts it (`overload`) rather than stalling the socket.
//!
//! The engine is reached only through [`Engine`]: a model's raw channel names and a factory of
//! per-performer [`Spotter`]s, so the daemon serves any [`crate::recognizer::WindowClassifier`].

mod limit;
pub mod replay;
mod stats;

pub use stats::{Stats, StatsSnapshot};

use crate::osc;
use crate::recognizer::{Event, Recognizer, WindowClassifier};
use crate::stream::Feed;
use anyhow::Context;
use crossbeam_channel::{bounded, Receiver, Sender, TrySendError};
use limit::{held_note, shown, LogLimit};
use std::collections::HashMap;
use std::hash::{Hash, Hasher};
use std::io::Write;
use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, SystemTime};
use tracing::{info, warn};

/// A per-performer spotter as the daemon drives it (object-safe view of a [`Recognizer`]).
pub trait Spotter: Send {
    /// See [`Recognizer::push_indexed`].
    fn push_indexed(&mut self, frame: &[f32], index: i64) -> Option<Event>;
    /// See [`Recognizer::flush`] (call until `None`).
    fn flush(&mut self) -> Option<Event>;
    /// See [`Recognizer::reset`].
    fn reset(&mut self);
    /// Classification rounds run so far and the duration of the last one in µs.
    fn rounds(&self) -> (u64, u32);
}

impl<C: WindowClassifier + Send> Spotter for Recognizer<C> {
    fn push_indexed(&mut self, frame: &[f32], index: i64) -> Option<Event> {
        Recognizer::push_indexed(self, frame, index)
    }
    fn flush(&mut self) -> Option<Event> {
        Recognizer::flush(self)
    }
    fn reset(&mut self) {
        Recognizer::reset(self)
    }
    fn rounds(&self) -> (u64, u32) {
        (Recognizer::rounds(self), self.last_round_us())
    }
}

impl Spotter for crate::segment::Segmenter {
    fn push_indexed(&mut self, frame: &[f32], index: i64) -> Option<Event> {
        crate::segment::Segmenter::push_indexed(self, frame, index)
    }
    fn flush(&mut self) -> Option<Event> {
        crate::segment::Segmenter::flush(self)
    }
    fn reset(&mut self) {
        crate::segment::Segmenter::reset(self)
    }
    fn rounds(&self) -> (u64, u32) {
        crate::segment::Segmenter::rounds(self)
    }
}

/// How the daemon cuts each performer's stream into candidates.
#[derive(Clone, Debug, PartialEq)]
pub enum Spotting {
    /// Sliding windows ([`Recognizer`]): gestures may follow each other without rest.
    Windows(crate::recognizer::RecognizerConfig),
    /// Whole movements between rests ([`crate::segment::Segmenter`]).
    Segments(crate::segment::SegmentConfig),
}

fn make_spotter(model: &crate::model::Model, how: &Spotting) -> Result<Box<dyn Spotter>, String> {
    Ok(match how {
        Spotting::Windows(c) => Box::new(Recognizer::new(model, c)?),
        Spotting::Segments(c) => Box::new(crate::segment::Segmenter::new(model, c)?),
    })
}

/// Makes one spotter per performer. The recognisers share one copy of the model's
/// prototypes ([`Recognizer::another`]), so many performers do not each fill the cache
/// with their own.
fn spotter_factory(
    model: Arc<crate::model::Model>,
    how: Spotting,
) -> Result<Box<dyn Fn() -> Box<dyn Spotter> + Send + Sync>, String> {
    Ok(match &how {
        Spotting::Windows(c) => {
            let template = Recognizer::new(&model, c)?;
            Box::new(move || Box::new(template.another()) as Box<dyn Spotter>)
        }
        Spotting::Segments(_) => {
            // Fail here, once, rather than in a worker for every new performer.
            make_spotter(&model, &how)?;
            Box::new(move || make_spotter(&model, &how).expect("validated at load"))
        }
    })
}

/// A loaded model as the daemon sees it.
pub struct Engine {
    /// The raw channel names (`Joint.Channel`) the model takes, in its order.
    pub channels: Vec<String>,
    /// Builds a fresh spotter for one performer.
    pub make: Box<dyn Fn() -> Box<dyn Spotter> + Send + Sync>,
    /// What was loaded, for logs (file name, classes…).
    pub description: String,
}

/// Loads an [`Engine`] from a model file (the daemon calls it at start and on every reload).
pub type Loader = Arc<dyn Fn(&Path) -> anyhow::Result<Engine> + Send + Sync>;

/// The loader of real model files: [`crate::model::Model::load`] (which validates), one
/// [`Recognizer`] per performer with `config`.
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
        let make = spotter_factory(Arc::new(model), how.clone())
            .map_err(|e| anyhow::anyhow!("{}: unusable model: {e}", path.display()))?;
        Ok(Engine {
            channels,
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
}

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
        }
    }
}

enum Control {
    Shutdown,
    Reload,
}

enum Work {
    Skeleton(Arc<str>, Vec<String>),
    Frame(Arc<str>, Option<i64>, Vec<f32>),
    Engine(Arc<Engine>),
    Shutdown,
}

/// A running daemon.
pub struct Handle {
    addr: SocketAddr,
    control: tokio::sync::mpsc::UnboundedSender<Control>,
    threads: Vec<JoinHandle<()>>,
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

    /// Stops receiving, finishes the windows in flight, flushes the events and waits for every
    /// thread. Returns the final counters.
    pub fn shutdown(self) -> StatsSnapshot {
        let _ = self.control.send(Control::Shutdown);
        for t in self.threads {
            let _ = t.join();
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

/// Loads the model, binds the socket and starts the threads; returns once listening.
pub fn spawn(cfg: ServeConfig) -> anyhow::Result<Handle> {
    let engine = Arc::new(
        load_guarded(&cfg.loader, &cfg.model)
            .with_context(|| format!("loading the model {}", cfg.model.display()))?,
    );
    let socket = UdpSocket::bind(cfg.listen)
        .with_context(|| format!("binding UDP {} (is another daemon running?)", cfg.listen))?;
    socket.set_nonblocking(true)?;
    let addr = socket.local_addr()?;
    let stats = Arc::new(Stats::default());

    let mut out: Box<dyn Write + Send> = match &cfg.events {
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
            Some((s, to))
        }
        None => None,
    };

    let (ev_tx, ev_rx) = bounded::<EventRecord>(4096);
    let mut threads = Vec::new();
    let tap = cfg.tap.clone();
    let wstats = stats.clone();
    threads.push(
        std::thread::Builder::new()
            .name("mw-writer".into())
            .spawn(move || writer(ev_rx, &mut out, osc_out, tap, &wstats))?,
    );

    let mut work_txs = Vec::new();
    for w in 0..cfg.workers.max(1) {
        let (tx, rx) = bounded::<Work>(cfg.queue.max(16));
        let (engine, ev_tx, stats) = (engine.clone(), ev_tx.clone(), stats.clone());
        threads.push(
            std::thread::Builder::new()
                .name(format!("mw-worker-{w}"))
                .spawn(move || worker(rx, engine, ev_tx, &stats))?,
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
        stats,
    })
}

#[allow(non_camel_case_types)]
struct Receiver_ {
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
        let mut names: HashMap<String, Arc<str>> = HashMap::new();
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
        // Datagrams already queued in the socket were sent before the stop: take them.
        while let Ok((n, from)) = socket.try_recv_from(&mut buf) {
            self.datagram(&buf[..n], from, &mut names);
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

    fn datagram(&self, d: &[u8], from: SocketAddr, names: &mut HashMap<String, Arc<str>>) {
        self.stats.packets.inc();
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
                    let n: Arc<str> = Arc::from(input.performer());
                    names.insert(input.performer().to_string(), n.clone());
                    n
                }
            };
            let w = &self.work[shard(&name, self.work.len())];
            let msg = match input {
                osc::Input::Skeleton { channels, .. } => Work::Skeleton(name, channels),
                osc::Input::Frame { index, values, .. } => {
                    self.stats.frames.inc();
                    Work::Frame(name, index, values)
                }
            };
            match w.try_send(msg) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) => {
                    self.stats.overload.inc();
                }
                Err(TrySendError::Disconnected(_)) => {}
            }
        }
    }
}

struct Performer {
    feed: Feed,
    spotter: Box<dyn Spotter>,
    declared: Option<Vec<String>>,
    rounds: u64,
}

impl Performer {
    fn new(engine: &Engine) -> Self {
        Performer {
            feed: Feed::new(&engine.channels),
            spotter: (engine.make)(),
            declared: None,
            rounds: 0,
        }
    }
}

fn worker(rx: Receiver<Work>, mut engine: Arc<Engine>, events: Sender<EventRecord>, stats: &Stats) {
    let mut performers: HashMap<Arc<str>, Performer> = HashMap::new();
    // A burst of new names must not become a burst of log lines.
    let new_log = LogLimit::new(Duration::from_secs(1));
    let missing_log = LogLimit::new(Duration::from_secs(1));
    let emit = |p: &Arc<str>, e: Event| {
        stats.events.inc();
        let _ = events.send(EventRecord {
            performer: p.clone(),
            event: e,
        });
    };
    for msg in rx {
        match msg {
            Work::Skeleton(name, channels) => {
                let p = performers.entry(name.clone()).or_insert_with(|| {
                    if let Some(held) = new_log.allow() {
                        info!(
                            "new performer {} (skeleton of {} channels){}",
                            shown(&name),
                            channels.len(),
                            held_note(held)
                        );
                    }
                    stats.performers.inc();
                    Performer::new(&engine)
                });
                let change = p.feed.skeleton(&channels);
                if let Some(missing) = change.newly_missing {
                    if let Some(held) = missing_log.allow() {
                        warn!(
                            "performer {} lacks {} of the model's channels; they read 0: {}{}",
                            shown(&name),
                            missing.len(),
                            limit::cut(&missing.join(", ")),
                            held_note(held)
                        );
                    }
                }
                if change.changed {
                    while let Some(e) = p.spotter.flush() {
                        emit(&name, e);
                    }
                    p.spotter.reset();
                }
                p.declared = Some(channels);
            }
            Work::Frame(name, index, values) => {
                if !performers.contains_key(&name) {
                    // A fresh feed takes only frames of the model's width: refuse the rest
                    // before anything is built for a name that may never send a usable frame.
                    if values.len() != engine.channels.len() {
                        stats.count_drop(crate::stream::DropReason::NoSkeleton);
                        continue;
                    }
                    if let Some(held) = new_log.allow() {
                        info!(
                            "new performer {} (frames before any skeleton){}",
                            shown(&name),
                            held_note(held)
                        );
                    }
                    stats.performers.inc();
                    performers.insert(name.clone(), Performer::new(&engine));
                }
                let Some(p) = performers.get_mut(&name) else {
                    continue;
                };
                match p.feed.frame(index, &values) {
                    Ok(a) => {
                        stats.frames_taken.inc();
                        if a.restarted {
                            while let Some(e) = p.spotter.flush() {
                                emit(&name, e);
                            }
                            p.spotter.reset();
                        }
                        let ev = p.spotter.push_indexed(a.values, a.index);
                        let (rounds, us) = p.spotter.rounds();
                        if rounds != p.rounds {
                            p.rounds = rounds;
                            stats.round_us.record(us);
                        }
                        if let Some(e) = ev {
                            emit(&name, e);
                        }
                    }
                    Err(reason) => stats.count_drop(reason),
                }
            }
            Work::Engine(new) => {
                engine = new;
                for (name, p) in performers.iter_mut() {
                    while let Some(e) = p.spotter.flush() {
                        emit(name, e);
                    }
                    let declared = p.declared.take();
                    *p = Performer::new(&engine);
                    if let Some(d) = declared {
                        let _ = p.feed.skeleton(&d);
                        p.declared = Some(d);
                    }
                }
            }
            Work::Shutdown => break,
        }
    }
    for (name, p) in performers.iter_mut() {
        while let Some(e) = p.spotter.flush() {
            emit(name, e);
        }
    }
}

fn writer(
    rx: Receiver<EventRecord>,
    out: &mut dyn Write,
    osc_out: Option<(UdpSocket, SocketAddr)>,
    tap: Option<Sender<EventRecord>>,
    stats: &Stats,
) {
    for r in rx {
        let line = r.to_json().to_string();
        if let Err(e) = writeln!(out, "{line}").and_then(|_| out.flush()) {
            if stats.write_errors.inc() == 0 {
                warn!("cannot write an event: {e}");
            }
        }
        if let Some((s, to)) = &osc_out {
            let e = &r.event;
            let d = osc::encode_label(&r.performer, &e.label, e.start_frame, e.end_frame, e.score);
            if let Err(err) = s.send_to(&d, to) {
                if stats.write_errors.inc() == 0 {
                    warn!("cannot send /mocap/label to {to}: {err}");
                }
            }
        }
        if let Some(t) = &tap {
            let _ = t.send(r);
        }
    }
    let _ = out.flush();
}

#[cfg(test)]
mod tests;
