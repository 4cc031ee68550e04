#!/usr/bin/env bash
# Runs every test of fingerlab. Installs what the tests need by itself:
# the official zenoh package for Python (the Python example is a test) and a
# C++ compiler (the firmware sketch's test).
set -euo pipefail
cd "$(dirname "$0")/.."

python3 -m pip install --quiet --disable-pip-version-check --root-user-action=ignore "eclipse-zenoh==1.10.2"

# A C++ compiler: link/tests/sketch.rs compiles the board's firmware sketch for the host.
if ! command -v c++ >/dev/null; then
  as_root=""; [ "$(id -u)" -ne 0 ] && as_root="sudo"
  $as_root apt-get update -qq && $as_root apt-get install -y -qq g++
fi

# The dashboard first: its npm packages and build (types generated from
# web/openapi.json, the HTML-sink lint, tsc, vite) into web/dist, which the
# server binary embeds when cargo builds it below (skipped when web/dist is
# newer than every source, so that an unchanged dashboard does not make
# cargo rebuild the server).
bash scripts/web.sh

# Unit, property and end-to-end tests, and the benchmarks once in test mode.
# Building the tests also builds every binary the end-to-end tests start
# (each binary's package has integration tests of its own). The dashboard
# test fails if the server was built without the dashboard.
FINGERLAB_REQUIRE_DASHBOARD=1 cargo test --workspace --all-targets --locked

# The dashboard in a browser: Debian's Chromium (never a downloaded browser),
# then the browser tests against the server binary built above
# (screenshots in web/test-output/).
if [ ! -x /usr/bin/chromium ]; then
  as_root=""; [ "$(id -u)" -ne 0 ] && as_root="sudo"
  $as_root apt-get update -qq && $as_root apt-get install -y -qq chromium
fi
(cd web && node tests/browser.mjs)
