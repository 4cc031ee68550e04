//! The command line: every command, flag and default, with an example each.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

const EXIT_CODES: &str = "\
Exit codes: 0 ok; 1 I/O or internal error; 2 bad command line; \
3 bad input file (trajectory, disturbance, model, run CSV, plan); \
4 refused value or command; 5 authentication failure (token, lease); \
6 rig unreachable; 7 run ended by a safety trip.";

/// fingerlab: the paper's soft-finger control method (An, Deng, Morohoshi,
/// Electronics 2024) on a digital twin: simulate, compare methods, identify hysteresis.
#[derive(Debug, Parser)]
#[command(name = "fingerlab", version, after_help = EXIT_CODES)]
pub struct Cli {
    /// The command.
    #[command(subcommand)]
    pub command: Command,
}

/// The commands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run one method on the digital twin and write every sample as CSV.
    #[command(after_help = "Example:\n  fingerlab sim --method proposed --reference staircase --seed 1 --out proposed.csv\n  \
        fingerlab sim --method rcf --disturbance none --noise-rad 0 --delay-samples 0 --out rcf_clean.csv")]
    Sim(SimArgs),
    /// Run several methods on the same seeds; write CSVs, a score summary and figures.
    #[command(after_help = "Scenarios (--scenario): fig09, fig10 (the Fig. 3 scheme simulated), \
        fig12, fig13, fig15, fig16, fig17 (each method under the disturbance), fig14 (fig13's command and pressure), \
        fig18 (all methods), disturbance (the twin's output disturbance), clean, \
        regulator-drift, regulator-offset, regulator-sticking (docs/MODEL.md §11).\n\n\
        Example:\n  fingerlab compare --methods all --seeds 5 --out out/compare\n  \
        fingerlab compare --scenario fig13 --out out/fig13\n  \
        fingerlab compare --methods proposed,c-rcf --reference sine --out out/sine")]
    Compare(CompareArgs),
    /// Drive the twin open loop with slow triangular pressure sweeps (for `identify`).
    #[command(after_help = "Example:\n  fingerlab sweep --out sweep.csv\n  fingerlab sweep --amplitudes-kpa 20,40,60 --ramp-s 30 --out sweep.csv")]
    Sweep(SweepArgs),
    /// Fit K_s and the hysteresis weights to a sweep run (docs/MODEL.md §9).
    #[command(after_help = "Example:\n  fingerlab identify --run sweep.csv --out model.json\n  \
        fingerlab sim --method proposed-inverse --model model.json --out identified.csv")]
    Identify(IdentifyArgs),
    /// Regenerate every table and figure of docs/RESULTS.md from the code (or check them).
    #[command(after_help = "The tables sit between `<!-- generated: ID -->` and `<!-- end: ID -->` lines of RESULTS.md; \
        everything else in the file is kept as written.\n\n\
        Example:\n  fingerlab report --out docs\n  fingerlab report --out docs --check")]
    Report(ReportArgs),
    /// List the rigs alive on the network, with their status.
    #[command(after_help = "Example:\n  fingerlab rigs --connect tcp/127.0.0.1:7447")]
    Rigs(RigsArgs),
    /// Show a rig's status: run, method, gains, safety, lease, loop timing.
    #[command(after_help = "Example:\n  fingerlab status twin\n  fingerlab status twin --json")]
    Status(RigArgs),
    /// Live angle, pressure and error of a rig (one line per sample when not on a terminal).
    #[command(after_help = "Example:\n  fingerlab watch twin\n  fingerlab watch twin --json --duration 10 > samples.jsonl")]
    Watch(WatchArgs),
    /// Install a reference trajectory on a rig (checked here first, with line and column).
    #[command(after_help = "Example:\n  fingerlab upload twin staircase\n  fingerlab upload twin my_reference.csv")]
    Upload(UploadArgs),
    /// Change any of a rig's gains, all or none.
    #[command(after_help = "Example:\n  fingerlab gains twin --kp -0.5 --lambda 3.5")]
    Gains(GainsArgs),
    /// Switch a rig's method (bumpless, also during a run).
    #[command(after_help = "Example:\n  fingerlab method twin proposed-inverse")]
    Method(MethodArgs),
    /// Start or stop a run.
    #[command(after_help = "Example:\n  fingerlab run twin start --label trial-1 --wait\n  fingerlab run twin stop")]
    Run(RunArgs),
    /// Emergency stop: command 0 kPa and the run stopped, now.
    #[command(after_help = "Example:\n  fingerlab estop twin")]
    Estop(RigArgs),
    /// Acquire, renew, release or take over a rig's control lease (take: an admin, or anyone on a rig without tokens); wait in line for it; extend or end a turn (admins).
    #[command(
        after_help = "Example:\n  fingerlab lease twin acquire\n  fingerlab lease twin queue --wait\n  FINGERLAB_TOKEN=... fingerlab lease twin take\n  FINGERLAB_TOKEN=... fingerlab lease twin extend --seconds 300"
    )]
    Lease(LeaseArgs),
    /// Book a rig for one person and a time window, or cancel a booking (admins).
    #[command(
        after_help = "Example:\n  FINGERLAB_TOKEN=... fingerlab book twin --for ada --from 2026-12-18T15:00:00Z --to 2026-12-18T15:30:00Z\n  FINGERLAB_TOKEN=... fingerlab book twin --for ada --from now --to 30m\n  FINGERLAB_TOKEN=... fingerlab book twin --cancel 3"
    )]
    Book(BookArgs),
    /// Read a rig's audit log: every command, accepted or refused, with who, how, from where and the result (admins).
    #[command(after_help = "Example:\n  FINGERLAB_TOKEN=... fingerlab audit twin --since 1h\n  fingerlab audit twin --since 30m --json")]
    Audit(AuditArgs),
    /// List a rig's recorded runs.
    #[command(after_help = "Example:\n  fingerlab runs twin --json")]
    Runs(RigArgs),
    /// Download one recorded run (samples.csv and manifest.json).
    #[command(after_help = "Example:\n  fingerlab fetch twin 20261212T110000Z-1 --out runs/\n  \
        fingerlab compare --methods none --runs runs/20261212T110000Z-1 --out cmp")]
    Fetch(FetchArgs),
    /// Run a plan (each reference x each method: set, run, wait, fetch) and write the comparison.
    #[command(after_help = "Example plan (plan.toml):\n  methods = [\"proposed\", \"c-rcf\"]\n  references = [\"staircase\"]\n  seed = 1\n\n\
        Example:\n  fingerlab experiment twin plan.toml --out out/experiment")]
    Experiment(ExperimentArgs),
    /// Convert a recorded run between its forms: run.mcap from samples.csv, manifest.json and events.jsonl, or back.
    #[command(after_help = "Lossless: --to mcap then --to csv gives the same samples.csv, byte for byte, and an equal manifest.\n\n\
        Example:\n  fingerlab export runs/20261212T110000Z-1 --to mcap\n  \
        fingerlab export runs/20261212T110000Z-1/run.mcap --to csv --out copy")]
    Export(ExportArgs),
    /// Play a recorded run (CSV or MCAP) on zenoh as a rig, or rerun it on the digital twin (--twin).
    #[command(after_help = "Without --twin the run goes out under the rig id <rig>-replay with the live rig's keys and payloads \
        (angle, pressure, events, state at 1 Hz, status, liveliness): `fingerlab rigs` lists it, `fingerlab watch twin-replay` shows it.\n\
        With --twin the run's reference (from its reference_rad column), method, gains, seed and twin parameters run on the twin \
        as `fingerlab sim` runs them; the twin's CSV, scores and figures beside the recording's go to --out.\n\n\
        Example:\n  fingerlab replay runs/20261212T110000Z-1 --speed 4\n  \
        fingerlab replay runs/20261212T110000Z-1/run.mcap --from 10 --to 20 --rig lab-demo\n  \
        fingerlab replay runs/20261212T110000Z-1 --twin --out out/rerun")]
    Replay(ReplayArgs),
    /// Print a shell completion script.
    #[command(after_help = "Example:\n  fingerlab completions bash > /etc/bash_completion.d/fingerlab")]
    Completions {
        /// The shell.
        shell: clap_complete::Shell,
    },
}

