// Browser tests of the dashboard's security (issue 11, item 1; docs/QUALITY.md
// R8): the server's headers on every kind of response, and hostile data —
// run labels in recordings the server did not write, event messages that
// quote hostile input — listed, compared and shown without any script
// running.
//
// The hostile runs are planted on disk (the server refuses such labels
// itself; the dashboard must stay safe for old recordings or another
// server's): a real run is recorded first, then copied under new ids with
// hostile labels, and a second server is started on that data folder.
//
// Each page is checked twice: in a context that ignores the CSP, so that
// the page's own DOM code is what is tested (a dialog or the page flag
// `__xss` would show a payload that ran, and no element a payload would
// create may exist), and with the CSP enforced, where no violation may be
// reported at all (none from injected markup, none from uPlot or Vite's
// output).

import { readFileSync, writeFileSync, mkdirSync, readdirSync, copyFileSync, appendFileSync, rmSync } from "node:fs";
import { join } from "node:path";
import assert from "node:assert/strict";
import { OPERATOR, api, checkSecurityHeaders, runToCompletion, startServer, waitFor, write } from "./harness.mjs";

const flag = "window.__xss=(window.__xss||0)+1";
/** The payloads: an image with an error handler, an SVG with a load handler, a tag break-out with a script. */
export const PAYLOADS = [
  `<img src=x onerror="${flag};alert('img')">`,
  `<svg onload="${flag};alert('svg')"></svg>`,
  `"><script>${flag};alert('script')</script>`,
];

/** Records the CSP violations a page reports, before any of its scripts run. */
export async function watchCsp(page) {
  await page.addInitScript(() => {
    window.__csp = [];
    document.addEventListener("securitypolicyviolation", (e) => window.__csp.push(`${e.violatedDirective} ${e.blockedURI} ${e.sourceFile}:${e.lineNumber}`));
  });
}

/** The dialogs a page opened (a payload that ran would open one); each is dismissed. */
function watchDialogs(page) {
  const dialogs = [];
  page.on("dialog", async (d) => {
    dialogs.push(d.message());
    await d.dismiss().catch(() => {});
  });
  return dialogs;
}

/** Elements or effects only a payload that ran or was parsed as markup would leave. */
const injected = (page) =>
  page.evaluate(() => ({
    flag: window.__xss ?? 0,
    img: document.querySelectorAll("img:not(#camera-img)").length,
    svg: document.querySelectorAll("svg").length,
    scripts: [...document.scripts].filter((s) => !s.src).length,
    handlers: [...document.querySelectorAll("*")].filter((e) => [...e.attributes].some((a) => a.name.startsWith("on"))).length,
  }));

const clean = { flag: 0, img: 0, svg: 0, scripts: 0, handlers: 0 };

