// The newest events of the rig (safety trips, switches, runs, refusals),
// newest first, as text: an event's message may quote hostile input.

import { byId, h } from "../dom";
import type { EventMsg } from "../types";

/** Events kept in the list. */
const KEEP = 30;

export class EventsView {
  /** Called when a run stopped (the runs list then reloads). */
  constructor(private onRunStop: () => void) {}

  show(e: EventMsg): void {
    const code = e.code ? ` [${e.code}]` : "";
    const li = h("li", {}, `${e.time.slice(11, 19)} ${e.kind}${code}: ${e.message}`);
    const list = byId("event-list");
    list.prepend(li);
    while (list.children.length > KEEP) list.lastElementChild?.remove();
    if (e.kind === "run_stop") setTimeout(this.onRunStop, 500);
  }
}