/// The reference and how long to run.
#[derive(Debug, Clone, Args)]
pub struct ReferenceArgs {
    /// A preset (staircase, sine, ramp) or a trajectory file: CSV with header
    /// `t_s,angle_rad`, or JSON `{"schema":1,"points":[{"t_s":..,"angle_rad":..}]}`.
    #[arg(long, value_name = "PRESET|FILE", default_value = "staircase")]
    pub reference: String,
    /// Run length in seconds [default: the trajectory's last time].
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub duration: Option<f64>,
}

/// The twin's parameters (docs/MODEL.md §7).
#[derive(Debug, Clone, Args)]
pub struct TwinArgs {
    /// Output disturbance: `default` (OU sigma 0.04 rad, tau 0.5 s, bound 0.3 rad),
    /// `none`, or a JSON file `{"ou":{"sigma_rad":..,"tau_s":..},"sinusoids":[..],"steps":[..],"bound_rad":..}`.
    #[arg(long, value_name = "default|none|FILE", default_value = "default")]
    pub disturbance: String,
    /// Measurement noise standard deviation (rad).
    #[arg(long, value_name = "X", default_value_t = 0.005, allow_negative_numbers = true)]
    pub noise_rad: f64,
    /// Frame delay of the measurement (samples).
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub delay_samples: usize,
    /// The twin's hysteresis gain K_s.
    #[arg(long, value_name = "X", default_value_t = 0.75, allow_negative_numbers = true)]
    pub twin_ks: f64,
    /// Pneumatic time constant tau_p (s).
    #[arg(long, value_name = "S", default_value_t = 0.1, allow_negative_numbers = true)]
    pub tau_p: f64,
    /// Give the twin an identified hysteresis model (MODEL.json) instead of the paper's density.
    #[arg(long, value_name = "MODEL.json")]
    pub twin_model: Option<PathBuf>,
    /// A faulty pressure regulator (docs/MODEL.md §7.2): its gain at t = 0 (1 = healthy).
    #[arg(long, value_name = "X", default_value_t = 1.0, allow_negative_numbers = true)]
    pub regulator_gain: f64,
    /// The regulator's gain drift per second: gain(t) = max(0, gain + drift t).
    #[arg(long, value_name = "X", default_value_t = 0.0, allow_negative_numbers = true)]
    pub regulator_drift_per_s: f64,
    /// The regulator's offset (kPa), added to the set-point.
    #[arg(long, value_name = "KPA", default_value_t = 0.0, allow_negative_numbers = true)]
    pub regulator_offset_kpa: f64,
    /// The regulator's dead band (kPa): a sticking valve holds until the set-point moves further.
    #[arg(long, value_name = "KPA", default_value_t = 0.0, allow_negative_numbers = true)]
    pub regulator_dead_band_kpa: f64,
}

