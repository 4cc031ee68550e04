// Unit tests of the dashboard's control rules (src/lease.ts): what a page
// may do and why not, and which heartbeat it sends, for the cases the
// browser tests do not reach (a rig without tokens, where the holder is
// matched by interface and host; an admin during someone else's booking;
// a lapsed lease). Each case is the server's rule it mirrors
// (server/src/handler/lease.rs, `Caller::same_holder` in server/src/auth.rs).
// Run: cd web && node --test tests/unit/

import assert from "node:assert/strict";
import { test } from "node:test";
import { loadTs } from "./load-ts.mjs";

const { gate, heartbeat, heartbeatEvery, clock, when, utcInput, fromUtcInput } = await loadTs("src/lease.ts");

// ---- who the page is (/api/v1/session) -------------------------------------
const withTokens = (client, role) => ({ client, role, can_write: role !== "viewer", tokens_required: true, description: `${client} via http from 127.0.0.1` });
const ada = withTokens("ada", "operator");
const bob = withTokens("bob", "operator");
const root = withTokens("root", "admin");
const vic = withTokens("vic", "viewer");
// without tokens every local caller may write; the holder is who came via the same interface from the same host
const here = { client: "dashboard", role: "operator", can_write: true, tokens_required: false, description: "dashboard via http from 127.0.0.1 (no token)" };

// ---- the rig's state (StateMsg, only the fields the rules read) -------------
const holder = (name, { authenticated = true, description = `${name} via http from 127.0.0.1`, expires = 20, turnLeft = null } = {}) => ({
  holder: name, authenticated, description, expires_in_s: expires, turn_left_s: turnLeft, role: "operator", via: "http",
});
const inLine = (...names) =>
  names.map((n, i) => ({ name: n, authenticated: true, description: `${n} via http from 127.0.0.1`, position: i + 1, waiting_s: 1, expected_wait_s: 60 * (i + 1) }));
const bookedFor = (name) => [{ id: 1, for: name, by: "root", active: true, from: "2026-12-18T15:00:00Z", to: "2026-12-18T15:30:00Z" }];
const state = ({ lease = null, queue = [], bookings = [] } = {}) => ({ lease, queue, bookings });

const WRITE_KEYS = ["writes", "estop", "take", "queue", "leave", "release"];
const allowed = (g) => WRITE_KEYS.filter((k) => g[k]);

test("a page not yet told who it is, a viewer and a refused token may do nothing", () => {
  assert.equal(gate(null, state()).why, "Connecting to the rig…");
  const v = gate(vic, state({ lease: holder("ada") }));
  assert.equal(v.standing, "viewer");
  assert.deepEqual(allowed(v), []);
  assert.match(v.why, /^You are a viewer/);
  const refused = { client: "http-client", role: null, can_write: false, tokens_required: true, refusal: "auth.bad_token", description: "x" };
  assert.match(gate(refused, state()).why, /^Your token was refused/);
});

test("with tokens the holder is the token's name, from any interface, and only when a token proved it", () => {
  const mine = gate(ada, state({ lease: holder("ada", { description: "ada (lab-pc) via zenoh from vm" }) }));
  assert.equal(mine.standing, "holder");
  assert.deepEqual(allowed(mine), ["writes", "estop", "release"]);
  // a holder named ada whom no token proved is someone else
  const other = gate(ada, state({ lease: holder("ada", { authenticated: false }) }));
  assert.equal(other.standing, "held");
  assert.deepEqual(allowed(other), ["estop", "queue"]);
  assert.match(other.why, /^Not your turn: ada via http from 127\.0\.0\.1 holds control\. Join the line to be next\.$/);
});

test("an operator with tokens may not take over; an admin may, and may manage a turn", () => {
  const lease = holder("ada", { turnLeft: 74 });
  const b = gate(bob, state({ lease }));
  assert.equal(b.take, false);
  assert.equal(b.manage, false);
  assert.match(b.why, /\(1:14 left of the turn\)/);
  const r = gate(root, state({ lease }));
  assert.equal(r.take && r.takeOver && r.manage, true);
  assert.match(r.why, /As an admin you may take control over\.$/);
});

test("without tokens the holder is the same name via the same interface from the same host", () => {
  const me = gate(here, state({ lease: holder("dashboard", { authenticated: false, description: here.description }) }));
  assert.equal(me.standing, "holder");
  assert.equal(me.writes, true);
  // the same name from another host is another holder, whom anyone may take control over
  const there = gate(here, state({ lease: holder("dashboard", { authenticated: false, description: "dashboard via http from 10.0.0.7 (no token)" }) }));
  assert.equal(there.standing, "held");
  assert.equal(there.writes, false);
  assert.equal(there.take && there.takeOver, true);
  assert.match(there.why, /from 10\.0\.0\.7 \(no token\) holds control\. Join the line to be next\. You may take control over\.$/);
  // and a token's holder is never a tokenless page
  assert.equal(gate(here, state({ lease: holder("dashboard", { description: here.description }) })).standing, "held");
});

test("in line: the place and the expected wait; the first in line may write once control is free", () => {
  const busy = state({ lease: holder("ada", { turnLeft: 30 }), queue: inLine("bob", "cy") });
  const b = gate(bob, busy);
  assert.equal(b.standing, "queued");
  assert.equal(b.position, 1);
  assert.deepEqual(allowed(b), ["estop", "leave"]);
  assert.match(b.why, /You are number 1 in line, expected in about 1:00\.$/);
  const free = state({ queue: inLine("bob", "ada") });
  const first = gate(bob, free);
  assert.equal(first.writes, true);
  assert.match(first.why, /^You are first in line/);
  const second = gate(ada, free);
  assert.equal(second.writes, false);
  assert.equal(second.position, 2);
  assert.match(second.why, /^Control is free, but bob via http from 127\.0\.0\.1 is next in line\. You are number 2 in line/);
  // nobody waiting: free for anyone
  assert.equal(gate(ada, state()).writes, true);
});

