// The live stream `/api/v1/stream` (docs/ARCHITECTURE.md, HTTP interface): every
// message checked (types.ts) and handed to the views; reconnects after a
// second when the socket closes.

import { apiBase } from "./api";
import type { StreamMessage } from "./types";
import { parseStreamMessage } from "./types";

/** Milliseconds before connecting again. */
const RECONNECT_MS = 1000;

export interface StreamHandlers {
  message(m: StreamMessage): void;
  /** The socket closed (a new one is being opened). */
  closed(): void;
}

/** Opens the stream at `rateHz` samples/s (in 20 frames/s) and keeps it open. */
export function connect(rateHz: number, on: StreamHandlers): void {
  const proto = location.protocol === "https:" ? "wss" : "ws";
  const ws = new WebSocket(`${proto}://${location.host}${apiBase()}/stream?rate_hz=${rateHz}&frame_hz=20`);
  ws.onmessage = (ev) => {
    const m = typeof ev.data === "string" ? parseStreamMessage(ev.data) : null;
    if (m) on.message(m);
    else console.warn("stream: a message the dashboard does not know was ignored");
  };
  ws.onclose = () => {
    on.closed();
    setTimeout(() => connect(rateHz, on), RECONNECT_MS);
  };
}