/// The controller's design (Table 1 defaults; docs/MODEL.md §4 bounds).
#[derive(Debug, Clone, Args)]
pub struct ControlArgs {
    /// Sample period dt (s).
    #[arg(long, value_name = "S", default_value_t = 0.1, allow_negative_numbers = true)]
    pub dt: f64,
    /// K of B (eq. 30); K > 0. K cancels out of the command by the Bezout
    /// identity (eq. 32, docs/MODEL.md §3.2): it changes A and B, never u.
    #[arg(long, value_name = "X", allow_negative_numbers = true)]
    pub k: Option<f64>,
    /// lambda of K_F (eq. 15); lambda > 0.
    #[arg(long, value_name = "X", allow_negative_numbers = true)]
    pub lambda: Option<f64>,
    /// Kp (eq. 15); -1 < Kp < 0.
    #[arg(long, value_name = "X", allow_negative_numbers = true)]
    pub kp: Option<f64>,
    /// Kd (eq. 15); Kd >= 0.
    #[arg(long, value_name = "X", allow_negative_numbers = true)]
    pub kd: Option<f64>,
    /// The controller's K_s (eqs. 29, 31); K_s > 0 [default: 0.75, or the model's].
    #[arg(long, value_name = "X", allow_negative_numbers = true)]
    pub ks: Option<f64>,
    /// Use an identified hysteresis model (from `identify`) in the controller.
    #[arg(long, value_name = "MODEL.json")]
    pub model: Option<PathBuf>,
}

