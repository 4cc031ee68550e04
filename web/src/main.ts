// The fingerlab dashboard (docs/ARCHITECTURE.md, Dashboard): live plots at the loop
// rate, camera view, controls checked in the page against the server's
// bounds (the server's own refusal shown beside the field), trajectory
// upload by file or drag-and-drop and presets, start/stop, an always
// visible emergency stop, lease/connection/safety state, the runs with
// downloads and the comparison of Fig. 18. Read-only without an operator token.
//
// This module only starts the views (views/*.ts) around the one App state
// and routes the stream's messages to them.

import "./style.css";
import { api, getJson, rigOfPage } from "./api";
import { App } from "./app";
import { h } from "./dom";
import { connect } from "./stream";
import type { Limits, StatusMsg } from "./types";
import { CameraView } from "./views/camera";
import { ControlsView } from "./views/controls";
import { EventsView } from "./views/events";
import { LiveView, WINDOW_S } from "./views/live";
import { RunsView } from "./views/runs";
import { SessionView } from "./views/session";
import { StatusView } from "./views/status";

/** What the browser tests read back (web/tests/browser.mjs): the data the plots draw and what reached the page. */
interface TestHooks {
  plots(): { angle: (number | null)[][]; pressure: (number | null)[][]; error: (number | null)[][] };
  /** Per plotted sample: loop step and run number (null outside a run). */
  samples(): { seq: number[]; run: (number | null)[] };
  status(): StatusMsg | null;
  received(): number;
  lastSeq(): number;
  gaps(): number;
}

declare global {
  interface Window {
    fingerlab?: TestHooks;
  }
}

async function main(): Promise<void> {
  // a rig's page at /rigs/<rig>/ (a gateway's) links back to the lab page
  if (rigOfPage()) document.getElementById("top")?.prepend(h("a", { href: "/lab", className: "small", data: { testid: "lab-link" } }, "← all rigs"));
  const app = new App(await getJson<Limits>(api("limits")));
  const live = new LiveView(Math.ceil(app.limits.rate_hz * WINDOW_S));
  const status = new StatusView(app);
  const session = new SessionView(app);
  new ControlsView(app);
  const runs = new RunsView();
  const events = new EventsView(() => void runs.load());
  window.fingerlab = {
    plots: () => ({ angle: live.angle.data, pressure: live.pressure.data, error: live.error.data }),
    samples: () => ({ seq: live.seq, run: live.run }),
    status: () => app.state as StatusMsg | null,
    received: () => live.received,
    lastSeq: () => live.lastSeq,
    gaps: () => live.gaps,
  };

  await session.load();
  app.setState(await getJson<StatusMsg>(api("status")));
  status.connection("connecting", null);
  connect(app.limits.rate_hz, {
    message(m) {
      switch (m.type) {
        case "hello":
          status.connection("live", true);
          live.connected(m.rate_hz, m.every);
          app.setState(m.status);
          break;
        case "telemetry":
          live.telemetry(m);
          break;
        case "state":
          app.setState(m.state);
          break;
        case "event":
          events.show(m.event);
          break;
      }
    },
    closed() {
      status.connection("disconnected: retrying", false);
    },
  });
  new CameraView().start();
  await runs.load();
  document.body.dataset.ready = "1";
}

main().catch((e: unknown) => {
  const message = e instanceof Error ? e.message : String(e);
  document.body.prepend(h("p", { className: "fatal" }, `dashboard failed to start: ${message}`));
});
