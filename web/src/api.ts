// The server's HTTP interface (system.md, HTTP interface): bearer token from
// the session only, JSON replies `{ok, code, message, field, data}`.

const TOKEN_KEY = "fingerlab.token";

export function token(): string | null {
  return sessionStorage.getItem(TOKEN_KEY);
}

export function setToken(t: string | null): void {
  if (t) sessionStorage.setItem(TOKEN_KEY, t);
  else sessionStorage.removeItem(TOKEN_KEY);
}

function headers(extra: Record<string, string> = {}): Record<string, string> {
  const h: Record<string, string> = { ...extra };
  const t = token();
  if (t) h["Authorization"] = `Bearer ${t}`;
  return h;
}

export interface Reply {
  ok: boolean;
  code?: string;
  message?: string;
  field?: string;
  data?: any;
}

export async function getJson<T = any>(path: string): Promise<T> {
  const r = await fetch(path, { headers: headers() });
  const body = await r.json();
  if (!r.ok) throw Object.assign(new Error(body.message ?? r.statusText), body);
  return body as T;
}

/** A write: `/api/v1/<name>` with a body; never throws, the reply says why not. */
export async function command(name: string, body: string, contentType = "application/json"): Promise<Reply> {
  try {
    const r = await fetch(`/api/v1/${name}`, { method: "POST", headers: headers({ "Content-Type": contentType }), body });
    return (await r.json()) as Reply;
  } catch (e) {
    return { ok: false, code: "http.unreachable", message: `the server did not answer: ${e}` };
  }
}

export interface Session {
  client: string;
  role: string | null;
  can_write: boolean;
  tokens_required: boolean;
  refusal: string | null;
}

export interface Bound {
  field: string;
  min: number | null;
  min_inclusive: boolean;
  max: number | null;
  rule: string;
}

export interface Limits {
  gains: Bound[];
  reference_limit_rad: number;
  methods: string[];
  presets: string[];
  u_max_kpa: number;
  rate_hz: number;
  max_label_chars: number;
  max_reference_bytes: number;
}

/** The in-page check of a gain against the server's bounds (control.md section 4). */
export function checkGain(b: Bound, text: string): string | null {
  if (text.trim() === "") return null;
  const v = Number(text);
  if (!Number.isFinite(v)) return `${b.field} must be a finite number`;
  if (b.min !== null && (b.min_inclusive ? v < b.min : v <= b.min)) return `${b.field} = ${v} breaks ${b.rule}`;
  if (b.max !== null && v >= b.max) return `${b.field} = ${v} breaks ${b.rule}`;
  return null;
}
