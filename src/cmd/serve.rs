//! `motionwarp serve`: the daemon — label live OSC motion frames.

use anyhow::Context;
use motionwarp::daemon::{self, EventsOut, ServeConfig};
use std::net::{SocketAddr, ToSocketAddrs};
use std::path::PathBuf;
use std::time::Duration;
use tracing::info;

/// Arguments of `motionwarp serve`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Model file (from `motionwarp train`).
    #[arg(long, default_value = "models/default.json")]
    pub model: PathBuf,
    /// UDP address to listen on. Only loopback unless you say otherwise here
    /// (for example 0.0.0.0:9000 to take frames from the network); port 0 picks a free port.
    #[arg(long, default_value = "127.0.0.1:9000")]
    pub listen: SocketAddr,
    /// Where to write events, one JSON object per line (`-`: standard output).
    #[arg(long, default_value = "-")]
    pub events: String,
    /// Also send every event as `/mocap/label` to HOST:PORT (Max, TouchDesigner…).
    #[arg(long)]
    pub osc_out: Option<String>,
    /// CPU worker threads (performers are spread over them); default: cores, at most 4.
    #[arg(long)]
    pub workers: Option<usize>,
    /// Reload the model when its file changes (SIGHUP always reloads).
    #[arg(long)]
    pub watch: bool,
    /// Most performers alive at once; a new name beyond it takes the place of one silent over
    /// a second, or is refused (counted as performers_refused).
    #[arg(long, default_value_t = 64)]
    pub max_performers: usize,
    /// Seconds of silence after which a performer is forgotten (its pending gesture is
    /// decided first; counted as evicted).
    #[arg(long, default_value_t = 30.0)]
    pub idle_timeout: f64,
    /// Only take datagrams from these source blocks (CIDR, comma-separated: 10.0.0.0/24,::1);
    /// others are counted as not_allowed and dropped. Default: any source.
    #[arg(long, value_delimiter = ',')]
    pub allow: Vec<daemon::Cidr>,
    /// Seconds between counter log lines (0: never).
    #[arg(long, default_value_t = 10.0)]
    pub stats_interval: f64,
    /// Frames per second performers send at (default: the model's rate); other rates are
    /// resampled to the model's, events keep the sender's frame numbers. A performer's
    /// `/mocap/rate` overrides it.
    #[arg(long, value_name = "F")]
    pub input_fps: Option<f32>,
    /// Position units of the performers (a performer's `/mocap/scale` overrides them).
    #[command(flatten)]
    pub units: super::rate::UnitArgs,
    /// How each performer's stream is cut (shared with `demo` and `eval --stream`).
    #[command(flatten)]
    pub spot: super::spot_args::SpotArgs,
}

/// Logs to stderr; `RUST_LOG` overrides the default level `info`.
pub fn init_logging() {
    init_logging_at("info");
}

/// Logs to stderr at warnings only (unless `RUST_LOG` says otherwise): for the demo, whose
/// output is its own table.
pub fn init_logging_quiet() {
    init_logging_at("warn");
}

fn init_logging_at(level: &str) {
    use std::io::IsTerminal;
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(level));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_target(false)
        .try_init();
}

pub fn run(args: Args) -> anyhow::Result<()> {
    init_logging();
    // Window lengths are prototype lengths times these: bounded like the prototypes.
    if let Some(s) = args
        .spot
        .scales
        .iter()
        .find(|s| !(s.is_finite() && **s > 0.0 && **s <= 4.0))
    {
        anyhow::bail!("--scales {s}: each scale must be above 0 and at most 4");
    }
    anyhow::ensure!(
        args.idle_timeout.is_finite() && args.idle_timeout > 0.0 && args.idle_timeout <= 1e6,
        "--idle-timeout {}: expected a positive number of seconds",
        args.idle_timeout
    );
    if let Some(f) = args.input_fps {
        anyhow::ensure!(
            f > 0.0 && f <= motionwarp::osc::MAX_RATE,
            "--input-fps {f}: expected frames per second above 0 and at most {}",
            motionwarp::osc::MAX_RATE
        );
    }
    anyhow::ensure!(
        args.max_performers >= 1,
        "--max-performers must be at least 1"
    );
    let osc_out = match &args.osc_out {
        Some(s) => Some(
            s.to_socket_addrs()
                .with_context(|| format!("--osc-out {s}: not a HOST:PORT"))?
                .next()
                .with_context(|| format!("--osc-out {s}: resolves to no address"))?,
        ),
        None => None,
    };
    let mut cfg = ServeConfig::new(
        args.model.clone(),
        daemon::spotting_loader(args.spot.spotting()),
    );
    cfg.listen = args.listen;
    cfg.events = match args.events.as_str() {
        "-" => EventsOut::Stdout,
        p => EventsOut::File(PathBuf::from(p)),
    };
    cfg.osc_out = osc_out;
    if let Some(w) = args.workers {
        cfg.workers = w.max(1);
    }
    cfg.watch = args.watch;
    cfg.max_performers = args.max_performers;
    cfg.idle_timeout = Duration::from_secs_f64(args.idle_timeout);
    cfg.allow = args.allow.clone();
    cfg.input_fps = args.input_fps;
    cfg.position_scale = match args.units.position_unit {
        // Only the unit needs the model's: read it once here (a reload keeps the scale).
        Some(_) => args
            .units
            .scale(&motionwarp::model::Model::load(&args.model)?)?,
        None => args.units.scale_without_model()?,
    };
    cfg.stats_every =
        (args.stats_interval > 0.0).then(|| Duration::from_secs_f64(args.stats_interval));

    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    // Signal handlers exist before the ready line, so a supervisor (or a test) that signals
    // right after it never meets the default handler.
    let _guard = rt.enter();
    let mut signals = Signals::new()?;
    let handle = daemon::spawn(cfg)?;
    rt.block_on(async {
        loop {
            match signals.next().await {
                Sig::Stop(name) => {
                    info!("{name}: finishing the windows in flight and flushing the events");
                    break;
                }
                Sig::Reload => {
                    info!("SIGHUP: reloading the model");
                    handle.reload();
                }
            }
        }
    });
    let snap = handle.shutdown();
    snap.log();
    info!("motionwarp serve stopped");
    Ok(())
}

enum Sig {
    Stop(&'static str),
    Reload,
}

#[cfg(unix)]
struct Signals {
    term: tokio::signal::unix::Signal,
    int: tokio::signal::unix::Signal,
    hup: tokio::signal::unix::Signal,
}

#[cfg(unix)]
impl Signals {
    fn new() -> std::io::Result<Self> {
        use tokio::signal::unix::{signal, SignalKind};
        Ok(Signals {
            term: signal(SignalKind::terminate())?,
            int: signal(SignalKind::interrupt())?,
            hup: signal(SignalKind::hangup())?,
        })
    }

    async fn next(&mut self) -> Sig {
        tokio::select! {
            _ = self.term.recv() => Sig::Stop("SIGTERM"),
            _ = self.int.recv() => Sig::Stop("SIGINT"),
            _ = self.hup.recv() => Sig::Reload,
        }
    }
}

#[cfg(not(unix))]
struct Signals;

#[cfg(not(unix))]
impl Signals {
    fn new() -> std::io::Result<Self> {
        Ok(Signals)
    }

    async fn next(&mut self) -> Sig {
        let _ = tokio::signal::ctrl_c().await;
        Sig::Stop("Ctrl-C")
    }
}
