//! The remote commands: operate a rig over zenoh (`rigs`, `status`, `watch`,
//! `upload`, `gains`, `method`, `run`, `estop`, `runs`, `fetch`).

use std::io::{IsTerminal, Write};
use std::path::Path;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use fingerlab_control::{GainUpdate, Gains, Trajectory};
use fingerlab_proto::{Command, Keys};
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::{Value, json};
use zenoh::Wait;

use crate::cli::{FetchArgs, GainsArgs, MethodArgs, RigArgs, RigsArgs, RunArgs, UploadArgs, WatchArgs};
use crate::failure::{Exit, Failure, read_text, write_file};
use crate::remote::{Remote, rig};

fn print_json(v: &Value) {
    println!("{}", serde_json::to_string_pretty(v).unwrap_or_default());
}

fn spinner(message: String) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new_spinner();
    if let Ok(style) = ProgressStyle::with_template("{spinner} {msg} {elapsed}") {
        bar.set_style(style);
    }
    bar.set_message(message);
    bar.enable_steady_tick(Duration::from_millis(100));
    bar
}

/// The gains a status reports.
pub(crate) fn gains_of(status: &Value) -> Result<Gains, Failure> {
    let g = &status["gains"];
    let f = |k: &str| g[k].as_f64().ok_or_else(|| Failure::new(Exit::Internal, "rig.bad_reply", format!("status has no gains.{k}")));
    Gains::new(f("k")?, f("lambda")?, f("kp")?, f("kd")?, f("k_s")?).map_err(|e| Failure::new(Exit::Internal, "rig.bad_reply", e.to_string()))
}

fn one_line_status(rig: &str, s: &Value) -> String {
    let run = if s["run"]["active"] == true { format!("running {}", s["run"]["run_id"].as_str().unwrap_or("?")) } else { "idle".to_string() };
    let lease = s["lease"]["description"].as_str().map(|h| format!(", control: {h}")).unwrap_or_default();
    let safety = match s["safety"]["state"].as_str() {
        Some("ok") => "safe: ok".to_string(),
        _ => format!("safety TRIPPED ({})", s["safety"]["code"].as_str().unwrap_or("?")),
    };
    format!("{rig}: {} backend, {run}, method {}, {safety}{lease}", s["backend"].as_str().unwrap_or("?"), s["method"].as_str().unwrap_or("?"))
}

/// `fingerlab rigs`.
pub fn rigs(args: &RigsArgs) -> Result<(), Failure> {
    let remote = Remote::connect(&args.remote)?;
    let mut out = vec![];
    for id in remote.rigs()? {
        let status = remote.status(&rig(&id)?).ok();
        out.push((id, status));
    }
    if args.json {
        print_json(&Value::Array(out.iter().map(|(id, s)| json!({"rig": id, "status": s})).collect()));
    } else if out.is_empty() {
        println!("no rigs alive via {}", args.remote.connect);
    } else {
        for (id, s) in &out {
            println!("{}", s.as_ref().map(|s| one_line_status(id, s)).unwrap_or_else(|| format!("{id}: alive, no status reply")));
        }
    }
    Ok(())
}

/// `fingerlab status`.
pub fn status(args: &RigArgs) -> Result<(), Failure> {
    let remote = Remote::connect(&args.remote)?;
    let s = remote.status(&rig(&args.rig)?)?;
    if args.json {
        print_json(&s);
        return Ok(());
    }
    println!("{}", one_line_status(&args.rig, &s));
    let g = &s["gains"];
    println!("gains: K {} lambda {} Kp {} Kd {} K_s {}", g["k"], g["lambda"], g["kp"], g["kd"], g["k_s"]);
    println!("reference: {} points, {} s, up to {} rad", s["reference"]["points"], s["reference"]["duration_s"], s["reference"]["max_angle_rad"]);
    if let Some(reason) = s["safety"]["reason"].as_str() {
        println!("safety: {reason}");
    }
    let t = &s["timing"];
    println!(
        "loop: {} Hz, {} steps, {} deadline misses, lateness p99 {} us, dropped {} telemetry / {} recorder",
        t["rate_hz"], t["steps"], t["deadline_misses"], t["lateness_p99_us"], t["telemetry_dropped"], t["recorder_dropped"]
    );
    println!("server {} up {:.0} s", s["version"].as_str().unwrap_or("?"), s["uptime_s"].as_f64().unwrap_or(0.0));
    Ok(())
}