/// `fingerlab sim`.
#[derive(Debug, Clone, Args)]
pub struct SimArgs {
    /// Method id: rcf, c-rcf, c-pd-rcf, hs-c-pd-rcf, proposed, proposed-inverse.
    #[arg(long, value_name = "ID", default_value = "proposed")]
    pub method: String,
    /// Seed of the twin's random parts.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub seed: u64,
    /// Write the samples here; without it they go to standard output.
    #[arg(long, value_name = "FILE.csv")]
    pub out: Option<PathBuf>,
    /// Print the scores as JSON instead of a table (with --out).
    #[arg(long)]
    pub json: bool,
    /// Reference and run length.
    #[command(flatten, next_help_heading = "Reference")]
    pub reference: ReferenceArgs,
    /// Twin parameters.
    #[command(flatten, next_help_heading = "Digital twin")]
    pub twin: TwinArgs,
    /// Controller design.
    #[command(flatten, next_help_heading = "Controller")]
    pub control: ControlArgs,
}

/// The flags a scenario sets itself (`compare --scenario` refuses them; the
/// controller's flags stay free).
const SCENARIO_SETS: [&str; 14] = [
    "methods",
    "seeds",
    "reference",
    "duration",
    "disturbance",
    "noise_rad",
    "delay_samples",
    "twin_ks",
    "tau_p",
    "twin_model",
    "regulator_gain",
    "regulator_drift_per_s",
    "regulator_offset_kpa",
    "regulator_dead_band_kpa",
];

/// `fingerlab compare`.
#[derive(Debug, Clone, Args)]
pub struct CompareArgs {
    /// A named scenario with the paper's settings for one of its figures
    /// (fig09 ... fig18; docs/MODEL.md §11): methods, seeds, twin and reference
    /// come from it, and the figures are named after the paper's.
    #[arg(long, value_name = "ID", conflicts_with_all = SCENARIO_SETS)]
    pub scenario: Option<String>,
    /// `all`, `none`, or a comma-separated list of method ids to simulate.
    #[arg(long, value_name = "all|none|ID,ID..", default_value = "all")]
    pub methods: String,
    /// Recorded runs to score and plot beside the simulated ones: folders from
    /// `fingerlab fetch` or the recorder (samples.csv + manifest.json, or only
    /// run.mcap), run CSV files, or run MCAP files (.mcap), each scored alike.
    #[arg(long, value_name = "RUN", num_args = 1..)]
    pub runs: Vec<PathBuf>,
    /// Number of seeds (0..N) every method runs on.
    #[arg(long, value_name = "N", default_value_t = 5)]
    pub seeds: u64,
    /// Output folder (CSV per run, summary.md, summary.json, figures/).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Print the summary as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Reference and run length.
    #[command(flatten, next_help_heading = "Reference")]
    pub reference: ReferenceArgs,
    /// Twin parameters.
    #[command(flatten, next_help_heading = "Digital twin")]
    pub twin: TwinArgs,
    /// Controller design.
    #[command(flatten, next_help_heading = "Controller")]
    pub control: ControlArgs,
}

