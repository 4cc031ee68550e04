// The dashboard's one state: what the server said last (limits, session,
// state) and what this page did (the reference it uploaded). Views read it
// and subscribe to its changes; nothing else in the page is shared between
// views.

import type { Gate } from "./lease";
import type { Limits, SessionInfo, StateMsg } from "./types";

type Listener<T> = (value: T) => void;

export class App {
  /** The server's bounds, methods and presets (`/api/v1/limits`), read once at start. */
  readonly limits: Limits;
  /** Who this page is for the server. */
  session: SessionInfo | null = null;
  /** The newest state (from `/api/v1/status`, then the stream). */
  state: StateMsg | null = null;
  /** The name of the last trajectory uploaded from this page, while it is the installed one. */
  uploaded: { name: string; points: number } | null = null;

  private stateListeners: Listener<StateMsg>[] = [];
  private sessionListeners: Listener<SessionInfo>[] = [];

  constructor(limits: Limits) {
    this.limits = limits;
  }

  /** What this page may do now and why not (src/lease.ts), as the session view last decided it. */
  gate: Gate | null = null;

  /** Whether this page may send writes now: an operator's token, and the lease is or may be its. */
  get canWrite(): boolean {
    return this.gate?.writes ?? false;
  }

  onState(f: Listener<StateMsg>): void {
    this.stateListeners.push(f);
  }

  onSession(f: Listener<SessionInfo>): void {
    this.sessionListeners.push(f);
  }

  setState(s: StateMsg): void {
    this.state = s;
    for (const f of this.stateListeners) f(s);
  }

  setSession(s: SessionInfo): void {
    this.session = s;
    for (const f of this.sessionListeners) f(s);
  }
}
