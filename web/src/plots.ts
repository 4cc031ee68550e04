// Live and comparison plots with uPlot: fixed-length ring windows fed from
// the stream, redrawn at most once per animation frame so the tab keeps up
// whatever the loop rate.

import uPlot from "uplot";
import "uplot/dist/uPlot.min.css";

export interface SeriesSpec {
  label: string;
  stroke: string;
  dash?: number[];
}

export class LivePlot {
  readonly plot: uPlot;
  readonly data: (number | null)[][];
  private dirty = false;

  constructor(el: HTMLElement, title: string, yLabel: string, series: SeriesSpec[], private capacity: number) {
    this.data = [[], ...series.map(() => [])];
    this.plot = new uPlot(
      {
        title,
        width: Math.max(320, el.clientWidth || 640),
        height: 200,
        scales: { x: { time: false } },
        axes: [{ label: "t (s)" }, { label: yLabel }],
        series: [{ label: "t (s)" }, ...series.map((s) => ({ label: s.label, stroke: s.stroke, dash: s.dash, width: 1.5, spanGaps: false }))],
        legend: { live: false },
      },
      this.data as uPlot.AlignedData,
      el,
    );
    new ResizeObserver(() => this.plot.setSize({ width: Math.max(320, el.clientWidth), height: 200 })).observe(el);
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

/** Errors of several runs on one plot (the paper's Fig. 18). */
export function comparePlot(el: HTMLElement, runs: { label: string; t: number[]; e: number[] }[]): void {
  el.innerHTML = "";
  if (runs.length === 0) return;
  // align on the union of times (runs of one reference share them)
  const t = [...new Set(runs.flatMap((r) => r.t))].sort((a, b) => a - b);
  const index = new Map(t.map((v, i) => [v, i]));
  const cols = runs.map((r) => {
    const col: (number | null)[] = new Array(t.length).fill(null);
    r.t.forEach((v, i) => (col[index.get(v)!] = r.e[i]));
    return col;
  });
  new uPlot(
    {
      title: "Tracking error of the selected runs",
      width: Math.max(320, el.clientWidth || 800),
      height: 260,
      scales: { x: { time: false } },
      axes: [{ label: "t (s)" }, { label: "error (rad)" }],
      series: [{ label: "t (s)" }, ...runs.map((r, i) => ({ label: r.label, stroke: PALETTE[i % PALETTE.length], width: 1.5, spanGaps: true }))],
    },
    [t, ...cols] as uPlot.AlignedData,
    el,
  );
}
