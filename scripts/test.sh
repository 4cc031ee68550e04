#!/usr/bin/env bash
# Runs every test of fingerlab. Installs what the tests need by itself.
set -euo pipefail
cd "$(dirname "$0")/.."

# unit, property and end-to-end tests, and the benchmarks once in test mode
cargo test --workspace --all-targets --locked