/// `fingerlab watch`: one line per sample (angle joined with pressure by `seq`).
pub fn watch(args: &WatchArgs) -> Result<(), Failure> {
    let remote = Remote::connect(&args.remote)?;
    let keys = rig(&args.rig)?;
    let (tx, rx) = mpsc::channel::<(bool, Value)>();
    let angle_key = keys.angle();
    let session = remote
        .session
        .as_ref()
        .ok_or_else(|| Failure::refused("watch.needs_zenoh", "watch streams over zenoh (--connect); over HTTP open ws://HOST/api/v1/stream (docs/HTTP.md)"))?;
    let sub = session
        .declare_subscriber(format!("{}/*", keys.angle().trim_end_matches("/angle")))
        .callback(move |sample| {
            let key = sample.key_expr().as_str();
            let is_angle = key == angle_key;
            if is_angle || key.ends_with("/pressure") {
                if let Ok(v) = serde_json::from_slice::<Value>(&sample.payload().to_bytes()) {
                    let _ = tx.send((is_angle, v));
                }
            }
        })
        .wait()
        .map_err(|e| Failure::new(Exit::Unreachable, "rig.unreachable", e.to_string()))?;
    let tty = std::io::stdout().is_terminal() && !args.json;
    let end = args.duration.map(|d| Instant::now() + Duration::from_secs_f64(d.max(0.0)));
    let mut pending: Option<Value> = None;
    let mut stdout = std::io::stdout().lock();
    let mut last_draw = Instant::now() - Duration::from_secs(1);
    loop {
        let left = end.map(|e| e.saturating_duration_since(Instant::now())).unwrap_or(Duration::from_secs(3600));
        if left.is_zero() {
            break;
        }
        let Ok((is_angle, v)) = rx.recv_timeout(left.min(Duration::from_secs(5))) else {
            if end.is_some_and(|e| Instant::now() >= e) {
                break;
            }
            continue;
        };
        if is_angle {
            pending = Some(v);
            continue;
        }
        let Some(a) = pending.take().filter(|a| a["seq"] == v["seq"]) else { continue };
        let line = if args.json {
            json!({"seq": a["seq"], "t_s": a["t_s"], "run": a["run"], "reference_rad": a["reference_rad"], "angle_rad": a["angle_rad"],
                   "error_rad": a["error_rad"], "command_kpa": v["command_kpa"], "pressure_kpa": v["pressure_kpa"]})
            .to_string()
        } else {
            let f = |x: &Value| x.as_f64().map(|x| format!("{x:8.4}")).unwrap_or_else(|| "       -".into());
            format!(
                "seq {} t {:9.3} s  r {} rad  y {} rad  e {} rad  u {} kPa  p {} kPa",
                a["seq"],
                a["t_s"].as_f64().unwrap_or(0.0),
                f(&a["reference_rad"]),
                f(&a["angle_rad"]),
                f(&a["error_rad"]),
                f(&v["command_kpa"]),
                f(&v["pressure_kpa"])
            )
        };
        if tty {
            // a compact updating view: one line redrawn at most 20 times a second
            if last_draw.elapsed() >= Duration::from_millis(50) {
                let _ = write!(stdout, "\r\x1b[2K{line}");
                let _ = stdout.flush();
                last_draw = Instant::now();
            }
        } else if writeln!(stdout, "{line}").is_err() {
            break;
        }
    }
    if tty {
        let _ = writeln!(stdout);
    }
    drop(sub);
    Ok(())
}

/// `fingerlab upload`: checked here first (line and column), then sent.
pub fn upload(args: &UploadArgs) -> Result<(), Failure> {
    let remote = Remote::connect(&args.remote)?;
    let keys = rig(&args.rig)?;
    let limit = gains_of(&remote.status(&keys)?)?.reference_limit();
    let (payload, points) = reference_payload(&args.reference, limit)?;
    let bar = spinner(format!("uploading {points} points to {}", args.rig));
    let reply = remote.command(&keys, Command::Reference, payload);
    bar.finish_and_clear();
    let data = reply?;
    println!("{}: reference installed, {} points, {} s, up to {} rad", args.rig, data["points"], data["duration_s"], data["max_angle_rad"]);
    Ok(())
}