/// `fingerlab sweep`.
#[derive(Debug, Clone, Args)]
pub struct SweepArgs {
    /// Triangle amplitudes (kPa), comma-separated.
    #[arg(long, value_name = "KPA,..", value_delimiter = ',', default_value = "15,30,45,60", allow_negative_numbers = true)]
    pub amplitudes_kpa: Vec<f64>,
    /// Length of each up or down ramp (s).
    #[arg(long, value_name = "S", default_value_t = 20.0, allow_negative_numbers = true)]
    pub ramp_s: f64,
    /// Sample period (s).
    #[arg(long, value_name = "S", default_value_t = 0.1, allow_negative_numbers = true)]
    pub dt: f64,
    /// Seed of the twin's random parts.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub seed: u64,
    /// Write the samples here.
    #[arg(long, value_name = "FILE.csv")]
    pub out: PathBuf,
    /// Twin parameters.
    #[command(flatten, next_help_heading = "Digital twin")]
    pub twin: TwinArgs,
}

/// `fingerlab identify`.
#[derive(Debug, Clone, Args)]
pub struct IdentifyArgs {
    /// A run CSV with columns `command_kpa` and `angle_rad` (e.g. from `sweep`).
    #[arg(long, value_name = "FILE.csv")]
    pub run: PathBuf,
    /// Where to write the model.
    #[arg(long, value_name = "MODEL.json")]
    pub out: PathBuf,
    /// Number of thresholds n.
    #[arg(long, value_name = "N", default_value_t = 64)]
    pub thresholds: usize,
    /// Largest command-to-angle delay to try (samples).
    #[arg(long, value_name = "N", default_value_t = 5)]
    pub max_lag: usize,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

/// `fingerlab report`.
#[derive(Debug, Clone, Args)]
pub struct ReportArgs {
    /// The docs folder: RESULTS.md there is updated between its generated
    /// markers (created with every section if missing), figures go to figures/.
    #[arg(long, value_name = "DIR", default_value = "docs")]
    pub out: PathBuf,
    /// Change nothing: compare the tables in RESULTS.md with what the code
    /// gives, at the printed precision, and fail (exit 4) if any differs.
    #[arg(long)]
    pub check: bool,
    /// Write the tables only, no figures.
    #[arg(long)]
    pub no_figures: bool,
}

/// `fingerlab rigs`.
#[derive(Debug, Clone, Args)]
pub struct RigsArgs {
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// Connection.
    #[command(flatten, next_help_heading = "Connection")]
    pub remote: crate::remote::RemoteArgs,
}

/// `fingerlab status` and other commands that take only a rig.
#[derive(Debug, Clone, Args)]
pub struct RigArgs {
    /// Rig id.
    #[arg(default_value = "twin")]
    pub rig: String,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// Connection.
    #[command(flatten, next_help_heading = "Connection")]
    pub remote: crate::remote::RemoteArgs,
}

/// `fingerlab watch`.
#[derive(Debug, Clone, Args)]
pub struct WatchArgs {
    /// Rig id.
    #[arg(default_value = "twin")]
    pub rig: String,
    /// Stop after this many seconds [default: until interrupted].
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// One JSON object per sample.
    #[arg(long)]
    pub json: bool,
    /// Connection.
    #[command(flatten, next_help_heading = "Connection")]
    pub remote: crate::remote::RemoteArgs,
}

/// `fingerlab upload`.
#[derive(Debug, Clone, Args)]
pub struct UploadArgs {
    /// Rig id.
    pub rig: String,
    /// A preset (staircase, sine, ramp) or a trajectory file (CSV `t_s,angle_rad` or JSON).
    #[arg(value_name = "FILE|PRESET")]
    pub reference: String,
    /// Connection.
    #[command(flatten, next_help_heading = "Connection")]
    pub remote: crate::remote::RemoteArgs,
}

/// `fingerlab gains`.
#[derive(Debug, Clone, Args)]
pub struct GainsArgs {
    /// Rig id.
    pub rig: String,
    /// K (eq. 30); K > 0.
    #[arg(long, allow_negative_numbers = true)]
    pub k: Option<f64>,
    /// lambda (eq. 15); lambda > 0.
    #[arg(long, allow_negative_numbers = true)]
    pub lambda: Option<f64>,
    /// Kp (eq. 15); -1 < Kp < 0.
    #[arg(long, allow_negative_numbers = true)]
    pub kp: Option<f64>,
    /// Kd (eq. 15); Kd >= 0.
    #[arg(long, allow_negative_numbers = true)]
    pub kd: Option<f64>,
    /// K_s (eqs. 29, 31); K_s > 0.
    #[arg(long, allow_negative_numbers = true)]
    pub ks: Option<f64>,
    /// Connection.
    #[command(flatten, next_help_heading = "Connection")]
    pub remote: crate::remote::RemoteArgs,
}

/// `fingerlab method`.
#[derive(Debug, Clone, Args)]
pub struct MethodArgs {
    /// Rig id.
    pub rig: String,
    /// Method id: rcf, c-rcf, c-pd-rcf, hs-c-pd-rcf, proposed, proposed-inverse.
    pub method: String,
    /// Connection.
    #[command(flatten, next_help_heading = "Connection")]
    pub remote: crate::remote::RemoteArgs,
}

/// `fingerlab run`.
#[derive(Debug, Clone, Args)]
pub struct RunArgs {
    /// Rig id.
    pub rig: String,
    /// `start` or `stop`.
    #[arg(value_parser = ["start", "stop"])]
    pub action: String,
    /// Run label.
    #[arg(long)]
    pub label: Option<String>,
    /// Twin seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run length (s) [default: the reference's].
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Wait until the run ends and report how.
    #[arg(long)]
    pub wait: bool,
    /// Connection.
    #[command(flatten, next_help_heading = "Connection")]
    pub remote: crate::remote::RemoteArgs,
}

/// `fingerlab lease`.
#[derive(Debug, Clone, Args)]
pub struct LeaseArgs {
    /// Rig id.
    pub rig: String,
    /// What to do: take, keep or give up the lease; `queue` waits in line
    /// (`leave` leaves it); `extend` and `end` change the current turn (admins).
    #[arg(value_parser = ["acquire", "renew", "release", "take", "queue", "leave", "extend", "end"])]
    pub action: String,
    /// With `queue`: stay in line (asking again every `--every` s, which keeps the place) until the lease is yours,
    /// printing a line each time the place changes, then how long the turn lasts and how soon it lapses without news.
    #[arg(long)]
    pub wait: bool,
    /// With `queue --wait`: how often to ask (s); well below the rig's lease timeout.
    #[arg(long, default_value_t = 2.0, value_name = "S")]
    pub every: f64,
    /// With `queue --wait`: give up after this long (s).
    #[arg(long, value_name = "S")]
    pub max_wait: Option<f64>,
    /// With `extend`: how much longer the turn lasts (whole seconds).
    #[arg(long, value_name = "S")]
    pub seconds: Option<u32>,
    /// Connection.
    #[command(flatten, next_help_heading = "Connection")]
    pub remote: crate::remote::RemoteArgs,
}

/// `fingerlab book`.
#[derive(Debug, Clone, Args)]
pub struct BookArgs {
    /// Rig id.
    pub rig: String,
    /// Whom the rig is booked for: a token's configured name.
    #[arg(long = "for", value_name = "NAME", required_unless_present = "cancel")]
    pub for_name: Option<String>,
    /// From: an RFC 3339 time (2026-12-18T15:00:00Z), a UTC time of day (`15:00Z`: the next one), `now`, or a span from now (`10m`).
    #[arg(long, value_name = "TIME", requires = "for_name")]
    pub from: Option<String>,
    /// Until: an RFC 3339 time, a UTC time of day (the next one after `--from`), or a span after `--from` (`30m`, `1h`).
    #[arg(long, value_name = "TIME", requires = "for_name")]
    pub to: Option<String>,
    /// Cancel this booking (its number, from `fingerlab status` or the booking's reply).
    #[arg(long, value_name = "ID", conflicts_with_all = ["for_name", "from", "to"])]
    pub cancel: Option<u64>,
    /// Connection.
    #[command(flatten, next_help_heading = "Connection")]
    pub remote: crate::remote::RemoteArgs,
}

/// `fingerlab audit`.
#[derive(Debug, Clone, Args)]
pub struct AuditArgs {
    /// Rig id.
    #[arg(default_value = "twin")]
    pub rig: String,
    /// Only the lines of this last span (`90s`, `30m`, `1h`, `2days`); default: the whole log.
    #[arg(long, value_name = "SPAN")]
    pub since: Option<String>,
    /// At most this many lines, the newest.
    #[arg(long, default_value_t = 10_000)]
    pub limit: usize,
    /// Print the lines as JSON (one array).
    #[arg(long)]
    pub json: bool,
    /// Connection.
    #[command(flatten, next_help_heading = "Connection")]
    pub remote: crate::remote::RemoteArgs,
}

/// `fingerlab fetch`.
#[derive(Debug, Clone, Args)]
pub struct FetchArgs {
    /// Rig id.
    pub rig: String,
    /// Run id (from `fingerlab runs`).
    pub run: String,
    /// Folder to write `<run>/samples.csv` and `<run>/manifest.json` into.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Connection.
    #[command(flatten, next_help_heading = "Connection")]
    pub remote: crate::remote::RemoteArgs,
}

/// `fingerlab experiment`.
#[derive(Debug, Clone, Args)]
pub struct ExperimentArgs {
    /// Rig id.
    pub rig: String,
    /// The plan: `methods = [..]`, `references = [..]`, optional `seed`, `label`, `duration_s`.
    #[arg(value_name = "PLAN.toml")]
    pub plan: PathBuf,
    /// Output folder (runs/, summary.md, summary.json, figures/).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// Connection.
    #[command(flatten, next_help_heading = "Connection")]
    pub remote: crate::remote::RemoteArgs,
}

/// The forms of a recorded run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ExportFormat {
    /// `run.mcap` (Foxglove, Lichtblick, any MCAP reader).
    Mcap,
    /// `samples.csv`, `manifest.json`, `events.jsonl`.
    Csv,
}

