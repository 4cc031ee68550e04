// The header's state: the rig, the connection, safety (and why it tripped,
// or why it is degraded) and the run in progress. Safety's three states
// have three colours: ok green, degraded amber (an idle rig at 0 kPa whose
// measurement is missing: nothing tripped), tripped red.

import type { App } from "../app";
import { byId, setText } from "../dom";
import type { StateMsg } from "../types";

export class StatusView {
  constructor(app: App) {
    app.onState((s) => this.show(s));
  }

  private show(s: StateMsg): void {
    setText("rig", s.rig);
    const ok = s.safety.state === "ok";
    const safety = byId("safety");
    safety.textContent = `safety: ${s.safety.state}`;
    safety.className = `badge ${ok ? "ok" : s.safety.state === "degraded" ? "warn" : "bad"}`;
    setText("safety-reason", ok ? "" : `${s.safety.reason ?? ""} (${s.safety.code ?? ""})`);
    const run = s.run.active ? `running ${s.run.run_id ?? ""}${s.run.label ? ` "${s.run.label}"` : ""}` : "idle";
    setText("runstate", run);
  }

  /** The stream's state: `live`, `connecting`, or `disconnected: retrying`. */
  connection(text: string, ok: boolean | null): void {
    const conn = byId("conn");
    conn.textContent = text;
    conn.className = ok === null ? "badge" : `badge ${ok ? "ok" : "bad"}`;
  }
}