/// A preset or file as a reference payload, validated against `limit` first.
pub fn reference_payload(reference: &str, limit: f64) -> Result<(Vec<u8>, usize), Failure> {
    if let Some(t) = Trajectory::preset(reference) {
        return Ok((fingerlab_proto::trajectory::to_json(&t).into_bytes(), t.len()));
    }
    let path = Path::new(reference);
    if !path.exists() {
        return Err(Failure::refused(
            "reference.unknown",
            format!("'{reference}' is neither a preset ({}) nor an existing file", Trajectory::PRESETS.join(", ")),
        ));
    }
    let text = read_text(path)?;
    let t = fingerlab_proto::trajectory::parse(&text, limit).map_err(|e| Failure::bad_file(path, e.code(), &e))?;
    Ok((text.into_bytes(), t.len()))
}

/// `fingerlab gains`.
pub fn gains(args: &GainsArgs) -> Result<(), Failure> {
    let update = GainUpdate { k: args.k, lambda: args.lambda, kp: args.kp, kd: args.kd, k_s: args.ks };
    if update == GainUpdate::default() {
        return Err(Failure::refused("gains.empty", "give at least one of --k, --lambda, --kp, --kd, --ks"));
    }
    // the bounds of control.md section 4, checked before anything is sent
    update.apply(&Gains::default()).map_err(|e| Failure::refused(e.code(), format!("--{}: {e}", if e.field() == "k_s" { "ks" } else { e.field() })))?;
    let remote = Remote::connect(&args.remote)?;
    let mut payload = serde_json::to_value(update).unwrap_or_default();
    payload["schema"] = json!(1);
    if let Some(m) = payload.as_object_mut() {
        m.retain(|_, v| !v.is_null());
    }
    let g = remote.command(&rig(&args.rig)?, Command::Gains, payload.to_string().into_bytes())?;
    println!("{}: gains K {} lambda {} Kp {} Kd {} K_s {}", args.rig, g["k"], g["lambda"], g["kp"], g["kd"], g["k_s"]);
    Ok(())
}

/// `fingerlab method`.
pub fn method(args: &MethodArgs) -> Result<(), Failure> {
    let m = crate::setup::method(&args.method)?;
    let remote = Remote::connect(&args.remote)?;
    remote.command(&rig(&args.rig)?, Command::Method, json!({"schema": 1, "method": m}).to_string().into_bytes())?;
    println!("{}: method {m}", args.rig);
    Ok(())
}

