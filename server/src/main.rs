//! `fingerlab-server`: run one rig. With no arguments: the rig `twin` on the
//! digital twin measured through the synthetic camera (a camera process the
//! server starts: `fingerlab-server camera`), zenoh peer on
//! tcp/127.0.0.1:7447, HTTP and dashboard on 127.0.0.1:8080, loop at 30 Hz.

use std::path::PathBuf;

use clap::{Parser, Subcommand};
use fingerlab_server::config::{ServerConfig, ZenohMode};
use fingerlab_server::server::Server;

/// The fingerlab rig server.
#[derive(Debug, Parser)]
#[command(
    name = "fingerlab-server",
    version,
    after_help = "Defaults are those of deploy/twin.toml; flags override the config file.\n\nExamples:\n  \
        fingerlab-server\n  fingerlab-server --config deploy/twin.toml --rate-hz 100\n  \
        fingerlab-server --rig bench-2 --listen tcp/127.0.0.1:7450 --data-dir /var/lib/fingerlab\n  \
        fingerlab-server hash-token 'my secret token'\n  \
        fingerlab-server lab-certs --out certs --rig finger1 --rig finger2 --client ada --san 10.0.0.1"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Sub>,
    /// TOML configuration (every field optional; see deploy/twin.toml).
    #[arg(long, env = "FINGERLAB_CONFIG", value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// Rig id (the <rig> in fingerlab/<rig>/...).
    #[arg(long, env = "FINGERLAB_RIG")]
    rig: Option<String>,
    /// zenoh endpoint to listen on (repeat for more); replaces the config's.
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// zenoh endpoint to connect to (repeat for more); replaces the config's.
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// zenoh mode: peer or client.
    #[arg(long, value_name = "MODE", value_parser = ["peer", "client"])]
    mode: Option<String>,
    /// Loop rate (Hz), up to 1000.
    #[arg(long, env = "FINGERLAB_RATE_HZ", value_name = "HZ")]
    rate_hz: Option<f64>,
    /// Where runs are recorded.
    #[arg(long, env = "FINGERLAB_DATA_DIR", value_name = "DIR")]
    data_dir: Option<PathBuf>,
}

#[derive(Debug, Subcommand)]
enum Sub {
    /// Run the camera process (what the server starts with camera.spawn = true;
    /// the same as the `fingerlab-camera` binary).
    Camera(fingerlab_camera::process::CameraArgs),
    /// Print the SHA-256 of a token, for the [[tokens]] table of the config.
    HashToken {
        /// The token.
        token: String,
    },
    /// Make a test lab's CA, a certificate and key per router, rig, client and
    /// viewer, and the router's zenoh config naming them (docs/DEPLOY.md).
    LabCerts(fingerlab_server::lab_certs::LabCertsArgs),
    /// Run the lab gateway: one HTTP(S) entry point (API, stream, dashboard
    /// with the lab page) for every rig the zenoh network reaches; no backend
    /// (docs/DEPLOY.md).
    Gateway {
        /// TOML configuration: [zenoh], [http], [gateway] (see deploy/gateway.toml).
        #[arg(long, env = "FINGERLAB_GATEWAY_CONFIG", value_name = "FILE.toml")]
        config: Option<PathBuf>,
        /// zenoh endpoint of the lab router (repeat for more); replaces the config's.
        #[arg(long, value_name = "ENDPOINT")]
        connect: Vec<String>,
        /// HTTP address to listen on (host:port); replaces the config's.
        #[arg(long, value_name = "ADDR")]
        listen: Option<String>,
    },
}

fn main() {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()))
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match &cli.command {
        Some(Sub::HashToken { token }) => {
            println!("{}", fingerlab_server::auth::hash_token(token));
            return;
        }
        Some(Sub::LabCerts(args)) => match fingerlab_server::lab_certs::run(args) {
            Ok(files) => {
                for f in files {
                    println!("{}", f.display());
                }
                return;
            }
            Err(e) => {
                eprintln!("fingerlab-server: error: {e:#}");
                std::process::exit(1);
            }
        },
        Some(Sub::Gateway { config, connect, listen }) => {
            if let Err(e) = gateway(config.as_deref(), connect, listen.as_deref()) {
                eprintln!("fingerlab-server gateway: error: {e:#}");
                std::process::exit(1);
            }
            return;
        }
        Some(Sub::Camera(args)) => {
            if let Err(e) = fingerlab_camera::process::run_until_signalled(args) {
                eprintln!("fingerlab-camera: error: {e:#}");
                std::process::exit(1);
            }
            return;
        }
        None => {}
    }
    if let Err(e) = run(cli) {
        eprintln!("fingerlab-server: error: {e:#}");
        std::process::exit(1);
    }
}

fn gateway(config: Option<&std::path::Path>, connect: &[String], listen: Option<&str>) -> anyhow::Result<()> {
    use fingerlab_server::gateway::{Gateway, GatewayConfig};
    let mut cfg = match config {
        Some(path) => GatewayConfig::load(path)?,
        None => GatewayConfig::default(),
    };
    if !connect.is_empty() {
        cfg.zenoh.connect = connect.to_vec();
    }
    if let Some(l) = listen {
        cfg.http.listen = l.to_string();
    }
    let signals = signal_hook::iterator::Signals::new([signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM])?;
    let gw = Gateway::start(cfg)?;
    for line in &gw.banner {
        println!("{line}");
    }
    println!("ready");
    use std::io::Write;
    let _ = std::io::stdout().flush();
    let mut signals = signals;
    if let Some(sig) = signals.forever().next() {
        println!("signal {sig}: closing");
    }
    gw.shutdown();
    println!("stopped");
    Ok(())
}

fn run(cli: Cli) -> anyhow::Result<()> {
    let mut cfg = match &cli.config {
        Some(path) => ServerConfig::load(path)?,
        None => ServerConfig::default(),
    };
    if let Some(r) = cli.rig {
        cfg.rig = r;
    }
    if !cli.listen.is_empty() {
        cfg.zenoh.listen = cli.listen;
    }
    if !cli.connect.is_empty() {
        cfg.zenoh.connect = cli.connect;
    }
    if let Some(m) = cli.mode {
        cfg.zenoh.mode = if m == "client" { ZenohMode::Client } else { ZenohMode::Peer };
    }
    if let Some(r) = cli.rate_hz {
        cfg.rate_hz = r;
    }
    if let Some(d) = cli.data_dir {
        cfg.data_dir = d;
    }
    let signals = signal_hook::iterator::Signals::new([signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM])?;
    let server = Server::start(cfg)?;
    for line in &server.banner {
        println!("{line}");
    }
    println!("ready");
    use std::io::Write;
    let _ = std::io::stdout().flush();
    let mut signals = signals;
    if let Some(sig) = signals.forever().next() {
        println!("signal {sig}: venting to 0 kPa and closing the recording");
    }
    server.shutdown();
    println!("stopped");
    Ok(())
}
