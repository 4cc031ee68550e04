// What this page may do now, and why not, from who it is (`/api/v1/session`)
// and the rig's state (`lease`, `queue`, `bookings`): the same rules the
// server applies (server/src/handler/lease.rs), so that a control is only
// enabled when the server would accept it, and a disabled one says why
// (docs/ARCHITECTURE.md, Control lease). The server still decides: a write
// sent anyway is refused there with its code.

import type { SessionInfo, StateMsg } from "./types";

/** Where this page stands. */
export type Standing = "viewer" | "holder" | "free" | "queued" | "held" | "booked" | "waiting-line";

export interface Gate {
  standing: Standing;
  /** Method, gains, reference and run controls. */
  writes: boolean;
  /** The emergency stop: always honoured for anyone who may write. */
  estop: boolean;
  /** "Take control": acquire a free lease, or (admins; anyone without tokens) take it over. */
  take: boolean;
  /** Whether "take" takes over from someone else (an admin's `take`) rather than acquiring. */
  takeOver: boolean;
  queue: boolean;
  leave: boolean;
  release: boolean;
  /** One sentence: what this page can do, or why its controls are disabled. */
  why: string;
  /** This page's place in line (1 = next), or null. */
  position: number | null;
  /** This page holds a turn that is past its first warning (`limits.turn_warn_s`). */
  warning: boolean;
  /** An admin's (anyone's without tokens) extend and end of the turn someone holds. */
  manage: boolean;
}

/** Seconds as `m:ss` (or `h:mm:ss`). */
export function clock(seconds: number): string {
  const s = Math.max(0, Math.round(seconds));
  const h = Math.floor(s / 3600);
  const m = Math.floor((s % 3600) / 60);
  const ss = String(s % 60).padStart(2, "0");
  return h > 0 ? `${h}:${String(m).padStart(2, "0")}:${ss}` : `${m}:${ss}`;
}

const ordinalPlace = (p: number) => `number ${p} in line`;

/** An RFC 3339 time as `2026-12-18 15:30 UTC` (the server's bookings are UTC). */
export function when(rfc3339: string): string {
  const m = /^(\d{4}-\d\d-\d\d)T(\d\d:\d\d)(:\d\d)?(\.\d+)?Z$/.exec(rfc3339);
  return m ? `${m[1]} ${m[2]} UTC` : rfc3339;
}

/**
 * What this page may do, given who it is and the state (both as last
 * heard); `warnS` are the rig's warnings before a turn ends (s left).
 */
