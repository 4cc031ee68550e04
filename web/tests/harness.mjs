// What the browser tests share: the real fingerlab-server on the twin in a
// temporary folder (free loopback ports, its own data folder), HTTP calls to
// it, waiting for conditions with deadlines, and runs that must complete.

import { spawn, execFileSync } from "node:child_process";
import { appendFileSync, mkdtempSync, writeFileSync } from "node:fs";
import { createServer } from "node:net";
import { tmpdir } from "node:os";
import { join, resolve, dirname } from "node:path";
import { fileURLToPath } from "node:url";

const here = dirname(fileURLToPath(import.meta.url));
export const web = resolve(here, "..");
export const serverBin = process.env.FINGERLAB_SERVER ?? resolve(web, "../target/debug/fingerlab-server");

export const freePort = () =>
  new Promise((ok) => {
    const s = createServer();
    s.listen(0, "127.0.0.1", () => {
      const p = s.address().port;
      s.close(() => ok(p));
    });
  });

export const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

/** Polls `f` until it returns something truthy (returned), failing after `timeoutMs` with `what`. */
export async function waitFor(what, f, timeoutMs = 20000) {
  const end = Date.now() + timeoutMs;
  for (;;) {
    const v = await f();
    if (v) return v;
    if (Date.now() > end) throw new Error(`timed out after ${timeoutMs} ms waiting for ${what}`);
    await sleep(100);
  }
}

export const hash = (t) => execFileSync(serverBin, ["hash-token", t]).toString().trim();

/** The operator (ada, bob), viewer (vic) and admin (root) tokens every test server knows. */
export const OPERATOR = "ada-token";
export const ADMIN = "root-token";
export const OPERATOR2 = "bob-token";
export const VIEWER = "vic-token";

/**
 * The server on the twin: measured by the twin's model at `rate` Hz, or
 * (`camera`) through the camera process at its 30 frames/s. `dir` reuses a
 * folder (and its data) of an earlier server. `lease` sets `[lease]`
 * (e.g. `{ timeout_s: 4, turn_s: 14, warn_s: [9, 5] }`).
 */
export async function startServer({ camera = false, rate = 100, dir = null, lease = null } = {}) {
  dir ??= mkdtempSync(join(tmpdir(), "fingerlab-browser-"));
  const [zport, hport] = [await freePort(), await freePort()];
  const config = join(dir, "server.toml");
  writeFileSync(
    config,
    `rig = "twin"\n${camera ? "" : `rate_hz = ${rate.toFixed(1)}\nmeasurement = "twin"\n`}data_dir = ${JSON.stringify(join(dir, "data"))}\n` +
      `[[tokens]]\nname = "ada"\nrole = "operator"\nsha256 = "${hash(OPERATOR)}"\n` +
      `[[tokens]]\nname = "bob"\nrole = "operator"\nsha256 = "${hash(OPERATOR2)}"\n` +
      `[[tokens]]\nname = "vic"\nrole = "viewer"\nsha256 = "${hash(VIEWER)}"\n` +
      `[[tokens]]\nname = "root"\nrole = "admin"\nsha256 = "${hash(ADMIN)}"\n` +
      (lease ? `[lease]\n${Object.entries(lease).map(([k, v]) => `${k} = ${JSON.stringify(v)}\n`).join("")}` : "") +
      // a camera of its own: the default prefix (fingerlab/<rig>) is shared
      // by every server and camera on the machine through iceoryx2
      (camera ? `[camera]\nprefix = "fingerlab-browser/${process.pid}-${zport}"\n` : "") +
      `[zenoh]\nlisten = ["tcp/127.0.0.1:${zport}"]\n[http]\nlisten = "127.0.0.1:${hport}"\nweb_dir = ${JSON.stringify(join(web, "dist"))}\n`,
  );
  const child = spawn(serverBin, ["--config", config], { stdio: ["ignore", "pipe", "pipe"] });
  let printed = "";
  child.stderr.on("data", (d) => (printed += d));
  const exited = new Promise((ok) => child.on("exit", ok));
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
  const base = `http://127.0.0.1:${hport}`;
  return {
    child,
    dir,
    base,
    printed: () => printed,
    /** SIGTERM, and wait until it has closed its recordings and exited. */
    stop: async () => {
      if (child.exitCode === null) child.kill("SIGTERM");
      await exited;
    },
  };
}

