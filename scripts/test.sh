#!/usr/bin/env bash
# Runs every test of fingerlab, and installs what they need by itself (a
# fresh machine has only the Rust toolchain, Node.js with npm, Python 3 and
# git). The phases, in order:
#
#   installs  what the build needs: pip packages, mold, cargo-nextest, the
#             dashboard's npm packages; then, in the background while the
#             build runs, what the tests need: Debian's packages (iproute2,
#             g++, the AVR toolchain and simavr, systemd's analyzer,
#             chromium) and zenohd 1.10.2
#   gates     rustfmt; the dashboard's build (tsc, the HTML-sink lint,
#             vite), its pure rules in Node
#   build     every test and bench binary once, linted by clippy with
#             -D warnings as it compiles (clippy-driver as the workspace's
#             compiler: one build, not a check build and then a test build),
#             the camera's `v4l2` feature included, linked with mold
#   unit      every package's unit, property and integration tests
#   tools     the wait, if any, for the background installs
#   e2e       the end-to-end tests against the real binaries, and a smoke
#             run of every benchmark
#   lab       hosts made of network namespaces, the official zenohd
#   firmware  the board's Uno image, and that image in simavr against the server
#   browser   the dashboard in Debian's Chromium
#
# It ends with each phase's wall time, the ten slowest tests and one line
# `N passed, N failed` (issue 24). Set FINGERLAB_SKIP=netns,systemd to skip
# on purpose what needs those; nothing is skipped unasked.
set -uo pipefail
cd "$(dirname "$0")/.."

out=target/test-command
rm -rf "$out"
mkdir -p "$out"
export FINGERLAB_RERUN_LOG="$PWD/$out/reruns.log"
: >"$FINGERLAB_RERUN_LOG"
t_start=$(date +%s)
phases=()
failures=()

# phase NAME COMMAND...: runs it in a subshell with `set -e` (the first
# failing command fails the phase), records its wall time and verdict; the
# phase's status is left in $rc.
phase() {
  local name=$1 t0
  shift
  t0=$(date +%s%N)
  echo "==== $name: $*"
  (set -e; "$@")
  rc=$?
  phases+=("$name $((($(date +%s%N) - t0) / 1000000)) $rc")
  if [ $rc -ne 0 ]; then
    failures+=("$name")
    echo "==== $name FAILED (exit $rc)"
  fi
}

summary() {
  echo
  echo "==== summary"
  printf '%-10s %8s  %s\n' phase "wall (s)" verdict
  local p name ms rc
  for p in "${phases[@]}"; do
    read -r name ms rc <<<"$p"
    printf '%-10s %8d  %s\n' "$name" "$((ms / 1000))" "$([ "$rc" = 0 ] && echo ok || echo "FAILED ($rc)")"
  done
  printf '%-10s %8d\n' total "$(($(date +%s) - t_start))"
  FAILED_PHASES="${failures[*]}" python3 scripts/test_summary.py "$out" || true
}
# a failing phase ends the script early: installs_for_tests is left to
# finish (an apt or dpkg ended midway leaves the machine's packages broken)
on_exit() {
  if [ -n "${tools_pid:-}" ]; then wait "$tools_pid"; fi
  summary
}
trap on_exit EXIT

