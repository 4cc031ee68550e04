// Browser tests of the dashboard (issue 5, Show): headless Debian Chromium
// through playwright-core against the real fingerlab-server on the twin.
// Screenshots of the main views go to web/test-output/.
//
//   node tests/browser.mjs            (after `npm run build` and `cargo build -p fingerlab-server`)
//
// Env: FINGERLAB_SERVER (server binary; default ../target/debug/fingerlab-server),
//      CHROMIUM (default /usr/bin/chromium).

import { spawn, execFileSync } from "node:child_process";
import { mkdtempSync, mkdirSync, writeFileSync, rmSync } from "node:fs";
import { createServer } from "node:net";
import { tmpdir } from "node:os";
import { join, resolve, dirname } from "node:path";
import { fileURLToPath } from "node:url";
import assert from "node:assert/strict";
import { chromium } from "playwright-core";

const here = dirname(fileURLToPath(import.meta.url));
const web = resolve(here, "..");
const serverBin = process.env.FINGERLAB_SERVER ?? resolve(web, "../target/debug/fingerlab-server");
const chromiumBin = process.env.CHROMIUM ?? "/usr/bin/chromium";
const out = join(web, "test-output");
mkdirSync(out, { recursive: true });

const freePort = () =>
  new Promise((ok) => {
    const s = createServer();
    s.listen(0, "127.0.0.1", () => {
      const p = s.address().port;
      s.close(() => ok(p));
    });
  });

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

async function waitFor(what, f, timeoutMs = 20000) {
  const end = Date.now() + timeoutMs;
  for (;;) {
    const v = await f();
    if (v) return v;
    if (Date.now() > end) throw new Error(`timed out waiting for ${what}`);
    await sleep(100);
  }
}

const hash = (t) => execFileSync(serverBin, ["hash-token", t]).toString().trim();

/** The server on the twin: measured by the twin's model at 100 Hz, or (`camera`) through the camera process at its 30 frames/s. */
async function startServer(camera = false, rate = 100) {
  const dir = mkdtempSync(join(tmpdir(), "fingerlab-browser-"));
  const [zport, hport] = [await freePort(), await freePort()];
  const config = join(dir, "server.toml");
  writeFileSync(
    config,
    `rig = "twin"\n${camera ? "" : `rate_hz = ${rate.toFixed(1)}\nmeasurement = "twin"\n`}data_dir = ${JSON.stringify(join(dir, "data"))}\n` +
      `[[tokens]]\nname = "ada"\nrole = "operator"\nsha256 = "${hash("ada-token")}"\n` +
      `[[tokens]]\nname = "vic"\nrole = "viewer"\nsha256 = "${hash("vic-token")}"\n` +
      `[zenoh]\nlisten = ["tcp/127.0.0.1:${zport}"]\n[http]\nlisten = "127.0.0.1:${hport}"\nweb_dir = ${JSON.stringify(join(web, "dist"))}\n`,
  );
  const child = spawn(serverBin, ["--config", config], { stdio: ["ignore", "pipe", "pipe"] });
  let printed = "";
  child.stderr.on("data", (d) => (printed += d));
  await new Promise((ok, fail) => {
    const timer = setTimeout(() => fail(new Error(`server not ready: ${printed}`)), 30000);
    child.stdout.on("data", (d) => {
      printed += d;
      if (printed.includes("\nready")) {
        clearTimeout(timer);
        ok();
      }
    });
    child.on("exit", (c) => fail(new Error(`server exited ${c}: ${printed}`)));
  });
  return { child, dir, base: `http://127.0.0.1:${hport}`, printed: () => printed };
}

async function api(base, path, init = {}) {
  const r = await fetch(base + path, init);
  return { status: r.status, body: await r.json() };
}

const settable = (s) => JSON.stringify({ method: s.method, gains: s.gains, reference: s.reference, run: s.run, lease: s.lease?.holder ?? null });

// a staircase: 0.3 rad, then 0.8, then 0.5, 4 s each (linear, with 1 ms jumps)
const STAIRS = "t_s,angle_rad\n0,0.3\n3.999,0.3\n4,0.8\n7.999,0.8\n8,0.5\n12,0.5\n";