/** One HTTP call: status, headers and the JSON body (null when it is not JSON). */
export async function api(base, path, init = {}) {
  const r = await fetch(base + path, init);
  const text = await r.text();
  let body = null;
  try {
    body = JSON.parse(text);
  } catch {
    body = null;
  }
  return { status: r.status, headers: r.headers, body };
}

/** A write as the operator. */
export const write = (base, name, body) =>
  api(base, `/api/v1/${name}`, { method: "POST", headers: { "Content-Type": "application/json", Authorization: `Bearer ${OPERATOR}` }, body: JSON.stringify(body) });

export const status = async (base) => (await api(base, "/api/v1/status")).body;

/**
 * Starts a run with `start()` and waits until it ends; returns its manifest.
 * A run must complete. A loaded machine can stall the loop long enough to
 * trip the deadline watchdog (3 missed periods in a row); a run stopped by
 * exactly that (`safety.deadline_missed`) is reported and run once more;
 * any other end fails.
 */
export async function runToCompletion(base, start, { what = "run", timeoutMs = 60000 } = {}) {
  for (let attempt = 1; ; attempt++) {
    const before = (await status(base)).run.run_id;
    await start();
    const id = await waitFor(`${what}: a new run`, async () => {
      const s = await status(base);
      return s.run.run_id !== before && s.run.run_id;
    }, 10000);
    await waitFor(`${what}: run ${id} to end`, async () => !(await status(base)).run.active, timeoutMs);
    const m = await waitFor(`${what}: run ${id}'s manifest closed`, async () => {
      const r = await api(base, `/api/v1/runs/${id}`);
      return r.status === 200 && r.body.status !== "running" && r.body;
    }, 10000);
    if (m.status === "completed") return m;
    if (m.stop_code === "safety.deadline_missed" && attempt === 1) {
      console.log(`  ${what}: run ${id} was stopped by the deadline watchdog (safety.deadline_missed: the machine stalled the loop); running it once more`);
      // the test command counts reruns in its summary
      if (process.env.FINGERLAB_RERUN_LOG) appendFileSync(process.env.FINGERLAB_RERUN_LOG, `browser ${what}: run ${id} safety.deadline_missed\n`);
      continue;
    }
    throw new Error(`${what}: run ${id} ended '${m.status}' (${m.stop_code}) after ${m.samples} of ${m.planned_samples} samples`);
  }
}

/** The three security headers every response must carry (server/src/http/mod.rs). */
export function checkSecurityHeaders(headers, where) {
  const csp = headers.get("content-security-policy");
  if (!csp) throw new Error(`${where}: no Content-Security-Policy`);
  const directives = new Map(csp.split(";").map((d) => d.trim().split(/\s+/)).filter((d) => d[0]).map(([k, ...v]) => [k, v]));
  const expect = (name, values) => {
    const got = directives.get(name);
    if (!got || got.join(" ") !== values.join(" ")) throw new Error(`${where}: CSP ${name} is '${got?.join(" ")}', want '${values.join(" ")}' (${csp})`);
  };
  expect("default-src", ["'none'"]);
  expect("script-src", ["'self'"]);
  expect("style-src", ["'self'"]);
  expect("object-src", ["'none'"]);
  expect("base-uri", ["'none'"]);
  expect("frame-ancestors", ["'none'"]);
  if (/unsafe-|'nonce-|'sha/.test(csp)) throw new Error(`${where}: the CSP allows inline code or eval: ${csp}`);
  if (headers.get("x-content-type-options") !== "nosniff") throw new Error(`${where}: X-Content-Type-Options is ${headers.get("x-content-type-options")}`);
  if (headers.get("referrer-policy") !== "no-referrer") throw new Error(`${where}: Referrer-Policy is ${headers.get("referrer-policy")}`);
}
