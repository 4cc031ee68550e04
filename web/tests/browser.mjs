// Browser tests of the dashboard (issues 5, 11, 16, 17): headless Debian
// Chromium through playwright-core against the real fingerlab-server on the
// twin. Screenshots of the main views go to web/test-output/.
//
//   node tests/browser.mjs            (after `npm run build` and `cargo build -p fingerlab-server`)
//
// Env: FINGERLAB_SERVER (server binary; default ../target/debug/fingerlab-server),
//      CHROMIUM (default /usr/bin/chromium),
//      FINGERLAB_BROWSER_ONLY (a regular expression: only the tests whose names match; the
//      tests on the first server build on each other, the others stand alone).
//
// Nothing here waits a fixed time before it counts: every wait is for a
// condition with a deadline (harness.mjs `waitFor`), and a run must
// complete (`runToCompletion`: a stall of the machine that trips the
// deadline watchdog is said and rerun once, anything else fails).

import { mkdirSync, rmSync } from "node:fs";
import { join } from "node:path";
import assert from "node:assert/strict";
import { chromium } from "playwright-core";
import { ADMIN, OPERATOR, OPERATOR2, VIEWER, api, runToCompletion, startServer, status, waitFor, web } from "./harness.mjs";
import { securityTests, watchCsp } from "./security.mjs";
import { layoutTests } from "./layout.mjs";
import { labTests } from "./lab.mjs";
import { sessionTests } from "./sessions.mjs";

const chromiumBin = process.env.CHROMIUM ?? "/usr/bin/chromium";
const out = join(web, "test-output");
mkdirSync(out, { recursive: true });

const settable = (s) => JSON.stringify({ method: s.method, gains: s.gains, reference: s.reference, run: s.run, lease: s.lease?.holder ?? null });

// a staircase: 0.3 rad, then 0.8, then 0.5, 4 s each (linear, with 1 ms jumps)
const STAIRS = "t_s,angle_rad\n0,0.3\n3.999,0.3\n4,0.8\n7.999,0.8\n8,0.5\n12,0.5\n";

const tests = [];
const test = (name, f) => tests.push([name, f]);

/** The plotted samples of run number `run`: indices into the live plots' window. */
const samplesOf = (page, run) =>
  page.evaluate((r) => window.fingerlab.samples().run.flatMap((x, i) => (x === r ? [i] : [])), run);

const server = await startServer();
const launchArgs = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking", "--disable-component-update", "--disable-sync"];
const browser = await chromium.launch({ executablePath: chromiumBin, headless: true, args: launchArgs });
const context = await browser.newContext({ viewport: { width: 1400, height: 1100 } });
const base = server.base;
const page = await context.newPage();
const logs = [];
page.on("console", (m) => logs.push(m.text()));
page.on("pageerror", (e) => logs.push(`pageerror: ${e.message}`));
await watchCsp(page);

test("the page loads under its CSP and the plots receive every sample", async () => {
  await page.goto(base + "/");
  await page.waitForSelector("body[data-ready='1']", { timeout: 20000 });
  await page.fill("[data-testid=token]", OPERATOR);
  await page.click("#login-btn");
  await waitFor("operator role", async () => (await page.textContent("[data-testid=role]")).includes("operating as ada"));
  await waitFor("live connection", async () => (await page.textContent("[data-testid=connection]")) === "live");
  const n0 = await page.evaluate(() => window.fingerlab.received());
  // 100 Hz loop, every sample asked for: 150 more samples, each loop step in order
  await waitFor("150 more samples", async () => (await page.evaluate(() => window.fingerlab.received())) >= n0 + 150, 15000);
  assert.equal(await page.evaluate(() => window.fingerlab.gaps()), 0, "loop steps missing in the page");
  assert.equal(await page.textContent("#dropped"), "0");
  const d = await page.evaluate(() => window.fingerlab.plots().angle);
  assert.ok(d[0].length >= 150 && d[2].every((v) => typeof v === "number"), "angle samples in the plot");
  assert.deepEqual(logs.filter((l) => l.startsWith("pageerror")), []);
  assert.deepEqual(await page.evaluate(() => window.__csp), [], "CSP violations (uPlot, Vite's output)");
  assert.ok(await page.$("#plot-angle .uplot canvas"), "uPlot drew under the CSP");
  // uPlot's stylesheet came from the server (a style the CSP refused would leave its legend unstyled)
  assert.equal(await page.$eval("#plot-angle .uplot", (e) => getComputedStyle(e).width.endsWith("px") && getComputedStyle(e.querySelector(".u-legend")).textAlign), "center");
  await page.screenshot({ path: join(out, "1-live.png"), fullPage: true });
});

