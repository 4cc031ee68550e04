// The recorded runs, newest first, with their downloads, and the comparison
// of the selected runs: their errors on one plot and the scores of
// docs/MODEL.md §8 in a table (the paper's Fig. 18). Labels, statuses
// and ids come from manifests on disk, which this server may not have
// written: all of it is shown as text.

import { api, getJson } from "../api";
import { byId, fmt, h } from "../dom";
import { ComparePlot, type RunError } from "../plots";
import { showError } from "../replies";
import { type RunManifest, type RunScores, numberField } from "../types";

/** The score columns of the comparison table: heading and field of the scores. */
const SCORE_COLUMNS: [string, string][] = [
  ["RMSE (rad)", "rmse_rad"],
  ["max |e| (rad)", "max_abs_error_rad"],
  ["max e after settling (rad)", "max_error_after_settling_rad"],
  ["overshoot (%)", "mean_overshoot_pct"],
  ["settling (s)", "mean_settling_time_s"],
];

const runPath = (id: string) => api(`runs/${encodeURIComponent(id)}`);

/** The `t_s` and `error_rad` columns of a run CSV (a missing or unreadable cell is NaN). */
export function errorColumns(csv: string): { t: number[]; e: number[] } {
  const lines = csv.trim().split("\n");
  const head = (lines[0] ?? "").split(",");
  const ti = head.indexOf("t_s");
  const ei = head.indexOf("error_rad");
  const t: number[] = [];
  const e: number[] = [];
  if (ti < 0 || ei < 0) return { t, e };
  for (const l of lines.slice(1)) {
    const c = l.split(",");
    t.push(Number(c[ti]));
    e.push(Number(c[ei]));
  }
  return { t, e };
}

export class RunsView {
  private readonly plot = new ComparePlot(byId("plot-compare"));

  constructor() {
    byId("runs-refresh").addEventListener("click", () => void this.load());
    byId("compare").addEventListener("click", () => void this.compare());
  }

  /** The ids of the runs ticked for comparison. */
  private selected(): Set<string> {
    return new Set([...document.querySelectorAll<HTMLInputElement>("#runs-table input:checked")].map((c) => c.value));
  }

  /** Lists the runs again (after each run's end too); the runs ticked stay ticked. */
  async load(): Promise<void> {
    const runs = await getJson<RunManifest[]>(api("runs"));
    const ticked = this.selected();
    const rows = runs
      .slice()
      .reverse()
      .map((m) => {
        const id = m.run_id;
        const file = (name: string, text: string) => h("a", { href: `${runPath(id)}/files/${name}`, download: "" }, text);
        return h(
          "tr",
          {},
          h("td", {}, h("input", { type: "checkbox", value: id, checked: ticked.has(id), data: { testid: `select-${id}` } })),
          h("td", {}, id),
          h("td", {}, m.label ?? ""),
          h("td", {}, m.method),
          h("td", {}, m.status),
          h("td", {}, m.samples),
          h("td", {}, h("a", { href: `${runPath(id)}/samples.csv`, download: "" }, "CSV"), " ", file("manifest.json", "manifest"), " ", file("events.jsonl", "events")),
        );
      });
    byId("runs-table").querySelector("tbody")?.replaceChildren(...rows);
  }

  async compare(): Promise<void> {
    const ids = [...this.selected()];
    const runs: RunError[] = [];
    const rows: HTMLTableRowElement[] = [];
    showError("compare", null);
    try {
      for (const id of ids) {
        const csv = await (await fetch(`${runPath(id)}/samples.csv`)).text();
        const s = await getJson<RunScores>(`${runPath(id)}/scores`);
        const label = `${s.label ?? id} (${s.method})`;
        runs.push({ label, ...errorColumns(csv) });
        rows.push(h("tr", {}, h("td", {}, label), ...SCORE_COLUMNS.map(([, f]) => h("td", {}, fmt(numberField(s.measured, f), 4)))));
      }
    } catch (e) {
      showError("compare", `comparison failed: ${e instanceof Error ? e.message : String(e)}`);
    }
    this.plot.show(runs);
    const head = h("tr", {}, h("th", {}, "run"), ...SCORE_COLUMNS.map(([title]) => h("th", {}, title)));
    byId("scores").replaceChildren(head, ...rows);
  }
}
