#!/usr/bin/env bash
# Runs every test of fingerlab. Installs what the tests need by itself:
# the official zenoh package for Python (the Python example is a test).
set -euo pipefail
cd "$(dirname "$0")/.."

python3 -m pip install --quiet --disable-pip-version-check --root-user-action=ignore "eclipse-zenoh==1.10.2"

# Unit, property and end-to-end tests, and the benchmarks once in test mode.
# Building the tests also builds every binary the end-to-end tests start
# (each binary's package has integration tests of its own).
cargo test --workspace --all-targets --locked