test("a staircase dropped on the page runs to completion and the plotted angle follows it", async () => {
  await page.evaluate((text) => {
    const dt = new DataTransfer();
    dt.items.add(new File([text], "stairs.csv", { type: "text/csv" }));
    const drop = document.querySelector("[data-testid=drop]");
    drop.dispatchEvent(new DragEvent("dragover", { dataTransfer: dt, bubbles: true, cancelable: true }));
    drop.dispatchEvent(new DragEvent("drop", { dataTransfer: dt, bubbles: true, cancelable: true }));
  }, STAIRS);
  await waitFor("reference installed", async () => (await page.textContent("[data-testid=ref-info]")).includes("installed stairs.csv: 6 points"));
  assert.equal((await status(base)).reference.points, 6);
  await page.fill("[data-testid=label]", "stairs-browser");
  const run = await runToCompletion(base, () => page.click("[data-testid=start]"), { what: "staircase" });
  // the plot window holds every sample of this run, and the checks read only those
  let seen = [];
  const idx = await waitFor(`all ${run.samples} samples of run ${run.run_id} in the plots`, async () => {
    seen = await samplesOf(page, run.run_number);
    return seen.length === run.samples && seen;
  }, 5000).catch((e) => {
    throw new Error(`${e.message}: ${seen.length} of them are`);
  });
  assert.ok(run.samples >= 1200, `${run.samples} samples in a 12 s run at 100 Hz`);
  const [, ref, angle] = await page.evaluate(() => window.fingerlab.plots().angle.slice(0, 3));
  // what the page plots is what the server recorded, sample for sample
  const csv = (await (await fetch(`${base}/api/v1/runs/${run.run_id}/samples.csv`)).text()).trim().split("\n");
  const cols = csv[0].split(",");
  const [ci, ca] = [cols.indexOf("reference_rad"), cols.indexOf("angle_rad")];
  const rec = csv.slice(1).map((l) => l.split(",").map(Number));
  assert.equal(rec.length, idx.length, "recorded vs plotted samples");
  idx.forEach((i, k) => {
    assert.ok(Math.abs(angle[i] - rec[k][ca]) < 1e-9 && Math.abs(ref[i] - rec[k][ci]) < 1e-9, `sample ${k}: plotted ${angle[i]}/${ref[i]}, recorded ${rec[k][ca]}/${rec[k][ci]}`);
  });
  // the end of each step of the uploaded staircase (STAIRS: 4 s each): the angle is within 0.1 rad of its level
  const dt = 1 / (await status(base)).timing.rate_hz;
  for (const [level, end] of [[0.3, 4], [0.8, 8], [0.5, 12]]) {
    const last = rec.filter((_, k) => k * dt > end - 0.4 && k * dt < end - 0.01);
    assert.ok(last.length > 30, `${last.length} samples before ${end} s`);
    const err = Math.max(...last.map((r) => Math.abs(r[ca] - level)));
    assert.ok(err < 0.1, `at the end of the ${level} rad step the angle is off by ${err.toFixed(3)} rad`);
  }
  await page.screenshot({ path: join(out, "2-staircase-run.png"), fullPage: true });
});