/// Waits until the run `run_id` is no longer active; returns its manifest.
pub fn wait_for_run(remote: &Remote, keys: &Keys, run_id: &str, limit: Duration) -> Result<Value, Failure> {
    let deadline = Instant::now() + limit;
    loop {
        let s = remote.status(keys)?;
        let active_same = s["run"]["active"] == true && s["run"]["run_id"] == run_id;
        if !active_same {
            // the manifest is closed by the recorder just after the run ends
            for _ in 0..100 {
                let m = remote.query(&keys.run(run_id), None, false)?;
                if m["status"] != "running" {
                    return Ok(m);
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            return remote.query(&keys.run(run_id), None, false);
        }
        if Instant::now() > deadline {
            return Err(Failure::new(Exit::Internal, "run.wait_timeout", format!("run {run_id} still active after {} s", limit.as_secs())));
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Starts a run; returns the reply data.
pub fn start_run(remote: &Remote, keys: &Keys, label: Option<&str>, seed: Option<u64>, duration: Option<f64>) -> Result<Value, Failure> {
    let mut p = json!({"schema": 1, "action": "start"});
    if let Some(l) = label {
        p["label"] = json!(l);
    }
    if let Some(s) = seed {
        p["seed"] = json!(s);
    }
    if let Some(d) = duration {
        p["duration_s"] = json!(d);
    }
    remote.command(keys, Command::Run, p.to_string().into_bytes())
}

/// Maps how a run ended to the command's result.
pub fn run_outcome(m: &Value) -> Result<(), Failure> {
    match m["status"].as_str() {
        Some("tripped") => Err(Failure::new(
            Exit::Tripped,
            m["stop_code"].as_str().unwrap_or("safety.trip"),
            format!("run {} ended by a safety trip after {} samples", m["run_id"].as_str().unwrap_or("?"), m["samples"]),
        )),
        _ => Ok(()),
    }
}

/// `fingerlab run`.
pub fn run(args: &RunArgs) -> Result<(), Failure> {
    let remote = Remote::connect(&args.remote)?;
    let keys = rig(&args.rig)?;
    if args.action == "stop" {
        remote.command(&keys, Command::Run, br#"{"schema":1,"action":"stop"}"#.to_vec())?;
        println!("{}: run stopped", args.rig);
        return Ok(());
    }
    let d = start_run(&remote, &keys, args.label.as_deref(), args.seed, args.duration)?;
    let run_id = d["run_id"].as_str().unwrap_or_default().to_string();
    println!("{}: run {run_id} started ({} samples)", args.rig, d["planned_samples"]);
    if args.wait {
        let m = wait_for_run(&remote, &keys, &run_id, Duration::from_secs(86_400 + 60))?;
        println!("{}: run {run_id} {} with {} samples", args.rig, m["status"].as_str().unwrap_or("?"), m["samples"]);
        run_outcome(&m)?;
    }
    Ok(())
}

/// `fingerlab estop`.
pub fn estop(args: &RigArgs) -> Result<(), Failure> {
    let remote = Remote::connect(&args.remote)?;
    remote.command(&rig(&args.rig)?, Command::Estop, br#"{"schema":1}"#.to_vec())?;
    println!("{}: EMERGENCY STOP sent: command 0 kPa, run stopped", args.rig);
    Ok(())
}

/// `fingerlab runs`.
pub fn runs(args: &RigArgs) -> Result<(), Failure> {
    let remote = Remote::connect(&args.remote)?;
    let list = remote.query(&rig(&args.rig)?.runs(), None, false)?;
    if args.json {
        print_json(&list);
        return Ok(());
    }
    let runs = list.as_array().cloned().unwrap_or_default();
    if runs.is_empty() {
        println!("{}: no runs recorded", args.rig);
    }
    for r in runs {
        println!(
            "{}  {:<18} {:<11} {:>7} samples  {}",
            r["run_id"].as_str().unwrap_or("?"),
            r["method"].as_str().unwrap_or("?"),
            r["status"].as_str().unwrap_or("?"),
            r["samples"],
            r["label"].as_str().unwrap_or("")
        );
    }
    Ok(())
}

/// Downloads one run into `<out>/<run_id>/`; returns that folder.
pub fn fetch_run(remote: &Remote, keys: &Keys, run_id: &str, out: &Path) -> Result<std::path::PathBuf, Failure> {
    let manifest = remote.query(&keys.run(run_id), None, false)?;
    let bar = spinner(format!("fetching {} samples of {run_id}", manifest["samples"]));
    let csv = remote.get_raw(&keys.run_samples(run_id), None, false);
    bar.finish_and_clear();
    let csv = csv?;
    if csv.first() == Some(&b'{') {
        // a refusal comes back as JSON
        let v: Value = serde_json::from_slice(&csv).unwrap_or_default();
        return Err(Failure::refused(v["code"].as_str().unwrap_or("runs.error"), v["message"].as_str().unwrap_or("refused").to_string()));
    }
    let dir = out.join(run_id);
    write_file(&dir.join("samples.csv"), &csv)?;
    write_file(&dir.join("manifest.json"), serde_json::to_string_pretty(&manifest).unwrap_or_default())?;
    Ok(dir)
}

/// `fingerlab fetch`.
pub fn fetch(args: &FetchArgs) -> Result<(), Failure> {
    let remote = Remote::connect(&args.remote)?;
    let dir = fetch_run(&remote, &rig(&args.rig)?, &args.run, &args.out)?;
    println!("{}: run {} written to {}", args.rig, args.run, dir.display());
    Ok(())
}
