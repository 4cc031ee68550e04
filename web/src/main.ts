// The fingerlab dashboard (system.md, Dashboard): live plots at the loop
// rate, camera view, controls checked in the page against the server's
// bounds (the server's own refusal shown beside the field), trajectory
// upload by file or drag-and-drop and presets, start/stop, an always
// visible emergency stop, lease/connection/safety state, the runs with
// downloads and the comparison of Fig. 18. Read-only without an operator token.

import "./style.css";
import { type Bound, type Limits, type Reply, type Session, checkGain, command, getJson, setToken, token } from "./api";
import { LivePlot, comparePlot } from "./plots";

const $ = <T extends HTMLElement = HTMLElement>(id: string) => document.getElementById(id) as T;
const WINDOW_S = 20;

let limits: Limits;
let session: Session | null = null;
let status: any = null;
let plots: { angle: LivePlot; pressure: LivePlot; error: LivePlot } | null = null;
let received = 0;
let lastSeq = -1;
let dropped = 0;
/** The name of the last trajectory uploaded from this page, while it is the installed one. */
let uploaded: { name: string; points: number } | null = null;

/** What the browser tests read back (the data the plots draw). */
(window as any).fingerlab = {
  plots: () => plots && { angle: plots.angle.data, pressure: plots.pressure.data, error: plots.error.data },
  status: () => status,
  received: () => received,
  lastSeq: () => lastSeq,
};

function setText(id: string, text: string): void {
  $(id).textContent = text;
}

function showError(field: string, r: Reply | string | null): void {
  const el = $(`err-${field}`);
  if (!el) return;
  el.textContent = r === null ? "" : typeof r === "string" ? r : `${r.message} (${r.code})`;
}

/** Shows a refusal beside the field it names, else beside the control. */
function showReply(control: string, r: Reply): void {
  document.querySelectorAll(".err").forEach((e) => (e.textContent = ""));
  if (r.ok) return;
  const target = r.field && $(`err-${r.field}`) ? r.field : control;
  showError(target, r);
}

// ---- session and read-only mode ----

async function loadSession(): Promise<void> {
  session = await getJson<Session>("/api/v1/session");
  const writable = session.can_write;
  document.body.classList.toggle("readonly", !writable);
  document.querySelectorAll<HTMLInputElement | HTMLButtonElement | HTMLSelectElement>(".writes input, .writes button, .writes select, #estop").forEach((e) => (e.disabled = !writable));
  const who = session.role ? `${session.client} (${session.role})` : session.refusal === "auth.bad_token" ? "token refused" : "viewer";
  setText("role", writable ? `operating as ${who}` : `read-only: ${who}`);
  $("logout-btn").hidden = !token();
  $<HTMLInputElement>("token").hidden = !!token();
  $("login-btn").hidden = !!token();
}

$("login").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  const t = $<HTMLInputElement>("token").value.trim();
  setToken(t || null);
  $<HTMLInputElement>("token").value = "";
  await loadSession();
});
$("logout-btn").addEventListener("click", async () => {
  setToken(null);
  await loadSession();
});

// ---- state ----

function showStatus(s: any): void {
  status = s;
  setText("rig", s.rig);
  const safety = $("safety");
  safety.textContent = `safety: ${s.safety.state}`;
  safety.className = `badge ${s.safety.state === "ok" ? "ok" : "bad"}`;
  setText("safety-reason", s.safety.state === "ok" ? "" : `${s.safety.reason ?? ""} (${s.safety.code ?? ""})`);
  const run = s.run.active ? `running ${s.run.run_id}${s.run.label ? ` "${s.run.label}"` : ""}` : "idle";
  setText("runstate", run);
  setText("lease", s.lease ? `control: ${s.lease.holder} (${s.lease.role}, ${Math.round(s.lease.expires_in_s)} s)` : "control: free");
  const name = uploaded && uploaded.points === s.reference.points ? `${uploaded.name}: ` : "";
  setText("ref-info", `installed ${name}${s.reference.points} points, ${s.reference.duration_s} s, up to ${s.reference.max_angle_rad.toFixed(3)} rad`);
  const m = $<HTMLSelectElement>("method");
  if (document.activeElement !== m) m.value = s.method;
  for (const b of limits.gains) {
    const input = $<HTMLInputElement>(`gain-${b.field}`);
    if (document.activeElement !== input && !input.dataset.edited) input.value = String(s.gains[b.field]);
  }
}

