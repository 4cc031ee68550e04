// The lab page through the gateway, in a browser (issue 13, item 5): the
// official zenoh router `zenohd` on loopback, two twin rigs `finger1` and
// `finger2` (zenoh clients of it), and `fingerlab-server gateway` serving
// HTTPS with a certificate of a test CA made by `fingerlab-server lab-certs`.
// Chromium is not told to trust that CA: it is launched with the SHA-256 of
// the gateway certificate's public key (`--ignore-certificate-errors-spki-list`),
// so that it takes exactly that certificate and no other, and Node's calls
// trust the test CA only (`ca`).
//
// Shown: the lab page over https:// lists both rigs with their state, safety
// and control; a rig's link opens its dashboard at /rigs/<rig>/; an operator
// drives `finger2` from that page through the gateway (a staircase run to
// completion with every sample plotted), while `finger1` stays idle and the
// lab page shows who holds `finger2`; a rig that stops leaves the lab page.

import { spawn } from "node:child_process";
import { existsSync, mkdtempSync, readFileSync, rmSync, writeFileSync } from "node:fs";
import { X509Certificate, createHash } from "node:crypto";
import { request } from "node:https";
import { connect } from "node:net";
import { delimiter, join } from "node:path";
import { tmpdir, homedir } from "node:os";
import assert from "node:assert/strict";
import { chromium } from "playwright-core";
import { OPERATOR, freePort, hash, serverBin, waitFor, web } from "./harness.mjs";

const STAIRS = "t_s,angle_rad\n0,0.3\n1.999,0.3\n2,0.8\n4,0.8\n";

function zenohdBin() {
  const onPath = (process.env.PATH ?? "").split(delimiter).map((d) => join(d, "zenohd")).find((f) => existsSync(f));
  const cargo = join(homedir(), ".cargo/bin/zenohd");
  const bin = onPath ?? (existsSync(cargo) ? cargo : null);
  if (!bin) throw new Error("zenohd is not installed: `cargo install zenohd --version 1.10.2 --locked` (scripts/test.sh does)");
  return bin;
}

/** A child process whose output is kept; `ready` resolves when it printed
 * `readyText` (at once when there is none), and fails if it exits before. */
function start(bin, args, what, readyText) {
  const child = spawn(bin, args, { stdio: ["ignore", "pipe", "pipe"] });
  let printed = "";
  let isReady = !readyText;
  const exited = new Promise((ok) => child.on("exit", ok));
  const ready = new Promise((ok, fail) => {
    if (isReady) ok();
    const timer = readyText ? setTimeout(() => fail(new Error(`${what} not ready after 60 s: ${printed}`)), 60000) : null;
    const seen = (d) => {
      printed += d;
      if (!isReady && printed.includes(readyText)) {
        isReady = true;
        clearTimeout(timer);
        ok();
      }
    };
    child.stdout.on("data", seen);
    child.stderr.on("data", seen);
    child.on("exit", (c) => {
      clearTimeout(timer);
      if (!isReady) fail(new Error(`${what} exited ${c}: ${printed}`));
    });
  });
  return {
    child,
    ready,
    printed: () => printed,
    stop: async () => {
      if (child.exitCode === null && child.signalCode === null) child.kill("SIGTERM");
      await exited;
    },
  };
}

/** Whether something accepts TCP connections on 127.0.0.1:`port`. */
const listening = (port) =>
  new Promise((ok) => {
    const s = connect(port, "127.0.0.1", () => {
      s.destroy();
      ok(true);
    });
    s.on("error", () => ok(false));
  });

/** An HTTPS call that trusts `ca` only: status, headers and the JSON body. */
function call(base, path, { ca, method = "GET", headers = {}, body = null } = {}) {
  return new Promise((ok, fail) => {
    const r = request(base + path, { method, ca, headers }, (res) => {
      let text = "";
      res.setEncoding("utf8");
      res.on("data", (d) => (text += d));
      res.on("end", () => {
        let json = null;
        try {
          json = JSON.parse(text);
        } catch {
          json = null;
        }
        ok({ status: res.statusCode, headers: res.headers, body: json });
      });
    });
    r.on("error", fail);
    if (body !== null) r.write(body);
    r.end();
  });
}

