// Who this page is and who holds control: logging in with a token (kept for
// the tab only), read-only mode without an operator token, the lease holder
// and their turn's countdown, the line (join, leave, this page's place and
// expected wait), the bookings, and — for every control that is disabled —
// the reason, in one sentence (src/lease.ts decides it from the server's
// state with the server's rules).
//
// While this page waits in line it sends `queue` again well within the
// lease's timeout (`limits.lease_timeout_s`), so that its place is kept for
// as long as the page is open; on a rig with turns it renews the lease it
// holds the same way, so that an open page keeps its turn to the end and a
// closed one goes silent. Without turns a held lease is renewed by writing,
// as before.

import { api, command, getJson, setToken, token } from "../api";
import type { App } from "../app";
import { byId, h, setText } from "../dom";
import { clock, fromUtcInput, gate, heartbeat, heartbeatEvery, utcInput, when } from "../lease";
import { showError, showReply } from "../replies";
import type { SessionInfo, StateMsg } from "../types";

/** What an admin's "Extend" adds to the turn someone holds (s). */
const EXTEND_S = 300;

/** A state older than this (ms; the server sends one at least every second) means the page does not hear the rig. */
const STALE_MS = 5000;

/** How often the countdowns are redrawn between two states (ms). */
const REDRAW_MS = 250;

export class SessionView {
  /** The newest state and when it arrived (performance.now()), to count down between states. */
  private state: StateMsg | null = null;
  private stateAt = 0;
  /** When this page left the line (performance.now()), or -1. */
  private leftAt = -1;
  /** Whether the lease panel shows a heartbeat's refusal (cleared by the next one accepted). */
  private heartbeatError = false;
  /** The bookings last drawn (and whether with admins' buttons), to redraw only on a change. */
  private bookingsKey = "";

  constructor(private app: App) {
    byId("login").addEventListener("submit", async (ev) => {
      ev.preventDefault();
      const input = byId<HTMLInputElement>("token");
      const t = input.value.trim();
      setToken(t || null);
      input.value = "";
      await this.load();
    });
    byId("logout-btn").addEventListener("click", async () => {
      setToken(null);
      await this.load();
    });
    byId("take").addEventListener("click", async () => {
      // an admin takes control over; so may anyone on a rig without tokens
      const mayTake = app.session?.role === "admin" || app.session?.tokens_required === false;
      showReply("lease", await command("lease", JSON.stringify({ schema: 1, action: mayTake ? "take" : "acquire" })));
    });
    byId("queue").addEventListener("click", async () => showReply("lease", await this.lease("queue")));
    byId("leave").addEventListener("click", async () => {
      // no heartbeat puts this page back in line before a state shows it out of it
      this.leftAt = performance.now();
      showReply("lease", await this.lease("leave"));
    });
    byId("release").addEventListener("click", async () => showReply("lease", await this.lease("release")));
    byId("extend").addEventListener("click", async () =>
      showReply("lease", await command("lease", JSON.stringify({ schema: 1, action: "extend", seconds: EXTEND_S }))),
    );
    byId("end-turn").addEventListener("click", async () => showReply("lease", await this.lease("end")));
    byId("book-form").addEventListener("submit", async (ev) => {
      ev.preventDefault();
      showReply("book", await this.book());
    });
    // one listener for the bookings' cancel buttons, which are redrawn with the list
    byId("bookings-list").addEventListener("click", async (ev) => {
      const id = (ev.target as HTMLElement).closest<HTMLElement>("[data-cancel]")?.dataset.cancel;
      if (id) showReply("book", await command("book", JSON.stringify({ schema: 1, action: "cancel", id: Number(id) })));
    });
    app.onSession(() => this.render());
    app.onState((s) => {
      this.state = s;
      this.stateAt = performance.now();
      this.render();
    });
    window.setInterval(() => this.render(), REDRAW_MS);
    window.setInterval(() => void this.keepAlive(), heartbeatEvery(app.limits.lease_timeout_s) * 1000);
  }

  /** Asks the server who this page is. */
  async load(): Promise<void> {
    this.app.setSession(await getJson<SessionInfo>(api("session")));
  }

  /** An admin's booking from the form (its times read as UTC); the server checks the name and the window. */
  private book() {
    const who = byId<HTMLInputElement>("book-for").value.trim();
    const [from, to] = ["book-from", "book-to"].map((id) => byId<HTMLInputElement>(id).value);
    const [fromT, toT] = [fromUtcInput(from), fromUtcInput(to)];
    if (!who) return Promise.resolve({ ok: false, code: "book.missing_field", message: "give whom the rig is booked for", field: "book" });
    if (!fromT || !toT) return Promise.resolve({ ok: false, code: "book.bad_time", message: "give both times (UTC)", field: "book" });
    return command("book", JSON.stringify({ schema: 1, action: "add", for: who, from: fromT, to: toT }));
  }

  private lease(action: string) {
    return command("lease", JSON.stringify({ schema: 1, action }));
  }

  /** Sends this page's heartbeat when one is due (src/lease.ts `heartbeat` says which). */
  private async keepAlive(): Promise<void> {
    const g = this.app.gate;
    if (!g) return;
    const ctx = { hears: performance.now() - this.stateAt <= STALE_MS, justLeft: this.stateAt <= this.leftAt, turnS: this.app.limits.turn_s };
    const action = heartbeat(this.app.session, this.state, g, ctx);
    if (!action) return;
    const r = await this.lease(action);
    if (!r.ok) {
      showError("lease", r);
      this.heartbeatError = true;
    } else if (this.heartbeatError) {
      showError("lease", null);
      this.heartbeatError = false;
    }
  }

