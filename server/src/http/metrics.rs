//! `GET /metrics` in the Prometheus text format (docs/ARCHITECTURE.md, HTTP interface):
//! the loop's wake-up lateness histogram, deadline misses, dropped samples,
//! safety trips, clients, and the serial link's counters.

use std::fmt::Write as _;
use std::sync::atomic::Ordering;

use super::App;

/// Upper bounds of the lateness buckets (s).
const BUCKETS_S: [f64; 14] = [5e-6, 1e-5, 2e-5, 5e-5, 1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3, 1e-2, 2e-2, 5e-2, 1e-1];

fn metric(out: &mut String, name: &str, kind: &str, help: &str, value: impl std::fmt::Display) {
    let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} {kind}\n{name} {value}");
}

/// The whole page.
pub fn render(app: &App) -> String {
    let mut out = String::with_capacity(4096);
    let h = &app.shared.lateness;
    // the histogram: cumulative counts from the lock-free buckets (lower edges, within 3.2 %)
    let buckets = h.buckets();
    let name = "fingerlab_loop_lateness_seconds";
    let _ = writeln!(out, "# HELP {name} Wake-up lateness of the control loop after each deadline.\n# TYPE {name} histogram");
    for le in BUCKETS_S {
        let n: u64 = buckets.iter().filter(|(v, _)| (*v as f64) * 1e-6 <= le).map(|(_, c)| c).sum();
        let _ = writeln!(out, "{name}_bucket{{le=\"{le}\"}} {n}");
    }
    let count: u64 = buckets.iter().map(|(_, c)| c).sum();
    let sum: f64 = buckets.iter().map(|(v, c)| *v as f64 * 1e-6 * *c as f64).sum();
    let _ = writeln!(out, "{name}_bucket{{le=\"+Inf\"}} {count}\n{name}_sum {sum}\n{name}_count {count}");

    let s = &app.shared;
    let status = app.handler.status();
    metric(&mut out, "fingerlab_loop_steps_total", "counter", "Loop steps since start.", s.steps.load(Ordering::Relaxed));
    metric(&mut out, "fingerlab_loop_deadline_misses_total", "counter", "Deadlines missed by more than one period.", s.deadline_misses.load(Ordering::Relaxed));
    metric(&mut out, "fingerlab_loop_lateness_max_seconds", "gauge", "Largest wake-up lateness since start.", h.max() as f64 * 1e-6);
    metric(&mut out, "fingerlab_loop_rate_hz", "gauge", "Loop rate.", app.config.rate_hz);
    metric(
        &mut out,
        "fingerlab_telemetry_dropped_total",
        "counter",
        "Samples the telemetry publisher could not take.",
        s.telemetry_dropped.load(Ordering::Relaxed),
    );
    metric(&mut out, "fingerlab_recorder_dropped_total", "counter", "Samples the recorder could not take.", s.recorder_dropped.load(Ordering::Relaxed));
    metric(&mut out, "fingerlab_events_dropped_total", "counter", "Loop events that could not be queued.", s.events_dropped.load(Ordering::Relaxed));
    metric(&mut out, "fingerlab_safety_trips_total", "counter", "Safety trips (estop, watchdogs) since start.", status.state.safety.trips);
    metric(&mut out, "fingerlab_safety_tripped", "gauge", "1 while the safe state holds.", u8::from(status.state.safety.state == "tripped"));
    metric(&mut out, "fingerlab_run_active", "gauge", "1 while a run is active.", u8::from(status.state.run.active));
    metric(&mut out, "fingerlab_uptime_seconds", "gauge", "Seconds since the server started.", status.uptime_s);
    if let Some(l) = &status.link {
        // the serial link (firmware/PROTOCOL.md): the counters of status.link
        for (name, help, v) in [
            ("frames_sent", "Frames written to the board.", l.frames_sent),
            ("frames_received", "Valid frames received from the board.", l.frames_received),
            ("bad_checksum", "Frames from the board with a wrong checksum.", l.bad_checksum),
            ("bad_frames", "Chunks from the board that were no frames.", l.bad_frames),
            ("bad_bytes", "Bytes from the board thrown away as garbage.", l.bad_bytes),
            ("timeouts", "Commands whose reply did not come in time.", l.timeouts),
            ("board_errors", "ERROR replies from the board.", l.board_errors),
            ("reconnects", "Times the device was opened again.", l.reconnects),
            ("dropped", "Frames not sent.", l.dropped),
        ] {
            metric(&mut out, &format!("fingerlab_link_{name}_total"), "counter", help, v);
        }
        metric(&mut out, "fingerlab_link_connected", "gauge", "1 while the board's device is open.", u8::from(l.connected));
    }
    let hub = &app.hub;
    metric(&mut out, "fingerlab_http_stream_clients", "gauge", "WebSocket stream clients connected now.", hub.clients.load(Ordering::Relaxed));
    metric(
        &mut out,
        "fingerlab_http_stream_connections_total",
        "counter",
        "WebSocket stream connections since start.",
        hub.connections.load(Ordering::Relaxed),
    );
    metric(
        &mut out,
        "fingerlab_http_stream_dropped_samples_total",
        "counter",
        "Samples dropped for stream clients that fell behind (their queue was full).",
        hub.dropped.load(Ordering::Relaxed),
    );
    out
}
