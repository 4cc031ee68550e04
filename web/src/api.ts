// The server's HTTP interface (docs/ARCHITECTURE.md, HTTP interface): bearer token from
// the tab's session storage only, JSON replies `{ok, code, message, field, data}`.

import type { Bound, Reply } from "./types";

const TOKEN_KEY = "fingerlab.token";

/**
 * The rig this page drives: `/rigs/<rig>/` (through a lab gateway, or a rig
 * server's own rig-scoped path) names it; a rig server's `/` is its one rig.
 */
export function rigOfPage(): string | null {
  const m = /^\/rigs\/([a-z0-9_-]{1,64})\/?$/.exec(location.pathname);
  return m ? m[1] : null;
}

/** Where this page's rig's API is: `/api/v1/rigs/<rig>` or a rig server's `/api/v1`. */
export function apiBase(): string {
  const rig = rigOfPage();
  return rig ? `/api/v1/rigs/${rig}` : "/api/v1";
}

/** `apiBase()` joined with `path` (`"status"`, `"runs/x"`). */
export const api = (path: string): string => `${apiBase()}/${path}`;

export function token(): string | null {
  return sessionStorage.getItem(TOKEN_KEY);
}

export function setToken(t: string | null): void {
  if (t) sessionStorage.setItem(TOKEN_KEY, t);
  else sessionStorage.removeItem(TOKEN_KEY);
}

/** The name this page gives itself (the lease holder's name when it has no token). */
const CLIENT_NAME = "dashboard";

function headers(extra: Record<string, string> = {}): Record<string, string> {
  const h: Record<string, string> = { "X-Fingerlab-Client": CLIENT_NAME, ...extra };
  const t = token();
  if (t) h["Authorization"] = `Bearer ${t}`;
  return h;
}

/** A GET whose JSON body is one of the documented responses; a refusal throws with its message. */
export async function getJson<T>(path: string): Promise<T> {
  const r = await fetch(path, { headers: headers() });
  const body: unknown = await r.json();
  if (!r.ok) {
    const reply = body as Partial<Reply>;
    throw new Error(`${reply.message ?? r.statusText}${reply.code ? ` (${reply.code})` : ""}`);
  }
  return body as T;
}

/** A write: `<api base>/<name>` with a body; never throws, the reply says why not. */
export async function command(name: string, body: string, contentType = "application/json"): Promise<Reply> {
  try {
    const r = await fetch(api(name), { method: "POST", headers: headers({ "Content-Type": contentType }), body });
    return (await r.json()) as Reply;
  } catch (e) {
    return { schema: 1, ok: false, code: "http.unreachable", message: `the server did not answer: ${e}` };
  }
}

/** The in-page check of a gain against the server's bounds (docs/MODEL.md §4). */
export function checkGain(b: Bound, text: string): string | null {
  if (text.trim() === "") return null;
  const v = Number(text);
  if (!Number.isFinite(v)) return `${b.field} must be a finite number`;
  const min = b.min ?? null;
  const max = b.max ?? null;
  if (min !== null && (b.min_inclusive ? v < min : v <= min)) return `${b.field} = ${v} breaks ${b.rule}`;
  if (max !== null && v >= max) return `${b.field} = ${v} breaks ${b.rule}`;
  return null;
}