as_root=""
[ "$(id -u)" -ne 0 ] && as_root="sudo"
apt_updated=""
# apt_install [--no-install-recommends] PACKAGE...
apt_install() {
  local opts=()
  [ "${1:-}" = --no-install-recommends ] && { opts=("$1"); shift; }
  [ $# -gt 0 ] || return 0
  [ -n "$apt_updated" ] || { $as_root apt-get update -qq && apt_updated=1; }
  DEBIAN_FRONTEND=noninteractive $as_root apt-get install -y -qq "${opts[@]}" "$@"
}

# What the build needs is installed first; what only the tests need
# (Chromium, the AVR toolchain, simavr, systemd's analyzer, zenohd) is
# installed in the background while the build runs, at a lower priority
# (the build is the critical path; apt waits on the network and zenohd's
# build fills the cores the build leaves idle while it links). `tools`
# waits for it before the first phase that uses it.
installs() {
  python3 -m pip install --quiet --disable-pip-version-check --root-user-action=ignore "eclipse-zenoh==1.10.2" "mcap==1.6.0" "jsonschema==4.26.0"
  local tool
  for tool in rustfmt clippy; do
    cargo "${tool/rustfmt/fmt}" --version >/dev/null 2>&1 || rustup component add "$tool"
  done
  # mold (the linker) and a C++ compiler (link's sketch test, in the unit phase)
  local build=()
  command -v mold >/dev/null || build+=(mold)
  command -v c++ >/dev/null || build+=(g++)
  apt_install "${build[@]}"
  command -v cargo-nextest >/dev/null || cargo install cargo-nextest --locked
  # the dashboard's npm packages (its build is a gate)
  (cd web && { [ -f node_modules/.package-lock.json ] && [ ! package-lock.json -nt node_modules/.package-lock.json ] || npm ci --no-audit --no-fund; })
}
# iproute2's `ip` (the lab's hosts), Debian's AVR toolchain, Arduino core
# and simavr's library (the Uno image and its run in the emulator),
# systemd's analyzer (the units' check), Chromium, and the official zenoh router (the lab and gateway tests start
# it; about 5 min to build once, kept between runs)
installs_for_tests() {
  local missing=() firmware=()
  command -v ip >/dev/null || missing+=(iproute2)
  command -v systemd-analyze >/dev/null || missing+=(systemd)
  [ -x /usr/bin/chromium ] || missing+=(chromium)
  apt_install "${missing[@]}"
  command -v avr-gcc >/dev/null || firmware+=(gcc-avr binutils-avr)
  [ -f /usr/lib/avr/include/avr/io.h ] || firmware+=(avr-libc)
  [ -f /usr/share/arduino/hardware/arduino/avr/cores/arduino/Arduino.h ] || firmware+=(arduino-core-avr)
  [ -f /usr/include/simavr/sim_avr.h ] || firmware+=(libsimavr-dev)
  apt_install --no-install-recommends "${firmware[@]}"
  command -v zenohd >/dev/null || [ -x "$HOME/.cargo/bin/zenohd" ] || cargo install zenohd --version 1.10.2 --locked
}
phase installs installs
[ $rc -eq 0 ] || exit 1
(renice -n 10 -p "$BASHPID" >/dev/null; set -e; installs_for_tests) >"$out/installs-for-tests.log" 2>&1 &
tools_pid=$!
# tools: waits for installs_for_tests (in this shell: a phase's subshell
# cannot wait for it); its output is in the log named
tools() {
  local t0=$(date +%s%N)
  echo "==== tools: waiting for installs_for_tests ($out/installs-for-tests.log)"
  wait "$tools_pid"
  rc=$?
  tools_pid=""
  phases+=("tools $((($(date +%s%N) - t0) / 1000000)) $rc")
  tail -3 "$out/installs-for-tests.log"
  if [ $rc -ne 0 ]; then
    failures+=(tools)
    echo "==== tools FAILED (exit $rc)"
  fi
}

# One set of flags for every cargo command below, so that they share one
# build: clippy's lints run inside the build of our own crates
# (RUSTC_WORKSPACE_WRAPPER is what `cargo clippy` sets; dependencies are
# compiled by rustc as usual), mold links, and the camera's v4l2 source is
# compiled and linted with the rest (no device here to run it on).
export RUSTC_WORKSPACE_WRAPPER
RUSTC_WORKSPACE_WRAPPER=$(rustup which clippy-driver 2>/dev/null || command -v clippy-driver)
export CLIPPY_ARGS="-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__"
export CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUSTFLAGS="-C link-arg=-fuse-ld=mold"
features=(--workspace --locked --features fingerlab-camera/v4l2)
# the workspace's bench binaries (at most one a package)
benches=(--bench benches --bench control)

gates() {
  cargo fmt --all --check
  # the dashboard: types generated from web/openapi.json, the HTML-sink
  # lint, tsc and vite into web/dist, which the server embeds when cargo
  # builds it below; then its pure rules (src/lease.ts) in Node
  bash scripts/web.sh
  (cd web && node --test --test-reporter=tap tests/unit/ | tee "../$out/node-unit.tap" | grep -E '^# (pass|fail)')
}
phase gates gates
[ $rc -eq 0 ] || exit 1

build() {
  # the tests (each package's unit-test harness and its one integration
  # binary, which makes cargo build the package's programs too: the ones
  # the end-to-end tests start) and the two bench binaries in test mode.
  # Not `cargo build --bins`: without the dev-dependencies some crates'
  # features differ, and it rebuilds half the tree (4 min).
  cargo test "${features[@]}" --no-run
  cargo test "${features[@]}" "${benches[@]}" --no-run
  local bin
  for bin in fingerlab-server fingerlab-camera fingerlab fingerlab-mcu-sim fingerlab-lab-peer upload_and_run; do
    [ -x "target/debug/$bin" ] || { echo "target/debug/$bin was not built" >&2; return 1; }
  done
  # The build's footprint: CI machines may have only a few GB of disk
  # free, and full debug info once made each end-to-end binary ~470 MB and
  # filled one mid-link (Cargo.toml, [profile.dev]).
  local largest
  largest=$(find target/debug/deps -maxdepth 1 -type f -perm -u+x -printf '%s %f\n' | sort -n | tail -1)
  echo "build footprint: target/ $(du -sh target | cut -f1), largest test binary ${largest% *} B (${largest#* })"
  if [ "${largest% *}" -gt 200000000 ]; then
    echo "a test binary is over 200 MB: did [profile.dev] in Cargo.toml regain full debug info?" >&2
    return 1
  fi
  # at most one integration-test and one bench target per package (issue 24)
  cargo metadata --no-deps --format-version 1 | python3 -c '
import json, sys
bad = []
for p in json.load(sys.stdin)["packages"]:
    for kind in ("test", "bench"):
        n = [t["name"] for t in p["targets"] if kind in t["kind"]]
        if len(n) > 1:
            bad.append("%s: %d %s targets %s" % (p["name"], len(n), kind, n))
print("\n".join(bad) or "targets: at most one test and one bench target per package")
sys.exit(1 if bad else 0)'
}
phase build build
[ $rc -eq 0 ] || exit 1

# nextest's runs, each with its own JUnit file for the summary
nextest() {
  local name=$1 status=0
  shift
  cargo nextest run "${features[@]}" --no-fail-fast "$@" || status=$?
  if [ -f target/nextest/default/junit.xml ]; then mv target/nextest/default/junit.xml "$out/junit-$name.xml"; fi
  return $status
}
# the end-to-end and lab tests need the dashboard inside the server binary
export FINGERLAB_REQUIRE_DASHBOARD=1
lab='binary(e2e) & test(/^(lab_|https::across_hosts)/)'
firmware='binary(e2e) & test(/^firmware_avr::/)'

phase unit nextest unit -E 'not binary(e2e)'
# the time the tests waited for installs_for_tests, which ran beside the build
tools
[ $rc -eq 0 ] || exit 1
e2e() {
  local status=0
  nextest e2e -E "binary(e2e) & not ($lab) & not ($firmware)" || status=$?
  # every benchmark's smoke version (`cargo test` runs a bench without `--bench`)
  cargo test "${features[@]}" "${benches[@]}" >"$out/benches.log" 2>&1 || status=1
  grep -E '^---- bench .*: |^test result|FAILED|panicked' "$out/benches.log" || true
  return $status
}
phase e2e e2e
phase lab nextest lab -E "$lab"
firmware() {
  # the sketch for a real board: an Arduino Uno image, its flash and RAM use
  bash firmware/build.sh target/firmware
  # the link decoder's cargo-fuzz target builds where a nightly toolchain is
  # at hand (its stable twin is link/tests/integration/codec.rs)
  if cargo +nightly --version >/dev/null 2>&1; then
    (unset RUSTC_WORKSPACE_WRAPPER CLIPPY_ARGS; CARGO_TARGET_DIR=target/fuzz cargo +nightly build --quiet --manifest-path link/fuzz/Cargo.toml --bin decoder)
  else
    echo "link/fuzz: not built (no nightly toolchain); link/tests/integration/codec.rs runs the same body on stable"
  fi
  nextest firmware -E "$firmware"
}
phase firmware firmware
browser() {
  # the dashboard in Debian's Chromium (never a downloaded browser) against
  # the server binary built above (screenshots in web/test-output/)
  (cd web && node tests/browser.mjs) 2>&1 | tee "$out/browser.log"
}
phase browser browser

[ ${#failures[@]} -eq 0 ]
