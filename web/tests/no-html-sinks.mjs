// The dashboard never parses data as HTML (issue 11; docs/QUALITY.md R8): this
// lint reads every module of web/src with the TypeScript parser and fails
// on any HTML-parsing sink — `innerHTML`, `outerHTML`, `insertAdjacentHTML`,
// `document.write(ln)`, `createContextualFragment`, `DOMParser`,
// `setHTMLUnsafe`, `srcdoc` — on string code (`eval`, `new Function`,
// `setTimeout("...")`) and on inline handlers or styles set as attributes
// (`setAttribute("on...")`, `setAttribute("style")`), which the server's
// CSP refuses anyway. Not even a constant is allowed: the CSP's Trusted
// Types make every such sink throw in Chromium, constant or not, so a
// constant would break the page there; `replaceChildren()` clears an element.
//
// Sinks are found by name in the syntax tree (property accesses, element
// accesses with a literal key, calls), so `el["inner" + "HTML"]` aside, a
// spelling trick does not pass; a computed key naming a sink is refused too.
// Before it reads web/src the lint checks itself on a sample with every
// sink (each must be found) and on clean code (nothing may be found).
//
//   node tests/no-html-sinks.mjs      (npm run lint; part of npm run build)

import { readdirSync, readFileSync, statSync } from "node:fs";
import { join, relative, resolve, dirname } from "node:path";
import { fileURLToPath } from "node:url";
import ts from "typescript";

const SINK_PROPERTIES = new Set(["innerHTML", "outerHTML", "srcdoc"]);
const SINK_CALLS = new Set(["insertAdjacentHTML", "createContextualFragment", "setHTMLUnsafe", "parseHTMLUnsafe", "write", "writeln"]);
const SINK_CONSTRUCTORS = new Set(["DOMParser", "Function"]);
const TIMERS = new Set(["setTimeout", "setInterval"]);

/** Every finding of one source text: `{ line, what }`. */
export function findSinks(fileName, text) {
  const src = ts.createSourceFile(fileName, text, ts.ScriptTarget.Latest, true, ts.ScriptKind.TS);
  const found = [];
  const at = (node, what) => found.push({ line: src.getLineAndCharacterOfPosition(node.getStart(src)).line + 1, what });
  const literal = (n) => n && (ts.isStringLiteral(n) || ts.isNoSubstitutionTemplateLiteral(n)) ? n.text : null;
  const visit = (node) => {
    if (ts.isPropertyAccessExpression(node) && SINK_PROPERTIES.has(node.name.text)) at(node, node.name.text);
    if (ts.isElementAccessExpression(node)) {
      const key = literal(node.argumentExpression);
      if (key !== null && (SINK_PROPERTIES.has(key) || SINK_CALLS.has(key))) at(node, key);
      else if (key === null && !ts.isNumericLiteral(node.argumentExpression) && /HTML|srcdoc/i.test(node.argumentExpression.getText(src))) {
        at(node, `computed ${node.argumentExpression.getText(src)}`);
      }
    }
    if (ts.isCallExpression(node)) {
      const callee = node.expression;
      const name = ts.isPropertyAccessExpression(callee) ? callee.name.text : ts.isIdentifier(callee) ? callee.text : null;
      if (name && SINK_CALLS.has(name) && (name !== "write" && name !== "writeln" || /document/.test(callee.getText(src)))) at(node, name);
      if (name === "eval") at(node, "eval");
      if (name === "Function") at(node, "Function");
      if (name && TIMERS.has(name) && node.arguments[0] && (literal(node.arguments[0]) !== null || ts.isTemplateExpression(node.arguments[0]))) {
        at(node, `${name} with code as a string`);
      }
      if (name === "setAttribute" || name === "setAttributeNS") {
        const attr = literal(node.arguments[name === "setAttribute" ? 0 : 1]);
        if (attr === null) at(node, `${name} with a computed name`);
        else if (/^on/i.test(attr) || /^(style|srcdoc)$/i.test(attr)) at(node, `${name}("${attr}")`);
      }
    }
    if (ts.isNewExpression(node) && ts.isIdentifier(node.expression) && SINK_CONSTRUCTORS.has(node.expression.text)) at(node, `new ${node.expression.text}`);
    ts.forEachChild(node, visit);
  };
  visit(src);
  return found;
}

/** The lint must find each of these, one finding per line, and nothing in CLEAN. */
const SAMPLE = [
  'el.innerHTML = `<td>${label}</td>`;',
  'el.innerHTML = "";',
  'el.outerHTML = x;',
  'el["innerHTML"] = x;',
  'el.insertAdjacentHTML("beforeend", x);',
  'document.write(x);',
  'range.createContextualFragment(x);',
  'new DOMParser().parseFromString(x, "text/html");',
  'frame.srcdoc = x;',
  'eval(x);',
  'new Function(x);',
  'setTimeout("alert(1)", 10);',
  'el.setAttribute("onclick", x);',
  'el.setAttribute("style", "color: red");',
  'el.setAttribute(name, x);',
  'el[sinkName + "HTML"] = x;',
];
const CLEAN = [
  'el.textContent = `<td>${label}</td>`;',
  'el.replaceChildren(h("td", {}, label));',
  'el.setAttribute("aria-label", label);',
  'setTimeout(() => poll(), 250);',
  'el.style.color = "red";',
  'const innerHTMLish = rows[0];',
  'log.write(x);',
].join("\n");

function selfTest() {
  SAMPLE.forEach((line, i) => {
    const f = findSinks(`sample-${i}.ts`, line);
    if (f.length !== 1) throw new Error(`lint self-test: ${f.length} findings in \`${line}\` (want 1)`);
  });
  const clean = findSinks("clean.ts", CLEAN);
  if (clean.length) throw new Error(`lint self-test: clean code flagged: ${JSON.stringify(clean)}`);
}

function sources(dir) {
  return readdirSync(dir).flatMap((name) => {
    const p = join(dir, name);
    if (statSync(p).isDirectory()) return sources(p);
    return /\.(ts|mts|js|mjs)$/.test(name) && !name.endsWith(".d.ts") ? [p] : [];
  });
}

const here = dirname(fileURLToPath(import.meta.url));
if (process.argv[1] && resolve(process.argv[1]) === fileURLToPath(import.meta.url)) {
  selfTest();
  const root = resolve(here, "../src");
  const files = sources(root);
  const problems = files.flatMap((f) => findSinks(f, readFileSync(f, "utf8")).map((p) => `${relative(resolve(here, ".."), f)}:${p.line}: ${p.what}`));
  if (problems.length) {
    console.error(`HTML sinks in the dashboard (build DOM nodes with text instead, see src/dom.ts):\n  ${problems.join("\n  ")}`);
    process.exit(1);
  }
  console.log(`no HTML sinks in ${files.length} modules of web/src (lint checked on ${SAMPLE.length} sinks first)`);
}
