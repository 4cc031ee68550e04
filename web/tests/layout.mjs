// Browser tests of the dashboard's layout (issue 11, item 7): at 1400, 1024,
// 390 and 360 px wide no two panels overlap, nothing is wider than the
// window (no sideways scrolling), the plots are as wide as their panels
// (they follow the window), and the emergency stop is in view and on top
// wherever the page is scrolled. Screenshots at 1400, 1024 and 390 px.

import { join } from "node:path";
import assert from "node:assert/strict";
import { waitFor } from "./harness.mjs";

/** The panels that must not overlap, and the plots that must not overlap each other. */
const PANELS = ["#top", "#session", "#live", "#camera", "#line", "#controls", "#events", "#runs"];
const PLOTS = ["#plot-angle", "#plot-pressure", "#plot-error", "#plot-compare"];

/** Boxes in page coordinates (independent of the scroll position). */
const boxes = (page, selectors) =>
  page.evaluate((sels) => sels.map((s) => {
    const el = document.querySelector(s);
    const r = el.getBoundingClientRect();
    return { s, left: r.left + scrollX, top: r.top + scrollY, right: r.right + scrollX, bottom: r.bottom + scrollY, width: r.width, height: r.height };
  }), selectors);

const overlap = (a, b) => Math.min(a.right, b.right) - Math.max(a.left, b.left) > 0.5 && Math.min(a.bottom, b.bottom) - Math.max(a.top, b.top) > 0.5;

function noOverlap(list, what) {
  for (let i = 0; i < list.length; i++) {
    for (let j = i + 1; j < list.length; j++) {
      assert.ok(!overlap(list[i], list[j]), `${what}: ${list[i].s} and ${list[j].s} overlap: ${JSON.stringify([list[i], list[j]])}`);
    }
  }
}

/** Whether the plots fill their containers' width and no more (after a resize they follow it). */
const plotsFit = (page) =>
  page.evaluate((sels) => sels.every((s) => {
    const el = document.querySelector(s);
    const u = el.querySelector(".uplot");
    if (!u) return s === "#plot-compare";
    const w = u.getBoundingClientRect().width;
    return w <= el.clientWidth + 0.5 && w >= el.clientWidth - 2;
  }), PLOTS);

/** The emergency stop is inside the window, and it is what a tap on its middle reaches. */
const estopInView = (page) =>
  page.evaluate(() => {
    const b = document.querySelector("#estop");
    const r = b.getBoundingClientRect();
    const inside = r.top >= 0 && r.left >= 0 && r.bottom <= innerHeight && r.right <= innerWidth && r.width > 0;
    const hit = document.elementFromPoint(r.left + r.width / 2, r.top + r.height / 2);
    return inside && (hit === b || b.contains(hit));
  });

export function layoutTests(test, { page, out }) {
  for (const width of [1400, 1024, 390, 360]) {
    test(`at ${width} px wide nothing overlaps, nothing scrolls sideways, the plots fit and the emergency stop is in view`, async () => {
      await page.setViewportSize({ width, height: width < 600 ? 800 : 1000 });
      await page.evaluate(() => scrollTo(0, 0));
      await waitFor(`plots resized to ${width} px`, () => plotsFit(page), 5000);
      const sideways = await page.evaluate(() => [document.documentElement.scrollWidth, document.documentElement.clientWidth]);
      assert.ok(sideways[0] <= sideways[1], `the page is ${sideways[0]} px wide in a ${sideways[1]} px window`);
      const panels = await boxes(page, PANELS);
      noOverlap(panels, `${width} px`);
      noOverlap(await boxes(page, PLOTS), `${width} px, plots`);
      for (const p of panels) assert.ok(p.left >= -0.5 && p.right <= width + 0.5 && p.height > 0, `${p.s} outside the window: ${JSON.stringify(p)}`);
      const live = panels.find((p) => p.s === "#live");
      const side = ["#camera", "#controls"].map((s) => panels.find((p) => p.s === s));
      if (width < 900) {
        // one column: plots first, camera and controls below them
        for (const p of side) assert.ok(p.top >= live.bottom, `${p.s} is not below the plots at ${width} px`);
      } else {
        for (const p of side) assert.ok(p.left >= live.right, `${p.s} is not beside the plots at ${width} px`);
      }
      for (const where of ["top", "middle", "bottom"]) {
        await page.evaluate((w) => scrollTo(0, w === "top" ? 0 : w === "middle" ? document.documentElement.scrollHeight / 2 : document.documentElement.scrollHeight), where);
        assert.ok(await estopInView(page), `the emergency stop is not in view at the ${where} of the page at ${width} px`);
      }
      await page.evaluate(() => scrollTo(0, 0));
      if (width !== 360) await page.screenshot({ path: join(out, `9-layout-${width}.png`), fullPage: true });
    });
  }
}