// ---- live stream ----

function onTelemetry(m: any): void {
  if (!plots) return;
  received += m.seq.length;
  if (m.seq.length) lastSeq = m.seq[m.seq.length - 1];
  dropped += m.dropped;
  const t: number[] = m.t_s;
  plots.angle.push(t, [m.reference_rad, m.angle_rad, m.true_angle_rad]);
  plots.pressure.push(t, [m.command_kpa, m.pressure_kpa]);
  plots.error.push(t, [m.error_rad]);
  const last = t.length - 1;
  const fmt = (v: number | null, unit: string) => (v === null || v === undefined ? "–" : `${v.toFixed(3)} ${unit}`);
  setText("angle-now", fmt(m.angle_rad[last], "rad"));
  setText("truth-now", fmt(m.true_angle_rad[last], "rad"));
  setText("ref-now", fmt(m.reference_rad[last], "rad"));
  setText("cmd-now", fmt(m.command_kpa[last], "kPa"));
  setText("samples", String(received));
  setText("dropped", String(dropped));
}

function onEvent(e: any): void {
  const li = document.createElement("li");
  li.textContent = `${e.time.slice(11, 19)} ${e.kind}${e.code ? ` [${e.code}]` : ""}: ${e.message}`;
  const list = $("event-list");
  list.prepend(li);
  while (list.children.length > 30) list.lastChild?.remove();
  if (e.kind === "run_stop") setTimeout(loadRuns, 500);
}

function connect(): void {
  const proto = location.protocol === "https:" ? "wss" : "ws";
  const ws = new WebSocket(`${proto}://${location.host}/api/v1/stream?rate_hz=${limits.rate_hz}&frame_hz=20`);
  const conn = $("conn");
  conn.textContent = "connecting";
  conn.className = "badge";
  ws.onmessage = (ev) => {
    const m = JSON.parse(ev.data);
    if (m.type === "hello") {
      conn.textContent = "live";
      conn.className = "badge ok";
      setText("rate", String(m.rate_hz));
      showStatus(m.status);
    } else if (m.type === "telemetry") onTelemetry(m);
    else if (m.type === "state") showStatus(m.state);
    else if (m.type === "event") onEvent(m.event);
  };
  ws.onclose = () => {
    conn.textContent = "disconnected: retrying";
    conn.className = "badge bad";
    setTimeout(connect, 1000);
  };
}

// ---- camera ----

function pollCamera(): void {
  const img = $<HTMLImageElement>("camera-img");
  const note = $("camera-note");
  const next = () => setTimeout(pollCamera, 250);
  fetch("/api/v1/camera.jpg")
    .then(async (r) => {
      if (r.ok) {
        const url = URL.createObjectURL(await r.blob());
        const old = img.src;
        img.src = url;
        img.hidden = false;
        note.textContent = "";
        if (old.startsWith("blob:")) URL.revokeObjectURL(old);
        next();
      } else {
        const body = await r.json().catch(() => ({}));
        img.hidden = true;
        note.textContent = body.message ?? `camera: ${r.status}`;
        // no camera configured: stop asking
        if (body.code !== "camera.none") setTimeout(pollCamera, 1000);
      }
    })
    .catch(() => setTimeout(pollCamera, 2000));
}

// ---- controls ----

