// Browser test of remote-lab sessions (issue 16, item 5 and its browser
// test): two pages with different operator tokens (ada, bob) and a viewer
// against a real server with short turns. Ada takes control; bob's controls
// are disabled and say why (ada holds control), he joins the line, sees his
// place, expected wait and the countdown of ada's turn; the viewer sees the
// line and the holder too. Both pages keep themselves alive past the lease's
// 4 s timeout (ada's page renews her turn, bob's page his place in line), so
// ada's turn runs to its end with both warnings, the rig is reset, and bob's
// controls are enabled when his turn comes; a command from his page is then
// accepted; an admin's page extends his turn and ends it. A second test: a
// booking for bob — ada's page says the rig is booked for him and joins the
// line for after it, bob's page drives the rig, and the line resumes with
// ada when the booking ends. A third: an admin's page books the rig with the
// form and cancels the booking; operators see neither.

import { rmSync } from "node:fs";
import { join } from "node:path";
import assert from "node:assert/strict";
import { ADMIN, OPERATOR, OPERATOR2, VIEWER, api, startServer, status, waitFor } from "./harness.mjs";
import { watchCsp } from "./security.mjs";

const LEASE = { timeout_s: 4.0, turn_s: 16.0, warn_s: [10.0, 5.0] };
const WRITES = ["start", "stop", "gains-apply", "method-apply", "preset-apply", "file", "gain-kp", "method"];

/** `m:ss` as seconds. */
const seconds = (text) => {
  const m = /^(\d+):(\d\d)$/.exec(text.trim());
  assert.ok(m, `not a countdown: '${text}'`);
  return Number(m[1]) * 60 + Number(m[2]);
};

async function open(browser, base, token, who) {
  const context = await browser.newContext({ viewport: { width: 1400, height: 1100 } });
  const page = await context.newPage();
  const errors = [];
  page.on("pageerror", (e) => errors.push(e.message));
  await watchCsp(page);
  await page.goto(base + "/");
  await page.waitForSelector("body[data-ready='1']", { timeout: 20000 });
  await page.fill("[data-testid=token]", token);
  await page.click("#login-btn");
  await waitFor(`${who} logged in`, async () => (await page.textContent("[data-testid=role]")).includes(who));
  return { context, page, errors };
}

const standing = (page) => page.evaluate(() => document.body.dataset.standing);
const why = (page) => page.textContent("[data-testid=why]");
const events = (page) => page.textContent("[data-testid=events]");
const queueNames = (page) => page.$$eval("[data-testid=queue-entry]", (li) => li.map((e) => [e.dataset.name, e.textContent]));

/** A server with LEASE's short turns and pages opened on it (`open`), all closed and removed whatever happens. */
async function withRig(browser, f) {
  const srv = await startServer({ lease: LEASE });
  const pages = [];
  try {
    await f(srv, async (token, who) => {
      const p = await open(browser, srv.base, token, who);
      pages.push(p);
      return p.page;
    });
    for (const p of pages) {
      assert.deepEqual(p.errors, []);
      assert.deepEqual(await p.page.evaluate(() => window.__csp), []);
    }
  } finally {
    for (const p of pages) await p.context.close();
    await srv.stop();
    rmSync(srv.dir, { recursive: true, force: true });
  }
}

/** Switches the rig's method from `page` to one it is not using, and waits until the server has it. */
async function switchMethod(page, base) {
  const before = (await status(base)).method;
  const other = (await api(base, "/api/v1/limits")).body.methods.find((m) => m !== before);
  await page.selectOption("[data-testid=method]", other);
  await page.click("[data-testid=method-apply]");
  await waitFor(`method ${other}`, async () => (await status(base)).method === other, 10000);
}

