#!/usr/bin/env bash
# Runs every test of fingerlab. Installs what the tests need by itself:
# the official zenoh package for Python (the Python example is a test) and a
# C++ compiler (the firmware sketch's test).
set -euo pipefail
cd "$(dirname "$0")/.."

python3 -m pip install --quiet --disable-pip-version-check --root-user-action=ignore "eclipse-zenoh==1.10.2" "mcap==1.6.0" "jsonschema==4.26.0"

# ---- gates first: formatting (rustfmt.toml) and lints ([workspace.lints],
# every warning an error), so that a style slip fails in seconds, not after
# the tests (issue 12).
for tool in rustfmt clippy; do
  cargo "${tool/rustfmt/fmt}" --version >/dev/null 2>&1 || rustup component add "$tool"
done
cargo fmt --all --check
cargo clippy --workspace --all-targets --locked -- -D warnings

# iproute2's `ip`: tests/tests/lab_netns.rs builds its hosts from network namespaces.
if ! command -v ip >/dev/null; then
  as_root=""; [ "$(id -u)" -ne 0 ] && as_root="sudo"
  $as_root apt-get update -qq && $as_root apt-get install -y -qq iproute2
fi

# A C++ compiler: link/tests/sketch.rs compiles the board's firmware sketch for the host.
if ! command -v c++ >/dev/null; then
  as_root=""; [ "$(id -u)" -ne 0 ] && as_root="sudo"
  $as_root apt-get update -qq && $as_root apt-get install -y -qq g++
fi

# ---- firmware and camera (issues 11, 17) ------------------------------------
# Debian's AVR toolchain and Arduino core (firmware/build.sh, the Uno image),
# simavr's library (tests/tests/firmware_avr.rs runs that image against the
# server), and V4L2's headers are not needed: the `v4l2` feature's crate
# speaks to the kernel itself. Installed when missing.
fw_missing=""
command -v avr-gcc >/dev/null || fw_missing="$fw_missing gcc-avr binutils-avr"
[ -f /usr/lib/avr/include/avr/io.h ] || fw_missing="$fw_missing avr-libc"
[ -f /usr/share/arduino/hardware/arduino/avr/cores/arduino/Arduino.h ] || fw_missing="$fw_missing arduino-core-avr"
[ -f /usr/include/simavr/sim_avr.h ] || fw_missing="$fw_missing libsimavr-dev"
if [ -n "$fw_missing" ]; then
  as_root=""; [ "$(id -u)" -ne 0 ] && as_root="sudo"
  $as_root apt-get update -qq && DEBIAN_FRONTEND=noninteractive $as_root apt-get install -y -qq --no-install-recommends $fw_missing
fi
# The sketch for a real board: an Arduino Uno image, its flash and RAM use.
bash firmware/build.sh target/firmware
# The V4L2 camera source compiles (no device here to run it on).
cargo check -p fingerlab-camera --features v4l2 --locked
# The cargo-fuzz target of the link decoder builds where a nightly toolchain
# is at hand: with cargo-fuzz's instrumentation if it is installed, else as a
# plain binary (the same code; its stable twin is link/tests/codec.rs).
if cargo +nightly --version >/dev/null 2>&1; then
  if cargo +nightly fuzz --version >/dev/null 2>&1; then
    (cd link/fuzz && cargo +nightly fuzz build decoder)
  else
    echo "link/fuzz: cargo-fuzz is not installed: building the target without its instrumentation"
    CARGO_TARGET_DIR=target/fuzz cargo +nightly build --manifest-path link/fuzz/Cargo.toml --bin decoder
  fi
else
  echo "link/fuzz: not built (no nightly toolchain); link/tests/codec.rs runs the same body on stable"
fi
# ---- end of firmware and camera ------------------------------------------------

# The dashboard first: its npm packages and build (types generated from
# web/openapi.json, the HTML-sink lint, tsc, vite) into web/dist, which the
# server binary embeds when cargo builds it below (skipped when web/dist is
# newer than every source, so that an unchanged dashboard does not make
# cargo rebuild the server).
bash scripts/web.sh
# The dashboard's pure rules (src/lease.ts: what a page may do, its
# heartbeats) in Node, transpiled by the TypeScript devDependency.
(cd web && node --test tests/unit/)

# Unit, property and end-to-end tests, and the benchmarks once in test mode.
# Building the tests also builds every binary the end-to-end tests start
# (each binary's package has integration tests of its own). The dashboard
# test fails if the server was built without the dashboard.
# The lab tests (tests/tests/lab_netns.rs) start the official zenoh router, the library's version (about 5 min to build on 2 cores; kept between runs).
command -v zenohd >/dev/null || cargo install zenohd --version 1.10.2 --locked
FINGERLAB_REQUIRE_DASHBOARD=1 cargo test --workspace --all-targets --locked
# The build's footprint: CI machines may have only a few GB of disk free, and
# full debug info once made each end-to-end binary ~470 MB and filled one
# mid-link (Cargo.toml, [profile.dev]). Fails when a test binary is so big again.
largest=$(find target/debug/deps -maxdepth 1 -type f -perm -u+x -printf '%s %f\n' | sort -n | tail -1)
echo "build footprint: target/ $(du -sh target | cut -f1), largest test binary ${largest% *} B (${largest#* })"
if [ "${largest% *}" -gt 200000000 ]; then
  echo "a test binary is over 200 MB: did [profile.dev] in Cargo.toml regain full debug info?" >&2
  exit 1
fi

# The dashboard in a browser: Debian's Chromium (never a downloaded browser),
# then the browser tests against the server binary built above
# (screenshots in web/test-output/).
if [ ! -x /usr/bin/chromium ]; then
  as_root=""; [ "$(id -u)" -ne 0 ] && as_root="sudo"
  $as_root apt-get update -qq && $as_root apt-get install -y -qq chromium
fi
(cd web && node tests/browser.mjs)