/// `fingerlab export`.
#[derive(Debug, Clone, Args)]
pub struct ExportArgs {
    /// The run: a folder (samples.csv + manifest.json + events.jsonl, and/or run.mcap) or a .mcap file.
    #[arg(value_name = "RUN")]
    pub run: PathBuf,
    /// The form to write.
    #[arg(long, value_enum, value_name = "mcap|csv")]
    pub to: ExportFormat,
    /// Folder to write into [default: the run's own folder].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Overwrite files that exist.
    #[arg(long)]
    pub force: bool,
}

/// `fingerlab replay`.
#[derive(Debug, Clone, Args)]
pub struct ReplayArgs {
    /// The run: a folder (samples.csv + manifest.json + events.jsonl, or only run.mcap) or a .mcap file.
    #[arg(value_name = "RUN")]
    pub run: PathBuf,
    /// Pace: 1 is the recorded pace, N is N times faster (0.5: half as fast).
    #[arg(long, value_name = "X", default_value_t = 1.0, allow_negative_numbers = true, conflicts_with = "twin")]
    pub speed: f64,
    /// Start at this run time (s) [default: the first sample].
    #[arg(long, value_name = "S", allow_negative_numbers = true, conflicts_with = "twin")]
    pub from: Option<f64>,
    /// End at this run time (s), included [default: the last sample].
    #[arg(long, value_name = "S", allow_negative_numbers = true, conflicts_with = "twin")]
    pub to: Option<f64>,
    /// The rig id to publish under [default: the manifest's rig with `-replay`, e.g. twin-replay].
    #[arg(long, value_name = "ID", conflicts_with = "twin")]
    pub rig: Option<String>,
    /// Instead of publishing: rerun the recorded run on the digital twin and compare the two.
    #[arg(long)]
    pub twin: bool,
    /// With --twin: output folder (twin.csv, summary.md, summary.json, runs/, figures/) [default: RUN/twin, or NAME-twin beside a NAME.mcap].
    #[arg(long, value_name = "DIR", requires = "twin")]
    pub out: Option<PathBuf>,
    /// Print the summary (with --twin: the scores) as JSON.
    #[arg(long)]
    pub json: bool,
    /// Connection.
    #[command(flatten, next_help_heading = "Connection")]
    pub remote: crate::remote::RemoteArgs,
}