function gainInputs(bounds: Bound[]): void {
  const box = $("gain-fields");
  for (const b of bounds) {
    const row = document.createElement("div");
    row.className = "gain";
    row.innerHTML = `<label for="gain-${b.field}">${b.field}</label><input id="gain-${b.field}" data-testid="gain-${b.field}" inputmode="decimal" title="${b.rule}" />` +
      `<span class="rule">${b.rule}</span><span class="err" id="err-${b.field}" data-testid="err-${b.field}"></span>`;
    box.append(row);
    const input = row.querySelector("input")!;
    input.addEventListener("input", () => {
      input.dataset.edited = "1";
      showError(b.field, checkGain(b, input.value));
    });
  }
}

async function applyGains(): Promise<void> {
  const body: Record<string, number> = { schema: 1 };
  let bad = false;
  for (const b of limits.gains) {
    const input = $<HTMLInputElement>(`gain-${b.field}`);
    const problem = checkGain(b, input.value);
    showError(b.field, problem);
    if (problem) bad = true;
    const v = Number(input.value);
    if (input.value.trim() !== "" && status && v !== status.gains[b.field]) body[b.field] = v;
  }
  if (bad) return;
  if (Object.keys(body).length === 1) {
    showError("gains", "no gain changed");
    return;
  }
  const r = await command("gains", JSON.stringify(body));
  showReply("gains", r);
  if (r.ok) limits.gains.forEach((b) => delete $<HTMLInputElement>(`gain-${b.field}`).dataset.edited);
}

/** Sends a trajectory file's text: JSON when it looks like JSON, else CSV. */
async function uploadText(text: string, name: string): Promise<void> {
  const json = text.trimStart().startsWith("{");
  if (new Blob([text]).size > limits.max_reference_bytes) {
    showError("reference", `${name} is larger than ${limits.max_reference_bytes} bytes`);
    return;
  }
  const r = await command("reference", text, json ? "application/json" : "text/csv");
  showReply("reference", r);
  if (r.ok) {
    uploaded = { name, points: r.data.points };
    setText("ref-info", `installed ${name}: ${r.data.points} points, ${r.data.duration_s} s, up to ${r.data.max_angle_rad.toFixed(3)} rad`);
  }
}

function controls(): void {
  const method = $<HTMLSelectElement>("method");
  for (const m of limits.methods) method.add(new Option(m, m));
  const preset = $<HTMLSelectElement>("preset");
  for (const p of limits.presets) preset.add(new Option(p, p));
  gainInputs(limits.gains);

  $("method-apply").addEventListener("click", async () => showReply("method", await command("method", JSON.stringify({ schema: 1, method: method.value }))));
  $("gains-apply").addEventListener("click", applyGains);
  $("preset-apply").addEventListener("click", async () => {
    const r = await fetch(`/api/v1/presets/${preset.value}`);
    await uploadText(await r.text(), preset.value);
  });
  $<HTMLInputElement>("file").addEventListener("change", async (ev) => {
    const f = (ev.target as HTMLInputElement).files?.[0];
    if (f) await uploadText(await f.text(), f.name);
  });
  const drop = $("drop");
  drop.addEventListener("dragover", (ev) => {
    ev.preventDefault();
    drop.classList.add("over");
  });
  drop.addEventListener("dragleave", () => drop.classList.remove("over"));
  drop.addEventListener("drop", async (ev) => {
    ev.preventDefault();
    drop.classList.remove("over");
    if (!session?.can_write) return;
    const f = ev.dataTransfer?.files?.[0];
    if (f) await uploadText(await f.text(), f.name);
  });
  $("start").addEventListener("click", async () => {
    const label = $<HTMLInputElement>("label").value.trim();
    const body: any = { schema: 1, action: "start" };
    if (label) body.label = label;
    showReply("run", await command("run", JSON.stringify(body)));
  });
  $("stop").addEventListener("click", async () => showReply("run", await command("run", JSON.stringify({ schema: 1, action: "stop" }))));
  $("take").addEventListener("click", async () => {
    const admin = session?.role === "admin";
    showReply("run", await command("lease", JSON.stringify({ schema: 1, action: admin ? "take" : "acquire" })));
  });
  $("estop").addEventListener("click", async () => {
    const r = await command("estop", JSON.stringify({ schema: 1 }));
    if (!r.ok) alert(`Emergency stop refused: ${r.message}`);
  });
}

