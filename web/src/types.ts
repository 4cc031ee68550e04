// The server's data as the dashboard sees it. Every shape the server
// describes comes from its OpenAPI document: `web/openapi.json` is a
// snapshot of `/api/v1/openapi.json` (a Rust test keeps the two equal) and
// `npm run build` generates `src/generated/openapi.ts` from it with
// openapi-typescript, so a field renamed on the server fails `tsc` here.
//
// The WebSocket's messages are not an HTTP route's response, so OpenAPI
// cannot describe their envelope; their payloads are the documented
// messages (StatusMsg, StateMsg, EventMsg, and the telemetry frame in
// columns of AngleMsg and PressureMsg fields). The envelope is checked at
// run time in `parseStreamMessage` before anything reads it.

import type { components } from "./generated/openapi";

type Schemas = components["schemas"];

export type Reply = Schemas["Reply"];
export type StatusMsg = Schemas["StatusMsg"];
export type StateMsg = Schemas["StateMsg"];
export type EventMsg = Schemas["EventMsg"];
export type AngleMsg = Schemas["AngleMsg"];
export type PressureMsg = Schemas["PressureMsg"];
export type SessionInfo = Schemas["SessionInfo"];
export type Limits = Schemas["Limits"];
export type Bound = Schemas["Bound"];
export type RunManifest = Schemas["RunManifest"];
export type RunScores = Schemas["RunScores"];
export type RigEntry = Schemas["RigEntry"];
export type ReferenceInfo = Schemas["ReferenceInfo"];
export type GainsMsg = Schemas["GainsMsg"];

/** Every field of `T` as a column (one value per loop step). */
type Columns<T> = { [K in keyof T]-?: Exclude<T[K], undefined>[] };

/** The angle and pressure fields a telemetry frame carries, in columns. */
export type TelemetryColumns = Columns<
  Pick<AngleMsg, "seq" | "t_s" | "run" | "reference_rad" | "angle_rad" | "error_rad" | "true_angle_rad"> &
    Pick<PressureMsg, "command_kpa" | "pressure_kpa">
>;

/** One message of `/api/v1/stream` (server/src/http/stream.rs). */
export type StreamMessage =
  | { type: "hello"; rate_hz: number; frame_hz: number; every: number; loop_rate_hz: number; status: StatusMsg }
  | ({ type: "telemetry"; dropped: number } & TelemetryColumns)
  | { type: "state"; state: StateMsg }
  | { type: "event"; event: EventMsg };

const isObject = (v: unknown): v is Record<string, unknown> => typeof v === "object" && v !== null && !Array.isArray(v);

const TELEMETRY_COLUMNS: (keyof TelemetryColumns)[] = [
  "seq", "t_s", "run", "reference_rad", "angle_rad", "error_rad", "true_angle_rad", "command_kpa", "pressure_kpa",
];

/**
 * A stream message from its JSON text, or null when it is not one the
 * dashboard knows (it is then ignored, and said on the console): the
 * envelope and the columns' lengths are checked; the payload objects are
 * the server's documented messages.
 */
export function parseStreamMessage(text: string): StreamMessage | null {
  let m: unknown;
  try {
    m = JSON.parse(text);
  } catch {
    return null;
  }
  if (!isObject(m)) return null;
  switch (m.type) {
    case "hello":
      return isObject(m.status) && typeof m.rate_hz === "number" ? (m as StreamMessage) : null;
    case "state":
      return isObject(m.state) ? (m as StreamMessage) : null;
    case "event":
      return isObject(m.event) && typeof m.event.message === "string" ? (m as StreamMessage) : null;
    case "telemetry": {
      if (typeof m.dropped !== "number" || !Array.isArray(m.seq)) return null;
      const n = m.seq.length;
      const ok = TELEMETRY_COLUMNS.every((c) => Array.isArray(m[c]) && (m[c] as unknown[]).length === n);
      return ok ? (m as StreamMessage) : null;
    }
    default:
      return null;
  }
}

/** A number field of an object the document leaves open (`Object`), or null. */
export function numberField(o: unknown, name: string): number | null {
  if (!isObject(o)) return null;
  const v = o[name];
  return typeof v === "number" && Number.isFinite(v) ? v : null;
}

/** The reference info in an accepted reference reply's `data`, or null. */
export function referenceInfo(data: unknown): ReferenceInfo | null {
  if (!isObject(data)) return null;
  const { points, duration_s, max_angle_rad } = data;
  if (typeof points !== "number" || typeof duration_s !== "number" || typeof max_angle_rad !== "number") return null;
  return { points, duration_s, max_angle_rad };
}