/** The lab: router, two rigs, the gateway over HTTPS. */
async function startLab(dir) {
  const procs = [];
  const stopAll = async () => {
    for (const p of procs.reverse()) await p.stop();
  };
  try {
    const certs = join(dir, "certs");
    const made = start(serverBin, ["lab-certs", "--out", certs, "--rig", "finger1", "--rig", "finger2", "--client", "gateway", "--san", "gateway=127.0.0.1"], "lab-certs", null);
    await new Promise((ok, fail) => made.child.on("exit", (c) => (c === 0 ? ok() : fail(new Error(`lab-certs exited ${c}: ${made.printed()}`)))));
    const zport = await freePort();
    const routerCfg = join(dir, "router.json5");
    writeFileSync(
      routerCfg,
      `{ mode: "router", listen: { endpoints: ["tcp/127.0.0.1:${zport}"] }, scouting: { multicast: { enabled: false }, gossip: { enabled: false } } }\n`,
    );
    const router = start(zenohdBin(), ["-c", routerCfg], "zenohd", null);
    procs.push(router);
    await waitFor("zenohd listening", () => listening(zport));
    const rigs = {};
    for (const rig of ["finger1", "finger2"]) {
      const hport = await freePort();
      const cfg = join(dir, `${rig}.toml`);
      writeFileSync(
        cfg,
        `rig = "${rig}"\nrate_hz = 100.0\nmeasurement = "twin"\ndata_dir = ${JSON.stringify(join(dir, `data-${rig}`))}\n` +
          `[[tokens]]\nname = "ada"\nrole = "operator"\nsha256 = "${hash(OPERATOR)}"\n` +
          `[zenoh]\nmode = "client"\nlisten = []\nconnect = ["tcp/127.0.0.1:${zport}"]\n[http]\nlisten = "127.0.0.1:${hport}"\n`,
      );
      const p = start(serverBin, ["--config", cfg], rig, "\nready");
      procs.push(p);
      rigs[rig] = p;
    }
    await Promise.all(Object.values(rigs).map((p) => p.ready));
    const gport = await freePort();
    const gcfg = join(dir, "gateway.toml");
    writeFileSync(
      gcfg,
      `[zenoh]\nmode = "client"\nconnect = ["tcp/127.0.0.1:${zport}"]\n` +
        `[http]\nlisten = "127.0.0.1:${gport}"\nweb_dir = ${JSON.stringify(join(web, "dist"))}\n` +
        `[http.tls]\ncert = ${JSON.stringify(join(certs, "gateway.pem"))}\nkey = ${JSON.stringify(join(certs, "gateway.key"))}\n`,
    );
    const gateway = start(serverBin, ["gateway", "--config", gcfg], "gateway", "\nready");
    procs.push(gateway);
    await gateway.ready;
    const pem = readFileSync(join(certs, "gateway.pem"), "utf8");
    const spki = createHash("sha256").update(new X509Certificate(pem).publicKey.export({ type: "spki", format: "der" })).digest("base64");
    return { base: `https://127.0.0.1:${gport}`, ca: readFileSync(join(certs, "ca.pem")), spki, rigs, gateway, stopAll };
  } catch (e) {
    await stopAll();
    throw e;
  }
}

