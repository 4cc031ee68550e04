// Loads one of the dashboard's TypeScript modules into Node for a unit test:
// TypeScript's own transpiler (the devDependency `tsc` uses) strips the
// types, and the JavaScript is imported from a temporary file. Only for
// modules that import nothing but types (the pure rules, such as
// src/lease.ts): a module with a value import is refused, since its
// neighbours are not transpiled with it.

import { mkdtempSync, readFileSync, rmSync, writeFileSync } from "node:fs";
import { tmpdir } from "node:os";
import { dirname, join, resolve } from "node:path";
import { fileURLToPath, pathToFileURL } from "node:url";
import ts from "typescript";

const web = resolve(dirname(fileURLToPath(import.meta.url)), "../..");

/** The module at `web/<path>`, transpiled and imported. */
export async function loadTs(path) {
  const source = readFileSync(join(web, path), "utf8");
  const out = ts.transpileModule(source, {
    fileName: path,
    reportDiagnostics: true,
    compilerOptions: { module: ts.ModuleKind.ESNext, target: ts.ScriptTarget.ES2022, verbatimModuleSyntax: false },
  });
  if (out.diagnostics?.length) {
    throw new Error(`${path}: ${out.diagnostics.map((d) => ts.flattenDiagnosticMessageText(d.messageText, "\n")).join("; ")}`);
  }
  if (/^\s*import\s/m.test(out.outputText)) {
    throw new Error(`${path} imports values from other modules: loadTs only takes modules that import types alone`);
  }
  const dir = mkdtempSync(join(tmpdir(), "fingerlab-unit-"));
  try {
    const file = join(dir, "module.mjs");
    writeFileSync(file, out.outputText);
    return await import(pathToFileURL(file).href);
  } finally {
    rmSync(dir, { recursive: true, force: true });
  }
}
