// The lab page (docs/ARCHITECTURE.md, Dashboard; docs/HTTP.md, Many rigs):
// every rig the entry point reaches (`/api/v1/rigs`: a gateway lists the
// rigs alive on the lab network, a rig server its own), with its state,
// safety and who holds control, and a link to its dashboard at
// `/rigs/<rig>/`. Refreshed every 2 s: a rig whose host drops off the
// network leaves the list, and comes back when it does. Every string is
// set as text (dom.ts).

import "./style.css";
import { getJson } from "./api";
import { byId, fmt, h, setText } from "./dom";
import type { RigEntry } from "./types";

const REFRESH_MS = 2000;

/** What the browser tests read back (web/tests/lab.mjs). */
interface LabHooks {
  rigs(): RigEntry[];
  refreshes(): number;
}

declare global {
  interface Window {
    fingerlabLab?: LabHooks;
  }
}

let latest: RigEntry[] = [];
let refreshes = 0;

function row(e: RigEntry): HTMLTableRowElement {
  const s = e.status;
  const link = h("a", { href: `/rigs/${encodeURIComponent(e.rig)}/`, data: { testid: `lab-open-${e.rig}` } }, e.rig);
  if (!s) {
    return h("tr", { data: { testid: `lab-rig-${e.rig}` } }, h("td", {}, link), h("td", { className: "small" }, "did not answer"));
  }
  const run = s.run.active ? `running ${s.run.label ?? s.run.run_id ?? ""}`.trim() : "idle";
  const safety = s.safety.code ? `${s.safety.state} (${s.safety.code})` : s.safety.state;
  const control = s.lease ? s.lease.description : "free";
  return h(
    "tr",
    { data: { testid: `lab-rig-${e.rig}`, safety: s.safety.state, run: s.run.active ? "active" : "idle" } },
    h("td", {}, link),
    h("td", {}, s.backend),
    h("td", { data: { testid: `lab-run-${e.rig}` } }, run),
    h("td", { className: s.safety.state === "ok" ? "" : "err", data: { testid: `lab-safety-${e.rig}` } }, safety),
    h("td", { data: { testid: `lab-lease-${e.rig}` } }, control),
    h("td", {}, s.method),
    h("td", { className: "small" }, `${fmt(s.timing.rate_hz, 0, "Hz")}, ${s.timing.deadline_misses} late`),
  );
}

async function refresh(): Promise<void> {
  try {
    latest = await getJson<RigEntry[]>("/api/v1/rigs");
    byId("rigs-body").replaceChildren(...latest.map(row));
    setText("lab-count", `${latest.length} rig${latest.length === 1 ? "" : "s"}`);
    setText("lab-conn", "live");
    setText("lab-note", latest.length ? "" : "No rig answers: are the rigs' servers running and connected to the lab router?");
  } catch (e) {
    setText("lab-conn", `unreachable: ${e instanceof Error ? e.message : String(e)}`);
  }
  refreshes += 1;
  document.body.dataset.refreshes = String(refreshes);
}

window.fingerlabLab = { rigs: () => latest, refreshes: () => refreshes };
void refresh().then(() => {
  document.body.dataset.ready = "1";
  setInterval(() => void refresh(), REFRESH_MS);
});
