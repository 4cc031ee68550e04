"""The end of scripts/test.sh's summary: the ten slowest tests, the reruns
after a machine stall, and the closing line `N passed, N failed`.

It reads what the phases left in the folder given (target/test-command):
nextest's JUnit files (junit-*.xml), the Node unit tests' TAP
(node-unit.tap), the benchmarks' smoke runs (benches.log), the browser tests
(browser.log) and the reruns (reruns.log). FAILED_PHASES (set by test.sh)
names the phases that failed; one that left no test result of its own
(installs, gates, build) counts as one failure, and so does every failed
phase when no test failed.
"""

import os
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path


def main() -> None:
    out = Path(sys.argv[1])
    tests: list[tuple[float, str, bool]] = []  # (seconds, name, passed)

    for junit in sorted(out.glob("junit-*.xml")):
        for case in ET.parse(junit).getroot().iter("testcase"):
            failed = case.find("failure") is not None or case.find("error") is not None
            name = f"{case.get('classname', '')} {case.get('name', '')}".strip()
            tests.append((float(case.get("time", "0") or 0), name, not failed))

    tap = out / "node-unit.tap"
    if tap.exists():
        text = tap.read_text(errors="replace")
        for m in re.finditer(r"^(not ok|ok) \d+ - (.*)\n(?:(?:  .*\n)*?)\s*duration_ms: ([\d.]+)", text, re.M):
            tests.append((float(m.group(3)) / 1000, f"web unit: {m.group(2)}", m.group(1) == "ok"))

    benches = out / "benches.log"
    if benches.exists():
        for m in re.finditer(r"^---- bench (\S+): (ok|FAILED) \(([\d.]+) s\)", benches.read_text(errors="replace"), re.M):
            tests.append((float(m.group(3)), f"bench smoke: {m.group(1)}", m.group(2) == "ok"))
        for m in re.finditer(r"^test result: (ok|FAILED)\. (\d+) passed; (\d+) failed", benches.read_text(errors="replace"), re.M):
            # criterion's test mode and the control crate's bench
            tests += [(0.0, "bench smoke (criterion)", True)] * int(m.group(2))
            tests += [(0.0, "bench smoke (criterion)", False)] * int(m.group(3))

    browser = out / "browser.log"
    if browser.exists():
        for m in re.finditer(r"^test (.*) \.\.\. (ok \((\d+) ms\)|FAILED)", browser.read_text(errors="replace"), re.M):
            ms = float(m.group(3)) if m.group(3) else 0.0
            tests.append((ms / 1000, f"browser: {m.group(1)}", m.group(2).startswith("ok")))

    print()
    print("ten slowest tests:")
    for secs, name, ok in sorted(tests, reverse=True)[:10]:
        print(f"  {secs:7.1f} s  {name}{'' if ok else '  FAILED'}")

    reruns = out / "reruns.log"
    lines = [l for l in reruns.read_text().splitlines() if l.strip()] if reruns.exists() else []
    if lines:
        print(f"reruns after a machine stall (each allowed once): {len(lines)}")
        for l in lines:
            print(f"  {l}")
    else:
        print("reruns after a machine stall: none")

    failed_tests = [n for _, n, ok in tests if not ok]
    for name in failed_tests:
        print(f"FAILED: {name}")
    test_phases = {"unit", "e2e", "lab", "firmware", "browser"}
    failed_phases = [p for p in os.environ.get("FAILED_PHASES", "").split() if p]
    # a phase that failed with no failed test to show for it (installs,
    # gates, build, the firmware's image): one failure each
    bare = [p for p in failed_phases if p not in test_phases or not failed_tests]
    for p in bare:
        print(f"FAILED: phase {p}")
    passed = sum(1 for _, _, ok in tests if ok)
    print(f"{passed} passed, {len(failed_tests) + len(bare)} failed")


if __name__ == "__main__":
    main()