  /** The state as it stands now: the countdowns of the last state less the time since it came. */
  private aged(): StateMsg | null {
    const s = this.state;
    if (!s) return null;
    const e = (performance.now() - this.stateAt) / 1000;
    const less = (v: number | null | undefined) => (v === null || v === undefined ? v : Math.max(0, v - e));
    return {
      ...s,
      lease: s.lease ? { ...s.lease, expires_in_s: less(s.lease.expires_in_s) ?? 0, turn_left_s: less(s.lease.turn_left_s) } : s.lease,
      queue: (s.queue ?? []).map((q) => ({ ...q, expected_wait_s: less(q.expected_wait_s) })),
    };
  }

  private render(): void {
    const session = this.app.session;
    const s = this.aged();
    const g = gate(session, s, this.app.limits.turn_warn_s);
    this.app.gate = g;
    if (session) this.who(session);
    document.body.classList.toggle("readonly", !g.writes);
    document.body.dataset.standing = g.standing;
    document.querySelectorAll<HTMLInputElement | HTMLButtonElement | HTMLSelectElement>(".writes input, .writes button, .writes select").forEach((e) => (e.disabled = !g.writes));
    byId<HTMLButtonElement>("estop").disabled = !g.estop;
    const buttons: [string, boolean][] = [["take", g.take], ["queue", g.queue], ["leave", g.leave], ["release", g.release]];
    for (const [id, on] of buttons) byId<HTMLButtonElement>(id).disabled = !on;
    for (const id of ["extend", "end-turn"]) byId(id).hidden = !g.manage;
    byId("take").textContent = g.takeOver ? "Take control over" : "Take control";
    setText("why", g.why);
    byId("why").classList.toggle("warn", g.warning);
    document.body.dataset.warning = g.warning ? "1" : "";
    setText("controls-why", g.writes ? "" : g.why);
    const l = s?.lease ?? null;
    const left = l?.turn_left_s;
    setText("turn-left", l && left != null ? clock(left) : "–");
    setText("lease", l ? `control: ${l.description} (${l.role}${left != null ? `, ${clock(left)} left` : `, ${Math.round(l.expires_in_s)} s`})` : "control: free");
    if (s) {
      this.line(s, session?.client ?? null);
      this.bookings(s, session?.role === "admin");
    }
    this.bookingForm(session);
  }

  /** The booking form, for admins only; its times start at the next minute, for 30 min. */
  private bookingForm(session: SessionInfo | null): void {
    const admin = session?.role === "admin";
    const form = byId("book-form");
    if (form.hidden === !admin) return;
    form.hidden = !admin;
    const [from, to] = [byId<HTMLInputElement>("book-from"), byId<HTMLInputElement>("book-to")];
    if (admin && !from.value && !to.value) {
      const start = Math.ceil(Date.now() / 60000) * 60000;
      from.value = utcInput(new Date(start));
      to.value = utcInput(new Date(start + 30 * 60000));
    }
  }

  private who(s: SessionInfo): void {
    const who = s.role ? `${s.description} (${s.role})` : s.refusal === "auth.bad_token" ? "token refused" : "viewer";
    setText("role", s.can_write ? `operating as ${who}` : `read-only: ${who}`);
    const loggedIn = !!token();
    byId("logout-btn").hidden = !loggedIn;
    byId("token").hidden = loggedIn;
    byId("login-btn").hidden = loggedIn;
  }

  /** The line, as text nodes. */
  private line(s: StateMsg, me: string | null): void {
    const queue = s.queue ?? [];
    const list = byId("queue-list");
    list.replaceChildren(
      ...queue.map((q) =>
        h(
          "li",
          { data: { testid: "queue-entry", name: q.name }, className: q.name === me ? "me" : "" },
          `${q.description}`,
          q.expected_wait_s != null ? ` — expected in about ${clock(q.expected_wait_s)}` : "",
          q.name === me ? " (you)" : "",
        ),
      ),
    );
    setText("queue-empty", queue.length ? "" : "nobody waits");
  }

  /** The bookings, as text nodes (an admin's with cancel buttons); redrawn only when they change, so that a button is not replaced under the pointer. */
  private bookings(s: StateMsg, admin: boolean): void {
    const bookings = s.bookings ?? [];
    const key = JSON.stringify([admin, bookings]);
    if (key === this.bookingsKey) return;
    this.bookingsKey = key;
    byId("bookings-list").replaceChildren(
      ...bookings.map((b) =>
        h(
          "li",
          { data: { testid: "booking", id: String(b.id) }, className: b.active ? "now" : "" },
          `#${b.id} ${b.for}: ${when(b.from)} → ${when(b.to)}`,
          b.active ? " (now)" : "",
          admin ? h("button", { type: "button", title: `Cancel booking #${b.id}`, data: { testid: "booking-cancel", cancel: String(b.id) } }, "Cancel") : null,
        ),
      ),
    );
    setText("bookings-empty", bookings.length ? "" : "no bookings");
  }
}