export function gate(session: SessionInfo | null, state: StateMsg | null, warnS: number[] = []): Gate {
  const none = { writes: false, estop: false, take: false, takeOver: false, queue: false, leave: false, release: false, position: null, warning: false, manage: false };
  if (!session || !session.can_write) {
    const why = !session
      ? "Connecting to the rig…"
      : session.role === "viewer"
        ? "You are a viewer: you see the rig, the line and who holds control, but cannot change anything. Log in with an operator token to take part."
        : session.refusal === "auth.bad_token"
          ? "Your token was refused: log in again with a valid operator token to control the rig."
          : "You are not logged in: log in with an operator token to control the rig.";
    return { ...none, standing: "viewer", why };
  }
  const admin = session.role === "admin";
  const mayTake = admin || !session.tokens_required;
  // the server's `Caller::same_holder`: one token from any interface; without tokens, the same
  // name from the same interface and host, which is what the description shows
  const isMe = (e: { name?: string; holder?: string; description: string; authenticated: boolean }) =>
    session.tokens_required ? e.authenticated && (e.name ?? e.holder) === session.client : !e.authenticated && e.description === session.description;
  const lease = state?.lease ?? null;
  const queue = state?.queue ?? [];
  const booking = (state?.bookings ?? []).find((b) => b.active) ?? null;
  const bookedForMe = booking !== null && booking.for === session.client;
  const place = queue.find(isMe) ?? null;
  const position = place ? place.position : null;
  const inLine = position !== null;
  const line = { queue: !inLine, leave: inLine, position };
  const mine = lease !== null && isMe(lease);
  const live = lease !== null && lease.expires_in_s > 0;
  const manage = mayTake && live && lease.turn_left_s != null;
  const turnLeft = (s: number | null | undefined) => (s === null || s === undefined ? "" : ` (${clock(s)} left of the turn)`);

  if (mine && (live || queue.length === 0)) {
    const left = lease.turn_left_s;
    const warning = left != null && warnS.some((w) => left <= w);
    const why = left != null ? `You hold control: ${clock(left)} left of your turn.${warning ? " Your turn ends soon: the rig is then reset for the next in line." : ""}` : "You hold control.";
    return { ...none, standing: "holder", writes: true, estop: true, release: true, why, warning, manage };
  }
  const wait = place?.expected_wait_s != null ? `, expected in about ${clock(place.expected_wait_s)}` : "";
  const join = queue.length ? ` Join the line (${queue.length} waiting).` : " Join the line to be next.";
  const yourPlace = inLine ? ` You are ${ordinalPlace(position)}${wait}.` : join;
  // during a booking only its person and admins may hold the lease; the line waits
  if (booking && !bookedForMe && !admin) {
    const why = `The rig is booked for ${booking.for} until ${when(booking.to)}: only they (and admins) may control it now.${inLine ? ` You are ${ordinalPlace(position)} for after the booking.` : " Join the line for after the booking."}`;
    return { ...none, ...line, standing: "booked", estop: true, why };
  }
  if (live) {
    const takeHint = mayTake ? (admin ? " As an admin you may take control over." : " You may take control over.") : "";
    const why = `Not your turn: ${lease.description} holds control${turnLeft(lease.turn_left_s)}.${yourPlace}${takeHint}`;
    return { ...none, ...line, standing: inLine ? "queued" : "held", estop: true, take: mayTake, takeOver: mayTake, why, manage };
  }
  if (booking) {
    const why = bookedForMe
      ? `The rig is booked for you until ${when(booking.to)}: take control, or your first command takes it.`
      : `The rig is booked for ${booking.for} until ${when(booking.to)}; as an admin you may still take control (it is their time).`;
    return { ...none, ...line, queue: false, leave: inLine, standing: "free", writes: true, estop: true, take: true, why };
  }
  // the lease is free (or lapsed): while people wait, it goes to the first of them
  const first = queue[0] ?? null;
  if (first && !isMe(first)) {
    const takeHint = mayTake ? (admin ? " As an admin you may take control before them." : " You may take control before them.") : "";
    const why = `Control is free, but ${first.description} is next in line.${yourPlace}${takeHint}`;
    return { ...none, ...line, standing: inLine ? "queued" : "waiting-line", estop: true, take: mayTake, why };
  }
  if (first) {
    return { ...none, ...line, queue: false, standing: "queued", writes: true, estop: true, take: true, why: "You are first in line: control is yours (it comes to you within a second)." };
  }
  return { ...none, ...line, queue: false, standing: "free", writes: true, estop: true, take: true, why: "Control is free: take it, or your first command takes it." };
}

/** How often an open page sends its heartbeat (s): a third of the lease's timeout (s), within 0.25–10 s. */
export function heartbeatEvery(leaseTimeoutS: number): number {
  return Number.isFinite(leaseTimeoutS) && leaseTimeoutS > 0 ? Math.min(10, Math.max(0.25, leaseTimeoutS / 3)) : 10;
}

/** What a page knows besides the session and the state when its heartbeat is due. */
export interface HeartbeatContext {
  /** The page had a state recently (it hears the rig). */
  hears: boolean;
  /** The page left the line after the newest state came (the state still shows it in line). */
  justLeft: boolean;
  /** The rig's turn length (s; 0 = no turns: a held lease is renewed by writing). */
  turnS: number;
}

/**
 * The lease action an open page sends as its heartbeat now, or null:
 * `queue` keeps its place in line, `renew` (a rig with turns) the turn it
 * holds — only while the page hears the rig, never right after it left the
 * line, and never for an admin in line during someone else's booking (a
 * `queue` would hand an admin the booked person's time).
 */
export function heartbeat(session: SessionInfo | null, state: StateMsg | null, g: Gate, ctx: HeartbeatContext): "queue" | "renew" | null {
  if (!session || !state || !ctx.hears) return null;
  const booking = (state.bookings ?? []).find((b) => b.active);
  const adminInBooking = session.role === "admin" && booking !== undefined && booking.for !== session.client;
  if (g.position !== null && !ctx.justLeft && !adminInBooking) return "queue";
  if (g.standing === "holder" && ctx.turnS > 0) return "renew";
  return null;
}

/** A time as a `datetime-local` input's value read as UTC: `2026-12-18T15:30:00`. */
export function utcInput(t: Date): string {
  return t.toISOString().slice(0, 19);
}

/**
 * A `datetime-local` input's value, read as UTC (the booking form says so),
 * as the RFC 3339 time `cmd/book` takes, or null when it is not one.
 */
export function fromUtcInput(value: string): string | null {
  const m = /^(\d{4}-\d\d-\d\dT\d\d:\d\d)(:\d\d)?(\.\d+)?$/.exec(value.trim());
  return m ? `${m[1]}${m[2] ?? ":00"}Z` : null;
}