test("an invalid gain shows the server's error beside the field and changes nothing", async () => {
  const before = await status(base);
  const sent = [];
  const onRequest = (r) => r.method() === "POST" && r.url().endsWith("/gains") && sent.push(r.postData());
  page.on("request", onRequest);
  // out of the in-page bounds: refused in the page, nothing sent
  await page.fill("[data-testid=gain-kp]", "0.5");
  await waitFor("in-page error", async () => (await page.textContent("[data-testid=err-kp]")).includes("-1 < Kp < 0"));
  await page.click("[data-testid=gains-apply]");
  // within the bounds but below the reference's convergence bound: the server refuses
  await page.fill("[data-testid=gain-kp]", String(before.gains.kp));
  await page.fill("[data-testid=gain-lambda]", "0.05");
  await page.click("[data-testid=gains-apply]");
  await waitFor("server error beside lambda", async () => (await page.textContent("[data-testid=err-lambda]")).includes("gain.breaks_reference_bound"));
  page.off("request", onRequest);
  // one request went out, the second one: the page sent nothing for Kp 0.5
  assert.equal(sent.length, 1, `gains requests sent: ${JSON.stringify(sent)}`);
  assert.ok(JSON.parse(sent[0]).lambda === 0.05, `the one sent: ${sent[0]}`);
  assert.equal(settable(await status(base)), settable(before));
  await page.screenshot({ path: join(out, "3-gain-refused.png"), fullPage: true });
  await page.fill("[data-testid=gain-lambda]", String(before.gains.lambda));
});

test("the emergency stop sets the command to 0", async () => {
  // pressurised in a run; a run the deadline watchdog stopped first (a machine stall) is said and started once more
  let runId;
  for (let attempt = 1; ; attempt++) {
    const before = (await status(base)).run.run_id;
    await page.click("[data-testid=start]");
    runId = await waitFor("a new run", async () => {
      const id = (await status(base)).run.run_id;
      return id !== before && id;
    });
    const outcome = await waitFor("pressurised in the run", async () => {
      const p = await page.evaluate(() => window.fingerlab.plots().pressure[1]);
      if (p.length > 0 && p[p.length - 1] > 1.0) return "pressurised";
      const st = await status(base);
      return !st.run.active && (st.safety.code ?? "ended");
    });
    if (outcome === "pressurised") break;
    if (outcome === "safety.deadline_missed" && attempt === 1) {
      console.log("  the deadline watchdog stopped the run before the e-stop (safety.deadline_missed: the machine stalled the loop); starting it once more");
      continue;
    }
    throw new Error(`the run ended before it was pressurised: ${outcome}`);
  }
  const lastSeq = await page.evaluate(() => window.fingerlab.lastSeq());
  await page.click("[data-testid=estop]");
  await waitFor("safe state", async () => (await page.textContent("[data-testid=safety]")) === "safety: tripped");
  const st = await status(base);
  assert.equal(st.safety.code, "safety.estop");
  assert.equal(st.run.active, false);
  // every sample after the run's last (the trip's step) reached the page at 0 kPa, 60 of them at least
  const number = (await api(base, `/api/v1/runs/${runId}`)).body.run_number;
  const afterRun = () => page.evaluate((r) => {
    const runOf = window.fingerlab.samples().run;
    const end = runOf.lastIndexOf(r);
    return end < 0 ? null : window.fingerlab.plots().pressure[1].slice(end + 1);
  }, number);
  await waitFor("60 samples after the e-stopped run", async () => ((await afterRun()) ?? []).length >= 60, 10000);
  const after = await afterRun();
  assert.ok(after !== null, `no sample of run ${number} in the plots`);
  assert.ok(after.every((c) => c === 0), `a command after the estop is not 0: ${after.filter((c) => c !== 0)}`);
  assert.ok((await page.evaluate(() => window.fingerlab.lastSeq())) > lastSeq, "samples came after the e-stop");
  assert.equal(await page.textContent("[data-testid=command-now]"), "0.000 kPa");
  assert.ok((await page.textContent("[data-testid=safety-reason]")).includes("safety.estop"));
  await page.screenshot({ path: join(out, "4-estop.png"), fullPage: true });
});

