// The live view: reference and angle, command and pressure, and error over
// the last WINDOW_S seconds at the rate the page asked the stream for, the
// newest values, and what reached the page (samples, gaps, drops).

import { byId, fmt, setText } from "../dom";
import { LivePlot } from "../plots";
import type { TelemetryColumns } from "../types";

/** Seconds of telemetry the live plots hold. */
export const WINDOW_S = 20;

export class LiveView {
  readonly angle: LivePlot;
  readonly pressure: LivePlot;
  readonly error: LivePlot;
  /** Per plotted sample: its loop step and its run (null outside a run), the same window as the plots. */
  readonly seq: number[] = [];
  readonly run: (number | null)[] = [];
  /** Samples received since the page opened. */
  received = 0;
  /** The newest loop step received, -1 before the first. */
  lastSeq = -1;
  /** Loop steps the server dropped for this page (it fell behind). */
  dropped = 0;
  /** Loop steps missing between consecutive frames (the stream decimates by `every`: only other gaps count). */
  gaps = 0;
  /** The stream's decimation: every `every`-th loop step is sent. */
  every = 1;

  constructor(private capacity: number) {
    this.angle = new LivePlot(byId("plot-angle"), "Reference and angle", "rad", [
      { label: "reference", stroke: "#888", dash: [6, 4] },
      { label: "angle (measured)", stroke: "#1f77b4" },
      { label: "twin true angle", stroke: "#2ca02c" },
    ], capacity);
    this.pressure = new LivePlot(byId("plot-pressure"), "Command and pressure", "kPa", [
      { label: "command", stroke: "#d62728" },
      { label: "measured pressure", stroke: "#9467bd" },
    ], capacity);
    this.error = new LivePlot(byId("plot-error"), "Tracking error", "rad", [{ label: "error r - y", stroke: "#ff7f0e" }], capacity);
  }

  /** A new stream (after a reconnect the steps in between are not gaps of this stream). */
  connected(rateHz: number, every: number): void {
    this.every = every;
    this.lastSeq = -1;
    setText("rate", String(rateHz));
  }

  telemetry(m: TelemetryColumns & { dropped: number }): void {
    const n = m.seq.length;
    if (n > 0) {
      if (this.lastSeq >= 0) this.gaps += Math.max(0, m.seq[0] - this.lastSeq - this.every);
      for (let i = 1; i < n; i++) this.gaps += Math.max(0, m.seq[i] - m.seq[i - 1] - this.every);
      this.lastSeq = m.seq[n - 1];
    }
    this.received += n;
    this.dropped += m.dropped;
    const t = m.t_s;
    this.angle.push(t, [m.reference_rad, m.angle_rad, m.true_angle_rad]);
    this.pressure.push(t, [m.command_kpa, m.pressure_kpa]);
    this.error.push(t, [m.error_rad]);
    this.seq.push(...m.seq);
    this.run.push(...m.run);
    const extra = this.seq.length - this.capacity;
    if (extra > 0) {
      this.seq.splice(0, extra);
      this.run.splice(0, extra);
    }
    if (n > 0) {
      const last = n - 1;
      setText("angle-now", fmt(m.angle_rad[last], 3, "rad"));
      setText("truth-now", fmt(m.true_angle_rad[last], 3, "rad"));
      setText("ref-now", fmt(m.reference_rad[last], 3, "rad"));
      setText("cmd-now", fmt(m.command_kpa[last], 3, "kPa"));
    }
    setText("samples", String(this.received));
    setText("dropped", String(this.dropped));
    byId("gaps").textContent = String(this.gaps);
  }
}
