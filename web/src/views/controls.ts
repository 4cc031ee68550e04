// The controls: method, gains (checked in the page against the server's
// bounds, the server's own refusal shown beside the field), a trajectory by
// file, drag-and-drop or preset, start/stop, and the emergency stop.

import { api, checkGain, command } from "../api";
import type { App } from "../app";
import { byId, h, setText } from "../dom";
import { showError, showReply } from "../replies";
import { type Bound, type GainsMsg, type StateMsg, referenceInfo } from "../types";

const gainInput = (field: string) => byId<HTMLInputElement>(`gain-${field}`);

export class ControlsView {
  constructor(private app: App) {
    const { limits } = app;
    const method = byId<HTMLSelectElement>("method");
    for (const m of limits.methods) method.add(new Option(m, m));
    const preset = byId<HTMLSelectElement>("preset");
    for (const p of limits.presets) preset.add(new Option(p, p));
    this.gainFields(limits.gains);

    // a choice not yet applied is kept: the state (every second) does not put the current method back over it
    method.addEventListener("change", () => (method.dataset.edited = "1"));
    byId("method-apply").addEventListener("click", async () => {
      const r = await command("method", JSON.stringify({ schema: 1, method: method.value }));
      showReply("method", r);
      if (r.ok) delete method.dataset.edited;
    });
    byId("gains-apply").addEventListener("click", () => this.applyGains());
    byId("preset-apply").addEventListener("click", async () => {
      const r = await fetch(api(`presets/${encodeURIComponent(preset.value)}`));
      await this.upload(await r.text(), preset.value);
    });
    byId<HTMLInputElement>("file").addEventListener("change", async (ev) => {
      const f = (ev.target as HTMLInputElement).files?.[0];
      if (f) await this.upload(await f.text(), f.name);
    });
    const drop = byId("drop");
    drop.addEventListener("dragover", (ev) => {
      ev.preventDefault();
      drop.classList.add("over");
    });
    drop.addEventListener("dragleave", () => drop.classList.remove("over"));
    drop.addEventListener("drop", async (ev) => {
      ev.preventDefault();
      drop.classList.remove("over");
      if (!app.canWrite) return;
      const f = ev.dataTransfer?.files?.[0];
      if (f) await this.upload(await f.text(), f.name);
    });
    byId("start").addEventListener("click", async () => {
      const label = byId<HTMLInputElement>("label").value.trim();
      const body: { schema: number; action: string; label?: string } = { schema: 1, action: "start" };
      if (label) body.label = label;
      showReply("run", await command("run", JSON.stringify(body)));
    });
    byId("stop").addEventListener("click", async () => showReply("run", await command("run", JSON.stringify({ schema: 1, action: "stop" }))));
    byId("estop").addEventListener("click", async () => {
      const r = await command("estop", JSON.stringify({ schema: 1 }));
      setText("estop-error", r.ok ? "" : `Emergency stop refused: ${r.message ?? r.code ?? "?"}`);
    });
    app.onState((s) => this.show(s));
  }

  /** One row per gain: name, input, the rule, and where its problems are shown. */
  private gainFields(bounds: Bound[]): void {
    const box = byId("gain-fields");
    for (const b of bounds) {
      const input = h("input", { id: `gain-${b.field}`, inputMode: "decimal", title: b.rule, data: { testid: `gain-${b.field}` } });
      const row = h(
        "div",
        { className: "gain" },
        h("label", { htmlFor: `gain-${b.field}` }, b.field),
        input,
        h("span", { className: "rule" }, b.rule),
        h("span", { className: "err", id: `err-${b.field}`, data: { testid: `err-${b.field}` } }),
      );
      box.append(row);
      input.addEventListener("input", () => {
        input.dataset.edited = "1";
        showError(b.field, checkGain(b, input.value));
      });
    }
  }

  private show(s: StateMsg): void {
    const name = this.app.uploaded && this.app.uploaded.points === s.reference.points ? `${this.app.uploaded.name}: ` : "";
    const r = s.reference;
    setText("ref-info", `installed ${name}${r.points} points, ${r.duration_s} s, up to ${r.max_angle_rad.toFixed(3)} rad`);
    const m = byId<HTMLSelectElement>("method");
    if (document.activeElement !== m && !m.dataset.edited) m.value = s.method;
    for (const b of this.app.limits.gains) {
      const input = gainInput(b.field);
      const v = s.gains[b.field as keyof GainsMsg];
      if (document.activeElement !== input && !input.dataset.edited && v !== undefined) input.value = String(v);
    }
  }

  private async applyGains(): Promise<void> {
    const body: Record<string, number> = { schema: 1 };
    let bad = false;
    const current = this.app.state?.gains;
    for (const b of this.app.limits.gains) {
      const input = gainInput(b.field);
      const problem = checkGain(b, input.value);
      showError(b.field, problem);
      if (problem) bad = true;
      const v = Number(input.value);
      if (input.value.trim() !== "" && current && v !== current[b.field as keyof GainsMsg]) body[b.field] = v;
    }
    if (bad) return;
    if (Object.keys(body).length === 1) {
      showError("gains", "no gain changed");
      return;
    }
    const r = await command("gains", JSON.stringify(body));
    showReply("gains", r);
    if (r.ok) for (const b of this.app.limits.gains) delete gainInput(b.field).dataset.edited;
  }

  /** Sends a trajectory file's text: JSON when it looks like JSON, else CSV. */
  private async upload(text: string, name: string): Promise<void> {
    const max = this.app.limits.max_reference_bytes;
    if (new Blob([text]).size > max) {
      showError("reference", `${name} is larger than ${max} bytes`);
      return;
    }
    const json = text.trimStart().startsWith("{");
    const r = await command("reference", text, json ? "application/json" : "text/csv");
    showReply("reference", r);
    const info = r.ok ? referenceInfo(r.data) : null;
    if (info) {
      this.app.uploaded = { name, points: info.points };
      setText("ref-info", `installed ${name}: ${info.points} points, ${info.duration_s} s, up to ${info.max_angle_rad.toFixed(3)} rad`);
    }
  }
}