test("runs are listed, downloadable, and compared (Fig. 18)", async () => {
  await page.click("#runs-refresh");
  await waitFor("two runs listed", async () => (await page.$$("#runs-table tbody tr")).length >= 2);
  // located afresh each time: the list is redrawn when a run ends (and keeps what was ticked)
  const boxes = page.locator("#runs-table tbody input[type=checkbox]");
  for (const i of [0, 1]) await boxes.nth(i).check();
  await page.click("#runs-refresh");
  await waitFor("the ticked runs still ticked after the list is redrawn", async () => (await page.$$("#runs-table tbody input:checked")).length === 2);
  await page.click("[data-testid=compare]");
  await waitFor("scores table", async () => (await page.$$("#scores tr")).length === 3);
  assert.ok(await page.$("#plot-compare .uplot"), "comparison plot drawn");
  const rmse = await page.$$eval("#scores tr td:nth-child(2)", (tds) => tds.map((td) => Number(td.textContent)));
  // the table's RMSE is the server's score of each ticked run, to the 4 digits shown
  const ticked = await page.$$eval("#runs-table tbody input:checked", (bs) => bs.map((b) => b.value));
  const served = [];
  for (const id of ticked) served.push((await api(base, `/api/v1/runs/${id}/scores`)).body.measured.rmse_rad);
  assert.equal(rmse.length, 2, `RMSE cells: ${rmse}`);
  assert.deepEqual(rmse, served.map((v) => Number(v.toFixed(4))), `RMSE cells ${rmse}, the server's ${served}`);
  const href = await page.getAttribute("#runs-table tbody tr a", "href");
  const csv = await fetch(base + href);
  assert.equal(csv.status, 200);
  assert.ok((await csv.text()).startsWith("t_s,"));
  await page.screenshot({ path: join(out, "5-runs-compare.png"), fullPage: true });
});

test("a viewer cannot change anything", async () => {
  const viewer = await context.newPage();
  await viewer.goto(base + "/");
  await viewer.waitForSelector("body[data-ready='1']");
  await viewer.fill("[data-testid=token]", VIEWER);
  await viewer.click("#login-btn");
  await waitFor("read-only", async () => (await viewer.textContent("[data-testid=role]")).startsWith("read-only"));
  const before = await status(base);
  for (const id of ["estop", "start", "stop", "gains-apply", "method-apply", "preset-apply", "file", "gain-kp", "take"]) {
    assert.ok(await viewer.isDisabled(`[data-testid=${id}]`), `${id} is enabled for a viewer`);
  }
  // a drop does nothing, and a write sent anyway is refused by the server
  await viewer.evaluate((text) => {
    const dt = new DataTransfer();
    dt.items.add(new File([text], "x.csv", { type: "text/csv" }));
    document.querySelector("[data-testid=drop]").dispatchEvent(new DragEvent("drop", { dataTransfer: dt, bubbles: true, cancelable: true }));
  }, "t_s,angle_rad\n0,0.1\n");
  const r = await viewer.evaluate(async () => {
    const res = await fetch("/api/v1/estop", { method: "POST", headers: { Authorization: `Bearer ${sessionStorage.getItem("fingerlab.token")}` } });
    return [res.status, (await res.json()).code];
  });
  assert.deepEqual(r, [403, "auth.forbidden"]);
  // the server heard the refused write (its event reached the page) and nothing changed
  await waitFor("the refusal's event", async () => (await viewer.textContent("[data-testid=events]")).includes("auth.forbidden"));
  assert.equal(settable(await status(base)), settable(before));
  // no token at all: read-only too
  await viewer.click("#logout-btn");
  await waitFor("anonymous read-only", async () => (await viewer.textContent("[data-testid=role]")).startsWith("read-only"));
  assert.ok(await viewer.isDisabled("[data-testid=estop]"));
  await viewer.screenshot({ path: join(out, "6-viewer.png"), fullPage: true });
  await viewer.close();
});