test("a lapsed lease is still mine while nobody waits, and goes to the line when someone does", () => {
  const lapsed = holder("ada", { expires: 0 });
  assert.equal(gate(ada, state({ lease: lapsed })).standing, "holder");
  const g = gate(ada, state({ lease: lapsed, queue: inLine("bob") }));
  assert.equal(g.standing, "waiting-line");
  assert.equal(g.writes, false);
});

test("a booking lifts the line for its person and admins, and only for them", () => {
  const booked = state({ bookings: bookedFor("bob"), queue: inLine("ada") });
  const a = gate(ada, booked);
  assert.equal(a.standing, "booked");
  assert.deepEqual(allowed(a), ["estop", "leave"]);
  assert.equal(a.why, "The rig is booked for bob until 2026-12-18 15:30 UTC: only they (and admins) may control it now. You are number 1 in line for after the booking.");
  const b = gate(bob, booked);
  assert.equal(b.writes && b.take, true);
  assert.match(b.why, /^The rig is booked for you until/);
  const r = gate(root, booked);
  assert.equal(r.writes, true);
  assert.equal(r.queue, false);
  assert.match(r.why, /as an admin you may still take control \(it is their time\)\.$/);
});

test("a holder's turn warns once it is within the first warning", () => {
  const warnS = [300, 60];
  assert.equal(gate(ada, state({ lease: holder("ada", { turnLeft: 301 }) }), warnS).warning, false);
  const g = gate(ada, state({ lease: holder("ada", { turnLeft: 299 }) }), warnS);
  assert.equal(g.warning, true);
  assert.match(g.why, /^You hold control: 4:59 left of your turn\. Your turn ends soon/);
  // without turns there is nothing to warn of
  assert.equal(gate(ada, state({ lease: holder("ada") }), warnS).warning, false);
});

test("heartbeats: queue keeps a place, renew a turn; never unheard, right after leaving, or for an admin in someone else's booking", () => {
  const ctx = { hears: true, justLeft: false, turnS: 900 };
  const beat = (session, s, c = ctx) => heartbeat(session, s, gate(session, s), c);
  const waiting = state({ lease: holder("ada", { turnLeft: 100 }), queue: inLine("bob") });
  assert.equal(beat(bob, waiting), "queue");
  assert.equal(beat(bob, waiting, { ...ctx, hears: false }), null);
  assert.equal(beat(bob, waiting, { ...ctx, justLeft: true }), null);
  assert.equal(beat(ada, waiting), "renew");
  assert.equal(beat(ada, waiting, { ...ctx, turnS: 0 }), null, "without turns writing renews the lease");
  assert.equal(beat(vic, waiting), null);
  assert.equal(beat(bob, null), null);
  // an admin in line during bob's booking: a queue would hand root bob's time
  const booked = state({ bookings: bookedFor("bob"), queue: inLine("root") });
  assert.equal(beat(root, booked), null);
  // but during a booking for the admin, or an operator's place after the booking, the line is kept
  assert.equal(beat(root, state({ bookings: bookedFor("root"), queue: inLine("root") })), "queue");
  assert.equal(beat(ada, state({ bookings: bookedFor("bob"), queue: inLine("ada") })), "queue");
});

test("the heartbeat comes every third of the lease's timeout, within 0.25-10 s", () => {
  assert.equal(heartbeatEvery(30), 10);
  assert.equal(heartbeatEvery(60), 10);
  assert.equal(heartbeatEvery(6), 2);
  assert.equal(heartbeatEvery(0.3), 0.25);
  for (const bad of [0, -1, Number.NaN, Number.POSITIVE_INFINITY]) assert.equal(heartbeatEvery(bad), 10);
});

test("clock and when", () => {
  assert.equal(clock(0), "0:00");
  assert.equal(clock(59.6), "1:00");
  assert.equal(clock(-3), "0:00");
  assert.equal(clock(3725), "1:02:05");
  assert.equal(when("2026-12-18T15:30:00Z"), "2026-12-18 15:30 UTC");
  assert.equal(when("2026-12-18T15:30:00.250Z"), "2026-12-18 15:30 UTC");
  assert.equal(when("not a time"), "not a time");
});

test("the booking form's times are UTC both ways", () => {
  assert.equal(utcInput(new Date(Date.UTC(2026, 11, 18, 15, 30, 5, 250))), "2026-12-18T15:30:05");
  assert.equal(fromUtcInput("2026-12-18T15:30:05"), "2026-12-18T15:30:05Z");
  assert.equal(fromUtcInput("2026-12-18T15:30"), "2026-12-18T15:30:00Z");
  assert.equal(fromUtcInput("2026-12-18T15:30:05.500"), "2026-12-18T15:30:05Z");
  for (const bad of ["", "15:30", "2026-12-18", "2026-12-18T15:30:05Z", "2026-12-18 15:30"]) assert.equal(fromUtcInput(bad), null, bad);
  // the round trip is the instant, whatever the machine's time zone
  const t = new Date(Date.UTC(2027, 0, 2, 3, 4, 5));
  assert.equal(Date.parse(fromUtcInput(utcInput(t))), t.getTime());
});
