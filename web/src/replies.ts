// The server's refusals shown beside the field they name (docs/ARCHITECTURE.md,
// Dashboard: "server errors shown next to the field"), as text.

import type { Reply } from "./types";

/** Shows a problem (or clears it with null) in `#err-<field>`, if the page has one. */
export function showError(field: string, r: Reply | string | null): void {
  const el = document.getElementById(`err-${field}`);
  if (!el) return;
  el.textContent = r === null ? "" : typeof r === "string" ? r : `${r.message ?? "refused"} (${r.code ?? "?"})`;
}

/** Clears every shown problem, then shows a refusal beside the field it names, else beside the control. */
export function showReply(control: string, r: Reply): void {
  document.querySelectorAll(".err").forEach((e) => (e.textContent = ""));
  if (r.ok) return;
  const target = r.field && document.getElementById(`err-${r.field}`) ? r.field : control;
  showError(target, r);
}