export function securityTests(test, { browser, server, out }) {
  test("every response carries the CSP, nosniff and no-referrer: pages, assets, API, errors, the WebSocket refusal", async () => {
    const base = server.base;
    const index = await fetch(base + "/");
    checkSecurityHeaders(index.headers, "/");
    const html = await index.text();
    const assets = [...html.matchAll(/(?:src|href)="(\/assets\/[^"]+)"/g)].map((m) => m[1]);
    assert.ok(assets.some((a) => a.endsWith(".js")) && assets.some((a) => a.endsWith(".css")), `assets in the page: ${assets}`);
    // no inline script or style in the page: the CSP would refuse them
    assert.ok(!/<script(?![^>]*\bsrc=)[^>]*>/i.test(html) && !/<style|\sstyle=/i.test(html), "inline script or style in index.html");
    for (const a of assets) {
      const r = await fetch(base + a);
      assert.equal(r.status, 200, a);
      checkSecurityHeaders(r.headers, a);
    }
    const cases = [
      ["/api/v1/status", {}, 200],
      ["/api/v1/openapi.json", {}, 200],
      ["/metrics", {}, 200],
      ["/api/v1/no-such-route", {}, 404],
      ["/api/v1/runs/..%2F..", {}, 400],
      ["/api/v1/gains", { method: "POST", headers: { "Content-Type": "application/json" }, body: "{" }, 401],
      ["/api/v1/stream", {}, 400],
    ];
    for (const [path, init, want] of cases) {
      const r = await fetch(base + path, init);
      assert.equal(r.status, want, `${path}: ${r.status}`);
      checkSecurityHeaders(r.headers, path);
    }
  });

  test("hostile labels and event messages are listed, compared and shown as text: no script runs", async () => {
    // a real recording to copy: the manifest the server itself writes
    const first = await startServer();
    const runsDir = join(first.dir, "data", "runs");
    try {
      await runToCompletion(first.base, () => write(first.base, "run", { schema: 1, action: "start", label: "template", duration_s: 1 }), { what: "template run" });
    } finally {
      await first.stop();
    }
    const [templateId] = readdirSync(runsDir);
    const template = JSON.parse(readFileSync(join(runsDir, templateId, "manifest.json"), "utf8"));
    const ids = PAYLOADS.map((_, i) => `hostile-${i}`);
    PAYLOADS.forEach((payload, i) => {
      const dir = join(runsDir, ids[i]);
      mkdirSync(dir);
      for (const f of ["samples.csv", "events.jsonl"]) copyFileSync(join(runsDir, templateId, f), join(dir, f));
      writeFileSync(join(dir, "manifest.json"), JSON.stringify({ ...template, run_id: ids[i], label: payload, started_by: payload, stop_code: payload }));
      appendFileSync(join(dir, "events.jsonl"), JSON.stringify({ schema: 1, t_s: 0, time: template.started_at, kind: "rejected", code: "x", message: payload, seq: null }) + "\n");
    });
    const server2 = await startServer({ dir: first.dir });
    const contexts = [];
    try {
      // the server lists what was planted (else this test would test nothing)
      const listed = (await api(server2.base, "/api/v1/runs")).body;
      assert.deepEqual(listed.map((m) => m.label).sort(), [...PAYLOADS, "template"].sort());
      for (const bypassCSP of [true, false]) {
        const context = await browser.newContext({ bypassCSP, viewport: { width: 1400, height: 1100 } });
        contexts.push(context);
        const page = await context.newPage();
        const dialogs = watchDialogs(page);
        const errors = [];
        page.on("pageerror", (e) => errors.push(e.message));
        await watchCsp(page);
        await page.goto(server2.base + "/");
        await page.waitForSelector("body[data-ready='1']", { timeout: 20000 });
        await page.fill("[data-testid=token]", OPERATOR);
        await page.click("#login-btn");
        await waitFor("operator role", async () => (await page.textContent("[data-testid=role]")).includes("operating as ada"));
        await waitFor("live connection", async () => (await page.textContent("[data-testid=connection]")) === "live");
        // event messages that quote hostile input: refused commands name the unknown field
        for (const p of PAYLOADS) {
          const r = await write(server2.base, "gains", { schema: 1, [p]: 1 });
          assert.equal(r.status, 400, `gains with field ${p}: ${r.status}`);
          assert.ok(r.body.message.includes(p), `the refusal quotes the field: ${r.body.message}`);
        }
        const events = await waitFor("the refusals in the events list", async () => {
          assert.deepEqual(dialogs, [], "a payload in an event message opened a dialog");
          const items = await page.$$eval("[data-testid=events] li", (lis) => lis.map((li) => li.textContent));
          return PAYLOADS.every((p) => items.some((t) => t.includes(p))) && items;
        });
        assert.ok(events.length >= 3);
        // listed as text
        const labels = await page.$$eval("#runs-table tbody tr td:nth-child(3)", (tds) => tds.map((td) => td.textContent));
        assert.deepEqual(labels.slice().sort(), [...PAYLOADS, "template"].sort());
        // compared: the scores table and the plot's legend name them
        for (const id of [templateId, ...ids]) await page.check(`[data-testid='select-${id}']`);
        await page.click("[data-testid=compare]");
        await waitFor("the scores of 4 runs", async () => (await page.$$("#scores tr")).length === 5);
        // nothing ran and nothing was parsed as markup (checked first: it is what the test is for)
        assert.deepEqual(dialogs, [], "a payload opened a dialog");
        assert.deepEqual(await injected(page), clean, `CSP ${bypassCSP ? "bypassed" : "enforced"}: markup from the data`);
        const scoreLabels = await page.$$eval("#scores tr td:first-child", (tds) => tds.map((td) => td.textContent));
        for (const p of PAYLOADS) assert.ok(scoreLabels.includes(`${p} (${template.method})`), `scores row for ${p}: ${scoreLabels}`);
        const legend = await page.$$eval("#plot-compare .u-legend .u-label", (ls) => ls.map((l) => l.textContent));
        for (const p of PAYLOADS) assert.ok(legend.some((l) => l.includes(p)), `legend for ${p}: ${legend}`);
        const rmse = await page.$$eval("#scores tr td:nth-child(2)", (tds) => tds.map((td) => Number(td.textContent)));
        assert.ok(rmse.every((v) => Number.isFinite(v) && v >= 0), `RMSE cells: ${rmse}`);
        assert.deepEqual(await injected(page), clean, `CSP ${bypassCSP ? "bypassed" : "enforced"}: markup from the data`);
        assert.deepEqual(dialogs, [], "a payload opened a dialog");
        assert.deepEqual(errors, [], "page errors");
        assert.deepEqual(await page.evaluate(() => window.__csp), [], "CSP violations");
        await page.evaluate(() => scrollTo(0, 0));
        await page.screenshot({ path: join(out, `8-hostile-${bypassCSP ? "no-csp" : "csp"}.png`), fullPage: true });
      }
    } finally {
      for (const c of contexts) await c.close();
      await server2.stop();
      rmSync(first.dir, { recursive: true, force: true });
    }
  });

  test("the CSP is enforced: markup inserted as HTML is refused by the browser", async () => {
    // the control for the tests above: the same server, a page that tries to
    // use an HTML sink, must be stopped by the CSP's Trusted Types
    const context = await browser.newContext();
    try {
      const page = await context.newPage();
      await watchCsp(page);
      await page.goto(server.base + "/");
      await page.waitForSelector("body[data-ready='1']", { timeout: 20000 });
      const outcome = await page.evaluate(() => {
        try {
          document.body.insertAdjacentHTML("beforeend", "<b id=sink>x</b>");
          return document.getElementById("sink") ? "inserted" : "nothing";
        } catch (e) {
          return `refused: ${e.name}`;
        }
      });
      assert.equal(outcome, "refused: TypeError");
      await waitFor("the violation report", () => page.evaluate(() => window.__csp.some((v) => v.startsWith("require-trusted-types-for"))), 5000);
    } finally {
      await context.close();
    }
  });
}