const results = [];
async function test(name, f) {
  const t0 = Date.now();
  try {
    await f();
    results.push([name, "ok", Date.now() - t0]);
    console.log(`test ${name} ... ok (${Date.now() - t0} ms)`);
  } catch (e) {
    results.push([name, "FAILED", Date.now() - t0]);
    console.log(`test ${name} ... FAILED\n${e.stack ?? e}`);
  }
}

const server = await startServer();
const profile = mkdtempSync(join(tmpdir(), "fingerlab-chromium-"));
const context = await chromium.launchPersistentContext(profile, {
  executablePath: chromiumBin,
  headless: true,
  args: ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking", "--disable-component-update", "--disable-sync"],
  viewport: { width: 1400, height: 1100 },
});
const base = server.base;

try {
  const page = context.pages()[0] ?? (await context.newPage());
  const logs = [];
  page.on("console", (m) => logs.push(m.text()));
  page.on("pageerror", (e) => logs.push(`pageerror: ${e.message}`));

  await test("the page loads and the plots receive data", async () => {
    await page.goto(base + "/");
    await page.waitForSelector("body[data-ready='1']", { timeout: 20000 });
    await page.fill("[data-testid=token]", "ada-token");
    await page.click("#login-btn");
    await waitFor("operator role", async () => (await page.textContent("[data-testid=role]")).includes("operating as ada"));
    await waitFor("live connection", async () => (await page.textContent("[data-testid=connection]")) === "live");
    const n0 = await page.evaluate(() => window.fingerlab.received());
    await sleep(1500);
    const n1 = await page.evaluate(() => window.fingerlab.received());
    // 100 Hz loop, every sample asked for: about 150 in 1.5 s
    assert.ok(n1 - n0 > 100, `only ${n1 - n0} samples in 1.5 s`);
    const d = await page.evaluate(() => window.fingerlab.plots().angle);
    assert.ok(d[0].length > 100 && d[2].every((v) => typeof v === "number"), "angle samples in the plot");
    assert.deepEqual(logs.filter((l) => l.startsWith("pageerror")), []);
    await page.screenshot({ path: join(out, "1-live.png"), fullPage: true });
  });

  await test("a staircase dropped on the page runs and the plotted angle follows it", async () => {
    await page.evaluate((text) => {
      const dt = new DataTransfer();
      dt.items.add(new File([text], "stairs.csv", { type: "text/csv" }));
      const drop = document.querySelector("[data-testid=drop]");
      drop.dispatchEvent(new DragEvent("dragover", { dataTransfer: dt, bubbles: true, cancelable: true }));
      drop.dispatchEvent(new DragEvent("drop", { dataTransfer: dt, bubbles: true, cancelable: true }));
    }, STAIRS);
    await waitFor("reference installed", async () => (await page.textContent("[data-testid=ref-info]")).includes("installed stairs.csv: 6 points"));
    const st = (await api(base, "/api/v1/status")).body;
    assert.equal(st.reference.points, 6);
    await page.fill("[data-testid=label]", "stairs-browser");
    // a busy machine can trip the deadline watchdog (3 missed periods in a row): run again, up to 3 times
    for (let attempt = 1; ; attempt++) {
      await page.click("[data-testid=start]");
      await waitFor("run active", async () => (await api(base, "/api/v1/status")).body.run.active, 5000);
      await waitFor("run done", async () => !(await api(base, "/api/v1/status")).body.run.active, 20000);
      const runs = (await api(base, "/api/v1/runs")).body;
      const last = runs[runs.length - 1];
      if (last.status === "completed" || attempt === 3) break;
      console.log(`  run ${last.run_id} ${last.status} (${last.stop_code}); again`);
    }
    await sleep(300);
    const [t, ref, angle] = await page.evaluate(() => window.fingerlab.plots().angle.slice(0, 3));
    // the end of each step: the plotted angle is within 0.1 rad of the reference
    for (const level of [0.3, 0.8, 0.5]) {
      const idx = ref.map((r, i) => (r !== null && Math.abs(r - level) < 1e-9 ? i : -1)).filter((i) => i >= 0);
      assert.ok(idx.length > 200, `${idx.length} samples at ${level}`);
      const tail = idx.slice(-40);
      const err = Math.max(...tail.map((i) => Math.abs(angle[i] - ref[i])));
      assert.ok(err < 0.1, `at the end of the ${level} rad step the angle is off by ${err.toFixed(3)} rad`);
    }
    assert.ok(t.length > 1000);
    await page.screenshot({ path: join(out, "2-staircase-run.png"), fullPage: true });
  });

  await test("an invalid gain shows the server's error beside the field and changes nothing", async () => {
    const before = (await api(base, "/api/v1/status")).body;
    // out of the in-page bounds: refused in the page, nothing sent
    await page.fill("[data-testid=gain-kp]", "0.5");
    await waitFor("in-page error", async () => (await page.textContent("[data-testid=err-kp]")).includes("-1 < Kp < 0"));
    await page.click("[data-testid=gains-apply]");
    // within the bounds but below the reference's convergence bound: the server refuses
    await page.fill("[data-testid=gain-kp]", String(before.gains.kp));
    await page.fill("[data-testid=gain-lambda]", "0.05");
    await page.click("[data-testid=gains-apply]");
    await waitFor("server error beside lambda", async () => (await page.textContent("[data-testid=err-lambda]")).includes("gain.breaks_reference_bound"));
    const after = (await api(base, "/api/v1/status")).body;
    assert.equal(settable(after), settable(before));
    await page.screenshot({ path: join(out, "3-gain-refused.png"), fullPage: true });
    await page.fill("[data-testid=gain-lambda]", String(before.gains.lambda));
  });

  await test("the emergency stop sets the command to 0", async () => {
    await page.click("[data-testid=start]");
    await waitFor("pressurised", async () => {
      // a busy machine can trip the deadline watchdog (3 missed periods in a row): start again
      const st = (await api(base, "/api/v1/status")).body;
      if (!st.run.active && st.safety.code === "safety.deadline_missed") await page.click("[data-testid=start]");
      const p = await page.evaluate(() => window.fingerlab.plots().pressure[1]);
      return p.length > 0 && p[p.length - 1] > 1.0;
    });
    await page.click("[data-testid=estop]");
    await waitFor("safe state", async () => (await page.textContent("[data-testid=safety]")) === "safety: tripped");
    const st = (await api(base, "/api/v1/status")).body;
    assert.equal(st.safety.code, "safety.estop");
    assert.equal(st.run.active, false);
    await sleep(500);
    const cmd = await page.evaluate(() => window.fingerlab.plots().pressure[1].slice(-30));
    assert.ok(cmd.every((c) => c === 0), `command after the estop: ${cmd}`);
    assert.equal(await page.textContent("[data-testid=command-now]"), "0.000 kPa");
    assert.ok((await page.textContent("[data-testid=safety-reason]")).includes("safety.estop"));
    await page.screenshot({ path: join(out, "4-estop.png"), fullPage: true });
  });

  await test("runs are listed, downloadable, and compared (Fig. 18)", async () => {
    await page.click("#runs-refresh");
    await waitFor("two runs listed", async () => (await page.$$("#runs-table tbody tr")).length >= 2);
    const boxes = await page.$$("#runs-table tbody input[type=checkbox]");
    for (const b of boxes.slice(0, 2)) await b.check();
    await page.click("[data-testid=compare]");
    await waitFor("scores table", async () => (await page.$$("#scores tr")).length === 3);
    assert.ok(await page.$("#plot-compare .uplot"), "comparison plot drawn");
    const href = await page.getAttribute("#runs-table tbody tr a", "href");
    const csv = await fetch(base + href);
    assert.equal(csv.status, 200);
    assert.ok((await csv.text()).startsWith("t_s,"));
    await page.screenshot({ path: join(out, "5-runs-compare.png"), fullPage: true });
  });

  await test("a viewer cannot change anything", async () => {
    const viewer = await context.newPage();
    await viewer.goto(base + "/");
    await viewer.waitForSelector("body[data-ready='1']");
    await viewer.fill("[data-testid=token]", "vic-token");
    await viewer.click("#login-btn");
    await waitFor("read-only", async () => (await viewer.textContent("[data-testid=role]")).startsWith("read-only"));
    const before = (await api(base, "/api/v1/status")).body;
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
    await sleep(300);
    assert.equal(settable((await api(base, "/api/v1/status")).body), settable(before));
    // no token at all: read-only too
    await viewer.click("#logout-btn");
    await waitFor("anonymous read-only", async () => (await viewer.textContent("[data-testid=role]")).startsWith("read-only"));
    assert.ok(await viewer.isDisabled("[data-testid=estop]"));
    await viewer.screenshot({ path: join(out, "6-viewer.png"), fullPage: true });
    await viewer.close();
  });

  await test("at a 1 kHz loop the plots get every sample and the page keeps up", async () => {
    const fast = await startServer(false, 1000);
    const p = await context.newPage();
    try {
      await p.goto(fast.base + "/");
      await p.waitForSelector("body[data-ready='1']");
      await waitFor("live", async () => (await p.textContent("[data-testid=connection]")) === "live");
      await sleep(500);
      const a = await p.evaluate(() => ({ n: window.fingerlab.received(), seq: window.fingerlab.lastSeq() }));
      // animation frames meanwhile: the tab is not falling behind
      const frames = await p.evaluate(() => new Promise((ok) => { let n = 0; const end = performance.now() + 3000; const f = () => { n++; if (performance.now() < end) requestAnimationFrame(f); else ok(n); }; requestAnimationFrame(f); }));
      const b = await p.evaluate(() => ({ n: window.fingerlab.received(), seq: window.fingerlab.lastSeq() }));
      // every loop step reached the page (the loop itself may skip slots on a busy machine: those have no seq)
      const share = (b.n - a.n) / (b.seq - a.seq);
      assert.ok(share > 0.99, `${b.n - a.n} samples for ${b.seq - a.seq} loop steps`);
      const st = (await api(fast.base, "/api/v1/status")).body;
      assert.ok(st.timing.steps - b.seq < 500, `the page is ${st.timing.steps - b.seq} steps behind the loop`);
      const rate = ((b.n - a.n) / 3);
      assert.ok(frames > 30, `only ${frames} animation frames in 3 s`);
      const seq = await p.evaluate(() => window.fingerlab.plots().angle[0].length);
      assert.ok(seq > 2500, `${seq} samples in the plot`);
      assert.equal(await p.textContent("#dropped"), "0");
      console.log(`  1 kHz loop: ${rate.toFixed(0)} samples/s in the page (${(share * 100).toFixed(1)} % of the loop's steps), ${frames} frames in 3 s`);
    } finally {
      await p.close();
      fast.child.kill("SIGTERM");
      rmSync(fast.dir, { recursive: true, force: true });
    }
  });

  await test("the camera view shows the frames with the markers, and the twin's true angle beside the measurement", async () => {
    const cam = await startServer(true);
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
      await p.fill("[data-testid=token]", "ada-token");
      await p.click("#login-btn");
      await waitFor("operator role", async () => (await p.textContent("[data-testid=role]")).includes("operating as ada"));
      await p.selectOption("[data-testid=preset]", "staircase");
      await p.click("[data-testid=preset-apply]");
      await waitFor("preset installed", async () => (await p.textContent("[data-testid=ref-info]")).includes("installed staircase"));
      await p.click("[data-testid=start]");
      await sleep(8000);
      const truth = await p.textContent("#truth-now");
      const measured = await p.textContent("#angle-now");
      assert.ok(truth.endsWith("rad") && measured.endsWith("rad"), `${measured} / ${truth}`);
      assert.ok(Math.abs(parseFloat(truth) - parseFloat(measured)) < 0.2, `measured ${measured}, truth ${truth}`);
      await p.screenshot({ path: join(out, "7-camera.png") });
    } finally {
      await p.close();
      cam.child.kill("SIGTERM");
      rmSync(cam.dir, { recursive: true, force: true });
    }
  });

  // no token in the server's output
  for (const t of ["ada-token", "vic-token"]) assert.ok(!server.printed().includes(t), `token ${t} in the server output`);
} finally {
  await context.close();
  server.child.kill("SIGTERM");
  rmSync(profile, { recursive: true, force: true });
  rmSync(server.dir, { recursive: true, force: true });
}

const failed = results.filter((r) => r[1] !== "ok");
console.log(`\nbrowser tests: ${results.length - failed.length} passed, ${failed.length} failed; screenshots in ${out}`);
process.exit(failed.length ? 1 : 0);
