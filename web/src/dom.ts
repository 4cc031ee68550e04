// The one way the dashboard makes markup: DOM nodes whose text is set as
// text. Nothing here parses HTML, so a run label such as
// `<img src=x onerror=...>` is shown as those characters, never run
// (docs/ARCHITECTURE.md, Security; docs/QUALITY.md R8). `tests/no-html-sinks.mjs` fails the
// build if any module uses an HTML-parsing sink, and the server's
// Content-Security-Policy (Trusted Types) makes such a sink throw.

/** A child: a node, or text (numbers are shown as text too); null and undefined are skipped. */
export type Child = Node | string | number | null | undefined;

/** Properties an element may be given: plain DOM properties, no HTML. */
export interface Props {
  id?: string;
  className?: string;
  title?: string;
  href?: string;
  download?: string;
  type?: string;
  value?: string;
  htmlFor?: string;
  inputMode?: string;
  checked?: boolean;
  disabled?: boolean;
  hidden?: boolean;
  /** `data-*` attributes, e.g. `{ testid: "x" }` for `data-testid="x"`. */
  data?: Record<string, string>;
}

/** An element with properties and children; strings become text nodes. */
export function h<K extends keyof HTMLElementTagNameMap>(tag: K, props: Props = {}, ...children: Child[]): HTMLElementTagNameMap[K] {
  const el = document.createElement(tag);
  const { data, ...rest } = props;
  Object.assign(el, rest);
  if (data) for (const [k, v] of Object.entries(data)) el.dataset[k] = v;
  append(el, ...children);
  return el;
}

/** Appends children (text as text nodes). */
export function append(parent: Node, ...children: Child[]): void {
  for (const c of children) {
    if (c === null || c === undefined) continue;
    parent.appendChild(typeof c === "string" || typeof c === "number" ? document.createTextNode(String(c)) : c);
  }
}

/** An element of index.html by id; a missing one is a bug of the page, reported with its id. */
export function byId<T extends HTMLElement = HTMLElement>(id: string): T {
  const el = document.getElementById(id);
  if (!el) throw new Error(`the page has no #${id}`);
  return el as T;
}

/** Sets an element's text. */
export function setText(id: string, text: string): void {
  byId(id).textContent = text;
}

/** A number with a unit, or a dash when there is none. */
export function fmt(v: number | null | undefined, digits: number, unit = ""): string {
  if (v === null || v === undefined || !Number.isFinite(v)) return "–";
  return unit ? `${v.toFixed(digits)} ${unit}` : v.toFixed(digits);
}