export function labTests(test, { chromiumBin, launchArgs, out }) {
  test("the lab page through the HTTPS gateway lists both rigs, and drives finger2", async () => {
    const dir = mkdtempSync(join(tmpdir(), "fingerlab-lab-"));
    const lab = await startLab(dir);
    const browser = await chromium.launch({ executablePath: chromiumBin, headless: true, args: [...launchArgs, `--ignore-certificate-errors-spki-list=${lab.spki}`] });
    try {
      const g = (path, init = {}) => call(lab.base, path, { ca: lab.ca, ...init });
      // Node, trusting the test CA only: HTTPS with HSTS, both rigs listed
      const list = await waitFor("both rigs listed by the gateway", async () => {
        const r = await g("/api/v1/rigs");
        return r.status === 200 && r.body.length === 2 && r.body.every((e) => e.status) && r;
      });
      assert.equal(list.headers["strict-transport-security"], "max-age=31536000");
      assert.deepEqual(list.body.map((e) => e.rig), ["finger1", "finger2"]);

      const context = await browser.newContext({ viewport: { width: 1400, height: 1100 } });
      const page = await context.newPage();
      const errors = [];
      page.on("pageerror", (e) => errors.push(e.message));
      await page.goto(lab.base + "/");
      assert.equal(await page.evaluate(() => location.protocol), "https:");
      await page.waitForSelector("body[data-ready='1']", { timeout: 20000 });
      await waitFor("two rows on the lab page", async () => (await page.textContent("[data-testid=lab-count]")) === "2 rigs");
      for (const rig of ["finger1", "finger2"]) {
        assert.equal(await page.getAttribute(`[data-testid=lab-rig-${rig}]`, "data-safety"), "ok");
        assert.equal(await page.textContent(`[data-testid=lab-lease-${rig}]`), "free");
      }
      await page.screenshot({ path: join(out, "8-lab.png"), fullPage: true });

      // finger2's dashboard, through the gateway
      await page.click("[data-testid=lab-open-finger2]");
      await page.waitForURL(`${lab.base}/rigs/finger2/`);
      await page.waitForSelector("body[data-ready='1']", { timeout: 20000 });
      assert.ok(await page.$("[data-testid=lab-link]"), "a link back to the lab");
      await page.fill("[data-testid=token]", OPERATOR);
      await page.click("#login-btn");
      await waitFor("operator role on finger2", async () => (await page.textContent("[data-testid=role]")).includes("operating as ada"));
      await waitFor("live stream from finger2", async () => (await page.textContent("[data-testid=connection]")) === "live");
      const n0 = await page.evaluate(() => window.fingerlab.received());
      await waitFor("100 more samples from finger2", async () => (await page.evaluate(() => window.fingerlab.received())) >= n0 + 100, 15000);
      assert.equal(await page.evaluate(() => window.fingerlab.gaps()), 0, "loop steps missing in the page");

      // a staircase dropped on finger2's page, run to completion through the gateway
      await page.evaluate((text) => {
        const dt = new DataTransfer();
        dt.items.add(new File([text], "stairs.csv", { type: "text/csv" }));
        const drop = document.querySelector("[data-testid=drop]");
        drop.dispatchEvent(new DragEvent("dragover", { dataTransfer: dt, bubbles: true, cancelable: true }));
        drop.dispatchEvent(new DragEvent("drop", { dataTransfer: dt, bubbles: true, cancelable: true }));
      }, STAIRS);
      await waitFor("reference installed on finger2", async () => (await page.textContent("[data-testid=ref-info]")).includes("installed stairs.csv: 4 points"));
      await page.fill("[data-testid=label]", "lab-browser");
      const before = (await g("/api/v1/rigs/finger2/status")).body.run.run_id;
      await page.click("[data-testid=start]");
      const id = await waitFor("a run on finger2", async () => {
        const s = (await g("/api/v1/rigs/finger2/status")).body;
        return s.run.run_id !== before && s.run.run_id;
      });
      const s1 = (await g("/api/v1/rigs/finger1/status")).body;
      assert.ok(!s1.run.active && s1.reference.points !== 4, "finger1 untouched");
      const m = await waitFor(`run ${id} on finger2 to end`, async () => {
        const r = await g(`/api/v1/rigs/finger2/runs/${id}`);
        return r.status === 200 && r.body.status !== "running" && r.body;
      }, 60000);
      assert.equal(m.status, "completed", `run ${id}: ${m.status} (${m.stop_code})`);
      assert.equal(m.label, "lab-browser");
      let seen = 0;
      await waitFor(`all ${m.samples} samples of run ${id} plotted`, async () => {
        seen = await page.evaluate((r) => window.fingerlab.samples().run.filter((x) => x === r).length, m.run_number);
        return seen === m.samples;
      }, 5000).catch((e) => {
        throw new Error(`${e.message}: ${seen} are`);
      });
      assert.equal(await page.evaluate(() => window.fingerlab.gaps()), 0);
      await page.screenshot({ path: join(out, "9-lab-finger2.png"), fullPage: true });

      // back on the lab page: ada holds finger2, finger1 is free
      await page.click("[data-testid=lab-link]");
      await page.waitForSelector("body[data-ready='1']", { timeout: 20000 });
      await waitFor("ada holds finger2 on the lab page", async () => (await page.textContent("[data-testid=lab-lease-finger2]")).includes("ada"));
      assert.equal(await page.textContent("[data-testid=lab-lease-finger1]"), "free");

      // a rig that stops leaves the lab page
      await lab.rigs.finger1.stop();
      await waitFor("finger1 gone from the lab page", async () => (await page.textContent("[data-testid=lab-count]")) === "1 rig" && !(await page.$("[data-testid=lab-rig-finger1]")), 20000);
      assert.deepEqual(errors, []);
      for (const p of [lab.gateway, ...Object.values(lab.rigs)]) assert.ok(!p.printed().includes(OPERATOR), "a token in a process's output");
      await context.close();
    } finally {
      await browser.close();
      await lab.stopAll();
      rmSync(dir, { recursive: true, force: true });
    }
  });
}