// ---- runs ----

async function loadRuns(): Promise<void> {
  const runs: any[] = await getJson("/api/v1/runs");
  const body = $("runs-table").querySelector("tbody")!;
  body.innerHTML = "";
  for (const m of runs.slice().reverse()) {
    const tr = document.createElement("tr");
    const id = m.run_id;
    const f = (name: string, text: string) => `<a href="/api/v1/runs/${id}/files/${name}" download>${text}</a>`;
    tr.innerHTML = `<td><input type="checkbox" value="${id}" data-testid="select-${id}"></td><td>${id}</td><td></td><td>${m.method}</td><td>${m.status}</td><td>${m.samples}</td>` +
      `<td><a href="/api/v1/runs/${id}/samples.csv" download>CSV</a> ${f("manifest.json", "manifest")} ${f("events.jsonl", "events")}</td>`;
    tr.children[2].textContent = m.label ?? "";
    body.append(tr);
  }
}

async function compareRuns(): Promise<void> {
  const ids = [...document.querySelectorAll<HTMLInputElement>("#runs-table input:checked")].map((c) => c.value);
  const runs = [];
  const rows = [];
  for (const id of ids) {
    const csv = await (await fetch(`/api/v1/runs/${id}/samples.csv`)).text();
    const lines = csv.trim().split("\n");
    const head = lines[0].split(",");
    const ti = head.indexOf("t_s");
    const ei = head.indexOf("error_rad");
    const t: number[] = [];
    const e: number[] = [];
    for (const l of lines.slice(1)) {
      const c = l.split(",");
      t.push(Number(c[ti]));
      e.push(Number(c[ei]));
    }
    const s = await getJson(`/api/v1/runs/${id}/scores`);
    const label = `${s.label ?? id} (${s.method})`;
    runs.push({ label, t, e });
    rows.push([label, s.measured.rmse_rad, s.measured.max_abs_error_rad, s.measured.max_error_after_settling_rad, s.measured.mean_overshoot_pct, s.measured.mean_settling_time_s]);
  }
  comparePlot($("plot-compare"), runs);
  const fmt = (v: number | null) => (v === null || v === undefined ? "–" : v.toFixed(4));
  $("scores").innerHTML =
    "<tr><th>run</th><th>RMSE (rad)</th><th>max |e| (rad)</th><th>max e after settling (rad)</th><th>overshoot (%)</th><th>settling (s)</th></tr>" +
    rows.map((r) => `<tr><td>${r[0]}</td>${r.slice(1).map((v) => `<td>${fmt(v as number | null)}</td>`).join("")}</tr>`).join("");
}

// ---- start ----

async function main(): Promise<void> {
  limits = await getJson<Limits>("/api/v1/limits");
  const capacity = Math.ceil(limits.rate_hz * WINDOW_S);
  plots = {
    angle: new LivePlot($("plot-angle"), "Reference and angle", "rad", [
      { label: "reference", stroke: "#888", dash: [6, 4] },
      { label: "angle (measured)", stroke: "#1f77b4" },
      { label: "twin true angle", stroke: "#2ca02c" },
    ], capacity),
    pressure: new LivePlot($("plot-pressure"), "Command and pressure", "kPa", [
      { label: "command", stroke: "#d62728" },
      { label: "measured pressure", stroke: "#9467bd" },
    ], capacity),
    error: new LivePlot($("plot-error"), "Tracking error", "rad", [{ label: "error r - y", stroke: "#ff7f0e" }], capacity),
  };
  controls();
  await loadSession();
  showStatus(await getJson("/api/v1/status"));
  connect();
  pollCamera();
  $("runs-refresh").addEventListener("click", loadRuns);
  $("compare").addEventListener("click", compareRuns);
  await loadRuns();
  document.body.dataset.ready = "1";
}

main().catch((e) => {
  document.body.prepend(Object.assign(document.createElement("p"), { className: "fatal", textContent: `dashboard failed to start: ${e.message ?? e}` }));
});
