// Live and comparison plots with uPlot: fixed-length ring windows fed from
// the stream, redrawn at most once per animation frame so the tab keeps up
// whatever the loop rate, and as wide as their panel (they follow the
// window's size). uPlot builds its own DOM with text and sets styles
// through the CSSOM, which the server's Content-Security-Policy allows.

import uPlot from "uplot";
import "uplot/dist/uPlot.min.css";

export interface SeriesSpec {
  label: string;
  stroke: string;
  dash?: number[];
}

/** The plot's width: its container's, whatever the window (never wider, so nothing sticks out). */
const widthOf = (el: HTMLElement) => Math.max(120, el.clientWidth);

/** Keeps a plot as wide as its container. */
function follow(el: HTMLElement, plot: uPlot, height: number): ResizeObserver {
  const ro = new ResizeObserver(() => {
    if (widthOf(el) !== plot.width) plot.setSize({ width: widthOf(el), height });
  });
  ro.observe(el);
  return ro;
}

export class LivePlot {
  readonly plot: uPlot;
  readonly data: (number | null)[][];
  private dirty = false;

  constructor(el: HTMLElement, title: string, yLabel: string, series: SeriesSpec[], private capacity: number) {
    this.data = [[], ...series.map(() => [])];
    const height = 200;
    this.plot = new uPlot(
      {
        title,
        width: widthOf(el),
        height,
        scales: { x: { time: false } },
        axes: [{ label: "t (s)" }, { label: yLabel }],
        series: [{ label: "t (s)" }, ...series.map((s) => ({ label: s.label, stroke: s.stroke, dash: s.dash, width: 1.5, spanGaps: false }))],
        legend: { live: false },
      },
      this.data as uPlot.AlignedData,
      el,
    );
    follow(el, this.plot, height);
  }

  push(x: number[], ys: (number | null)[][]): void {
    this.data[0].push(...x);
    ys.forEach((y, i) => this.data[i + 1].push(...y));
    const extra = this.data[0].length - this.capacity;
    if (extra > 0) for (const d of this.data) d.splice(0, extra);
    if (!this.dirty) {
      this.dirty = true;
      requestAnimationFrame(() => {
        this.dirty = false;
        this.plot.setData(this.data as uPlot.AlignedData);
      });
    }
  }
}

const PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf"];

/** One run's error over time, for [`ComparePlot`]. */
export interface RunError {
  label: string;
  t: number[];
  e: number[];
}

/** Errors of several runs on one plot (the paper's Fig. 18), drawn anew for each comparison. */
export class ComparePlot {
  private plot: uPlot | null = null;
  private ro: ResizeObserver | null = null;

  constructor(private el: HTMLElement) {}

  show(runs: RunError[]): void {
    this.ro?.disconnect();
    this.plot?.destroy();
    this.plot = null;
    this.el.replaceChildren();
    if (runs.length === 0) return;
    // align on the union of times (runs of one reference share them)
    const t = [...new Set(runs.flatMap((r) => r.t))].sort((a, b) => a - b);
    const index = new Map(t.map((v, i) => [v, i]));
    const cols = runs.map((r) => {
      const col: (number | null)[] = new Array(t.length).fill(null);
      r.t.forEach((v, i) => {
        const at = index.get(v);
        if (at !== undefined) col[at] = r.e[i];
      });
      return col;
    });
    const height = 260;
    this.plot = new uPlot(
      {
        title: "Tracking error of the selected runs",
        width: widthOf(this.el),
        height,
        scales: { x: { time: false } },
        axes: [{ label: "t (s)" }, { label: "error (rad)" }],
        series: [{ label: "t (s)" }, ...runs.map((r, i) => ({ label: r.label, stroke: PALETTE[i % PALETTE.length], width: 1.5, spanGaps: true }))],
      },
      [t, ...cols] as uPlot.AlignedData,
      this.el,
    );
    this.ro = follow(this.el, this.plot, height);
  }
}
