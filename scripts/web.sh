#!/usr/bin/env bash
# Builds the dashboard into web/dist when it is missing or older than its
# sources: npm ci, then npm run build. The server embeds web/dist when cargo
# builds it (server/build.rs notices a new build), so run this before
# `cargo build` / `cargo install --path server`.
set -euo pipefail
cd "$(dirname "$0")/../web"
if [ ! -f node_modules/.package-lock.json ] || [ package-lock.json -nt node_modules/.package-lock.json ]; then
  npm ci --no-audit --no-fund
fi
if [ ! -f dist/index.html ] || [ -n "$(find src index.html openapi.json package.json package-lock.json vite.config.ts tsconfig.json tests/no-html-sinks.mjs -newer dist/index.html -not -path 'src/generated/*' -print -quit)" ]; then
  npm run build
fi