export function sessionTests(test, { browser, out }) {
  test("two operators: the second waits in line with its place and countdown shown, and gets control when the first's turn ends", async () => {
    await withRig(browser, async (srv, page) => {
      const [pa, pb, pv, pr] = [await page(OPERATOR, "ada"), await page(OPERATOR2, "bob"), await page(VIEWER, "vic"), await page(ADMIN, "root")];
      assert.equal(await standing(pa), "free");
      assert.equal(await standing(pv), "viewer");
      assert.match(await why(pv), /viewer/);

      // ada takes control: her page says so and counts her turn down
      await pa.click("[data-testid=take]");
      await waitFor("ada holds control", async () => (await standing(pa)) === "holder");
      assert.match(await why(pa), /You hold control: \d+:\d\d left of your turn/);
      assert.ok(seconds(await pa.textContent("[data-testid=turn-left]")) <= LEASE.turn_s);
      for (const id of WRITES) assert.ok(!(await pa.isDisabled(`[data-testid=${id}]`)), `${id} disabled for the holder`);

      // bob's controls are disabled, and say why: ada holds control
      await waitFor("bob sees ada's lease", async () => (await standing(pb)) === "held");
      for (const id of WRITES) assert.ok(await pb.isDisabled(`[data-testid=${id}]`), `${id} enabled for bob while ada holds control`);
      assert.ok(!(await pb.isDisabled("[data-testid=estop]")), "the emergency stop is always there for an operator");
      assert.ok(await pb.isDisabled("[data-testid=take]"), "an operator cannot take control over");
      assert.match(await why(pb), /^Not your turn: ada .* holds control \(\d+:\d\d left of the turn\)\. Join the line to be next\.$/);
      assert.equal(await pb.textContent("[data-testid=controls-why]"), await why(pb));

      // bob joins the line: his place, the expected wait and the countdown
      await pb.click("[data-testid=queue-join]");
      await waitFor("bob in line", async () => (await standing(pb)) === "queued");
      assert.match(await why(pb), /You are number 1 in line, expected in about \d+:\d\d\./);
      await waitFor("bob's place in his own list", async () => {
        const q = await queueNames(pb);
        return q.length === 1 && q[0][0] === "bob" && q[0][1].endsWith("(you)");
      });
      assert.ok(await pb.isDisabled("[data-testid=queue-join]") && !(await pb.isDisabled("[data-testid=queue-leave]")));
      // observers see the line and who holds control
      for (const [p, who] of [[pa, "ada"], [pv, "vic"]]) {
        await waitFor(`bob in ${who}'s list`, async () => (await queueNames(p)).map((e) => e[0]).join() === "bob");
      }
      assert.match(await pv.textContent("[data-testid=lease]"), /^control: ada .*\(operator, \d+:\d\d left\)$/);
      const c1 = seconds(await pb.textContent("[data-testid=turn-left]"));
      await waitFor("bob's countdown of ada's turn going down", async () => seconds(await pb.textContent("[data-testid=turn-left]")) <= c1 - 2, 6000);
      await pb.screenshot({ path: join(out, "8-in-line.png"), fullPage: true });

      // past the lease's timeout both pages kept themselves alive: ada is warned, bob still in line
      await waitFor("ada's first warning", async () => (await events(pa)).includes("lease.turn_warning"), 15000);
      await waitFor("ada's page counting down her last seconds", async () => (await pa.evaluate(() => document.body.dataset.warning)) === "1", 5000);
      assert.match(await why(pa), /Your turn ends soon/);
      const mid = await status(srv.base);
      assert.deepEqual([mid.lease?.holder, (mid.queue ?? []).map((q) => q.name)], ["ada", ["bob"]], "after the 4 s timeout ada still holds and bob waits");

      // ada's turn runs out: bob's controls are enabled, ada's disabled, saying bob holds control
      await waitFor("bob's turn", async () => (await standing(pb)) === "holder", 25000);
      for (const id of WRITES) assert.ok(!(await pb.isDisabled(`[data-testid=${id}]`)), `${id} still disabled for bob in his turn`);
      assert.match(await why(pb), /You hold control: \d+:\d\d left of your turn/);
      assert.equal(await pb.textContent("[data-testid=controls-why]"), "");
      await waitFor("ada sees bob's lease", async () => (await standing(pa)) === "held");
      assert.match(await why(pa), /^Not your turn: bob .* holds control/);
      for (const id of WRITES) assert.ok(await pa.isDisabled(`[data-testid=${id}]`), `${id} enabled for ada in bob's turn`);
      const ev = await events(pa);
      assert.ok((ev.match(/lease\.turn_warning/g) ?? []).length === 2, `both warnings: ${ev}`);
      assert.match(ev, /lease\.turn_ended\]: the turn of ada .* used the whole turn/);
      assert.match(ev, /lease\.reset\]/);
      assert.match(ev, /lease\.granted\]: the lease is granted to bob/);
      assert.equal((await queueNames(pv)).length, 0);

      // a command from bob's page is accepted
      await switchMethod(pb, srv.base);
      assert.equal((await status(srv.base)).lease.holder, "bob");
      await pb.screenshot({ path: join(out, "9-turn-granted.png"), fullPage: true });

      // an admin's page extends bob's turn, then ends it (operators are not offered either)
      assert.ok((await pb.isHidden("[data-testid=extend]")) && (await pb.isHidden("[data-testid=end-turn]")), "an operator is offered an admin's actions");
      await waitFor("root's page offers extend", async () => !(await pr.isHidden("[data-testid=extend]")));
      const left = seconds(await pb.textContent("[data-testid=turn-left]"));
      await pr.click("[data-testid=extend]");
      await waitFor("bob's turn 5 min longer", async () => seconds(await pb.textContent("[data-testid=turn-left]")) >= left + 290, 5000);
      await pr.click("[data-testid=end-turn]");
      await waitFor("bob's turn ended by root", async () => (await standing(pb)) === "free", 5000);
      await waitFor("the end in the events", async () => /lease\.turn_ended\]: the turn of bob .* had the turn ended by root/.test(await events(pb)), 5000);
    });
  });

  test("an admin's page books the rig and cancels the booking; a bad window is refused beside the form and books nothing; operators see neither", async () => {
    await withRig(browser, async (srv, page) => {
      const [pa, pr] = [await page(OPERATOR, "ada"), await page(ADMIN, "root")];
      const bookings = async () => (await status(srv.base)).bookings ?? [];
      await waitFor("root's booking form", () => pr.isVisible("[data-testid=book-form]"));
      assert.ok(await pa.isHidden("[data-testid=book-form]"), "an operator's page shows the booking form");
      // it starts at the next minute, for 30 min
      const [from0, to0] = [await pr.inputValue("[data-testid=book-from]"), await pr.inputValue("[data-testid=book-to]")];
      assert.equal(Date.parse(`${to0}Z`) - Date.parse(`${from0}Z`), 30 * 60000, `${from0} -> ${to0}`);
      assert.equal(Date.parse(`${from0}Z`) % 60000, 0);
      const at = (s) => new Date(Math.round(Date.now() / 1000 + s) * 1000).toISOString().slice(0, 19);
      const book = async (who, from, to) => {
        await pr.fill("[data-testid=book-for]", who);
        await pr.fill("[data-testid=book-from]", from);
        await pr.fill("[data-testid=book-to]", to);
        await pr.click("[data-testid=book-add]");
      };
      // a window that ends before it begins: the server's refusal beside the form, nothing booked
      await book("bob", at(7200), at(3600));
      await waitFor("the refusal beside the form", async () => /\(book\.bad_window\)$/.test(await pr.textContent("[data-testid=err-book]")));
      assert.deepEqual(await bookings(), []);
      // a good one, read back from the server as the form said it, in UTC
      const [from, to] = [at(3600), at(5400)];
      await book("bob", from, to);
      await waitFor("booked", async () => (await bookings()).length === 1);
      const [b] = await bookings();
      assert.deepEqual([b.for, b.from, b.to, b.active], ["bob", `${from}Z`, `${to}Z`, false]);
      assert.match(b.by, /^root \(dashboard\) via http from /);
      await waitFor("the refusal cleared by the accepted booking", async () => (await pr.textContent("[data-testid=err-book]")) === "");
      const listed = `#${b.id} bob: ${from.slice(0, 10)} ${from.slice(11, 16)} UTC → ${to.slice(0, 10)} ${to.slice(11, 16)} UTC`;
      await waitFor("ada's page lists it", async () => (await pa.textContent("[data-testid=booking]")) === listed);
      assert.equal(await pa.locator("[data-testid=booking-cancel]").count(), 0, "an operator's page offers to cancel");
      // root cancels it from the list
      await waitFor("root's cancel button", () => pr.isVisible(`[data-testid=booking-cancel][data-cancel="${b.id}"]`));
      await pr.click(`[data-testid=booking-cancel][data-cancel="${b.id}"]`);
      await waitFor("cancelled", async () => (await bookings()).length === 0);
      await waitFor("ada's page: no bookings", async () => (await pa.textContent("[data-testid=bookings]")) === "");
      await pr.screenshot({ path: join(out, "11-booking-form.png"), fullPage: true });
    });
  });

  test("a booking: only the booked person's page may control the rig, the others say why and wait, the line resumes after it", async () => {
    await withRig(browser, async (srv, page) => {
      const [pa, pb] = [await page(OPERATOR, "ada"), await page(OPERATOR2, "bob")];
      await pa.click("[data-testid=take]");
      await waitFor("ada holds control", async () => (await standing(pa)) === "holder");
      // root books the rig for bob from 3 s to 9 s from now
      const at = (s) => new Date(Math.round(Date.now() / 1000 + s) * 1000).toISOString().replace(/\.\d+Z$/, "Z");
      const booked = await api(srv.base, "/api/v1/book", {
        method: "POST",
        headers: { "Content-Type": "application/json", Authorization: `Bearer ${ADMIN}` },
        body: JSON.stringify({ schema: 1, action: "add", for: "bob", from: at(3), to: at(9) }),
      });
      assert.equal(booked.status, 200, JSON.stringify(booked.body));
      for (const p of [pa, pb]) {
        await waitFor("the booking listed", async () => /^#\d+ bob: \d{4}-\d\d-\d\d \d\d:\d\d UTC → .* UTC$/.test((await p.textContent("[data-testid=booking]")) ?? ""));
      }
      // it begins: ada's page says the rig is booked for bob, bob's page may control it
      await waitFor("ada's page: booked for bob", async () => (await standing(pa)) === "booked", 10000);
      assert.match(await why(pa), /^The rig is booked for bob until \d{4}-\d\d-\d\d \d\d:\d\d UTC: only they \(and admins\) may control it now\. Join the line for after the booking\.$/);
      for (const id of WRITES) assert.ok(await pa.isDisabled(`[data-testid=${id}]`), `${id} enabled for ada during bob's booking`);
      await waitFor("bob's page: booked for him", async () => /booked for you/.test(await why(pb)));
      for (const id of WRITES) assert.ok(!(await pb.isDisabled(`[data-testid=${id}]`)), `${id} disabled for bob in his booking`);
      assert.match(await pb.textContent("[data-testid=booking]"), /\(now\)$/);
      // ada waits for after it; bob's page drives the rig
      await pa.click("[data-testid=queue-join]");
      await waitFor("ada in line for after the booking", async () => /You are number 1 in line for after the booking/.test(await why(pa)));
      await switchMethod(pb, srv.base);
      await waitFor("bob holds control", async () => (await standing(pb)) === "holder");
      await pb.screenshot({ path: join(out, "10-booking.png"), fullPage: true });
      // it ends: bob's holding with it, and the line resumes with ada
      await waitFor("ada's turn after the booking", async () => (await standing(pa)) === "holder", 15000);
      await waitFor("bob's page: ada holds control", async () => (await standing(pb)) === "held");
      assert.equal(await pb.textContent("[data-testid=bookings]"), "");
      const ev = await events(pa);
      assert.match(ev, /lease\.booking_began\]/);
      assert.match(ev, /lease\.booking_ended\]/);
      assert.match(ev, /lease\.granted\]: the lease is granted to ada/);
    });
  });
}