test("at a 1 kHz loop the plots get every sample and the page keeps up", async () => {
  const fast = await startServer({ rate: 1000 });
  const p = await context.newPage();
  try {
    await p.goto(fast.base + "/");
    await p.waitForSelector("body[data-ready='1']");
    await waitFor("live", async () => (await p.textContent("[data-testid=connection]")) === "live");
    const a = await p.evaluate(() => ({ n: window.fingerlab.received(), seq: window.fingerlab.lastSeq(), at: performance.now() }));
    // 3000 loop steps later: every one reached the page, in order, none dropped
    const b = await waitFor("3000 more samples", () => p.evaluate((n0) => {
      const n = window.fingerlab.received();
      return n >= n0 + 3000 && { n, seq: window.fingerlab.lastSeq(), at: performance.now() };
    }, a.n), 30000);
    assert.equal(await p.evaluate(() => window.fingerlab.gaps()), 0, "loop steps missing in the page");
    assert.equal(b.n - a.n, b.seq - a.seq, "samples received vs loop steps");
    assert.equal(await p.textContent("#dropped"), "0");
    // the page is not falling behind: it reaches the step the loop is at now
    const steps = (await status(fast.base)).timing.steps;
    await waitFor(`the page at loop step ${steps}`, async () => (await p.evaluate(() => window.fingerlab.lastSeq())) >= steps - 1, 5000);
    // the plots draw the window (20 s of samples once filled, here at least the 3000)
    await waitFor("3000 samples drawn", () => p.evaluate(() => window.fingerlab.plots().angle[0].length >= 3000), 5000);
    console.log(`  1 kHz loop: ${((b.n - a.n) / ((b.at - a.at) / 1000)).toFixed(0)} samples/s in the page, every loop step`);
  } finally {
    await p.close();
    await fast.stop();
    rmSync(fast.dir, { recursive: true, force: true });
  }
});

test("the camera view shows the frames with the markers, and the twin's true angle beside the measurement", async () => {
  const cam = await startServer({ camera: true });
  const p = await context.newPage();
  try {
    await p.goto(cam.base + "/");
    await p.waitForSelector("body[data-ready='1']");
    await waitFor("a camera frame", () => p.evaluate(() => {
      const img = document.querySelector("[data-testid=camera-img]");
      return !img.hidden && img.complete && img.naturalWidth > 0;
    }));
    const r = await fetch(cam.base + "/api/v1/camera.jpg");
    assert.equal(r.headers.get("content-type"), "image/jpeg");
    await p.fill("[data-testid=token]", OPERATOR);
    await p.click("#login-btn");
    await waitFor("operator role", async () => (await p.textContent("[data-testid=role]")).includes("operating as ada"));
    await p.selectOption("[data-testid=preset]", "staircase");
    await p.click("[data-testid=preset-apply]");
    await waitFor("preset installed", async () => (await p.textContent("[data-testid=ref-info]")).includes("installed staircase"));
    for (let attempt = 1; ; attempt++) {
      const before = (await status(cam.base)).run.run_id;
      await p.click("[data-testid=start]");
      const id = await waitFor("a new run", async () => {
        const s = await status(cam.base);
        return s.run.run_id !== before && s.run.run_id;
      });
      const number = (await api(cam.base, `/api/v1/runs/${id}`)).body.run_number;
      // 5 s of the run measured through the camera, the run still active and safe
      const ready = await waitFor("5 s of the run in the page", async () => {
        const s = await status(cam.base);
        if (!s.run.active || s.safety.state !== "ok") return s.safety.code ?? "ended";
        return (await samplesOf(p, number)).length >= 5 * s.timing.rate_hz && "ready";
      }, 30000);
      if (ready === "ready") break;
      if (ready === "safety.deadline_missed" && attempt === 1) {
        console.log("  the deadline watchdog stopped the camera run (safety.deadline_missed: the machine stalled the loop); running it once more");
        continue;
      }
      throw new Error(`the camera run ended before 5 s: ${ready}`);
    }
    const truth = await p.textContent("#truth-now");
    const measured = await p.textContent("#angle-now");
    // the values read belong to a run that was still active and safe
    const s = await status(cam.base);
    assert.ok(s.run.active && s.safety.state === "ok", `the run ended meanwhile: ${s.safety.code}`);
    assert.ok(truth.endsWith("rad") && measured.endsWith("rad"), `${measured} / ${truth}`);
    assert.ok(Math.abs(parseFloat(truth) - parseFloat(measured)) < 0.2, `measured ${measured}, truth ${truth}`);
    await p.screenshot({ path: join(out, "7-camera.png") });
  } finally {
    await p.close();
    await cam.stop();
    rmSync(cam.dir, { recursive: true, force: true });
  }
});

test("an idle rig whose camera stops is shown degraded in amber, not tripped, and recovers", async () => {
  const cam = await startServer({ camera: true });
  const p = await context.newPage();
  let pid = null;
  try {
    await p.goto(cam.base + "/");
    await p.waitForSelector("body[data-ready='1']");
    await waitFor("the camera calibrated and safety ok", async () => {
      const s = await status(cam.base);
      return s.camera.calibrated && s.safety.state === "ok" && (await p.textContent("[data-testid=safety]")) === "safety: ok";
    }, 30000);
    pid = (await status(cam.base)).camera.process_id;
    assert.ok(Number.isInteger(pid), `the camera's pid: ${pid}`);
    process.kill(pid, "SIGSTOP");
    await waitFor("degraded on the page", async () => (await p.textContent("[data-testid=safety]")) === "safety: degraded", 10000);
    const badge = p.locator("[data-testid=safety]");
    assert.equal(await badge.getAttribute("class"), "badge warn");
    const amber = await badge.evaluate((e) => getComputedStyle(e).backgroundColor);
    assert.equal(amber, "rgb(251, 227, 166)");
    assert.ok((await p.textContent("[data-testid=safety-reason]")).includes("safety.camera_stale"));
    const s = await status(cam.base);
    assert.deepEqual([s.safety.state, s.safety.trips], ["degraded", 0]);
    await p.screenshot({ path: join(out, "7b-camera-degraded.png") });
    process.kill(pid, "SIGCONT");
    pid = null;
    await waitFor("ok again on the page", async () => (await p.textContent("[data-testid=safety]")) === "safety: ok", 15000);
    assert.equal(await badge.getAttribute("class"), "badge ok");
  } finally {
    if (pid !== null) process.kill(pid, "SIGCONT");
    await p.close();
    await cam.stop();
    rmSync(cam.dir, { recursive: true, force: true });
  }
});

securityTests(test, { browser, server, out });
layoutTests(test, { page, out });
labTests(test, { chromiumBin, launchArgs, out });
sessionTests(test, { browser, out });

const results = [];
try {
  const only = process.env.FINGERLAB_BROWSER_ONLY ? new RegExp(process.env.FINGERLAB_BROWSER_ONLY) : null;
  for (const [name, f] of tests.filter(([name]) => !only || only.test(name))) {
    const t0 = Date.now();
    try {
      await f();
      results.push([name, "ok"]);
      console.log(`test ${name} ... ok (${Date.now() - t0} ms)`);
    } catch (e) {
      results.push([name, "FAILED"]);
      console.log(`test ${name} ... FAILED\n${e.stack ?? e}`);
    }
  }
  // no token in the server's output
  for (const t of [OPERATOR, OPERATOR2, VIEWER, ADMIN]) assert.ok(!server.printed().includes(t), `token ${t} in the server output`);
} finally {
  await context.close();
  await browser.close();
  await server.stop();
  rmSync(server.dir, { recursive: true, force: true });
}

const failed = results.filter((r) => r[1] !== "ok");
console.log(`\nscreenshots in ${out}`);
console.log(`browser: ${results.length - failed.length} passed, ${failed.length} failed`);
process.exit(failed.length ? 1 : 0);
