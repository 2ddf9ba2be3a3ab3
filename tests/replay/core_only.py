"""The core-only install (``pip install .``, no extras) runs the replay tools on the golden
logs, and the verbs that need an extra say so in one line with exit status 2.

Run by ``make test`` with the core environment's interpreter (``.venv-core``)::

    .venv-core/bin/python tests/replay/core_only.py [--reference .venv/bin/handover]

With ``--reference``, rescore and diagnose must print the same JSON as the full install.
Exits 1 with the failed check when one fails.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
GOLDEN = sorted((REPO / "recordings" / "golden").glob("*.mcap"))
HEAVY = ("torch", "pybullet", "coacd", "filterpy", "trimesh", "cv2", "scipy")
VERBS = ("branch", "calibrate-gripper", "compare", "demo", "diagnose", "evaluate",
         "import-estimates", "inspect", "lode", "perceive", "rescore", "resimulate", "run",
         "simulate", "sweep", "synth", "train-filling", "view")  # fmt: skip


def _run(exe: Path, *args: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True,
                          timeout=600, cwd=REPO)  # fmt: skip


def _check(ok: bool, what: str) -> None:
    if not ok:
        print(f"core-only install: FAILED: {what}", file=sys.stderr)
        sys.exit(1)
    print(f"core-only install: ok: {what}")


def main(argv: list[str] | None = None) -> int:
    """Run every check; exit status 0 when all pass."""
    parser = argparse.ArgumentParser()
    parser.add_argument("--reference", type=Path, help="handover of the full install")
    args = parser.parse_args(argv)
    exe = Path(sys.executable).with_name("handover")
    present = [m for m in HEAVY if importlib.util.find_spec(m) is not None]
    _check(not present, f"none of {', '.join(HEAVY)} installed (found: {present or 'none'})")
    help_text = _run(exe, "--help").stdout
    listed = {line.split()[0] for line in help_text.splitlines() if line.startswith("  ")
              and line.strip()}  # fmt: skip
    _check(set(VERBS) <= listed, f"handover --help lists every verb (missing: "
                                 f"{sorted(set(VERBS) - listed) or 'none'})")
    _check(len(GOLDEN) >= 5, f"{len(GOLDEN)} golden logs found")
    outputs = {}
    for verb in ("rescore", "diagnose"):
        done = _run(exe, verb, *GOLDEN, "--json")
        _check(done.returncode == 0, f"{verb} of the golden logs: exit {done.returncode} "
                                     f"{done.stderr.strip()[-300:]}")  # fmt: skip
        doc = json.loads(done.stdout)
        _check(len(doc["results"]) == len(GOLDEN), f"{verb}: one result per log")
        outputs[verb] = done.stdout
    scores = [r["scores"]["human_safety_1"] for r in json.loads(outputs["rescore"])["results"]]
    _check(all(isinstance(s, float) for s in scores), "rescore: psi_h of every golden log")
    same = _run(exe, "compare", GOLDEN[0], GOLDEN[0])
    _check(same.returncode == 0, f"compare of a golden with itself: exit {same.returncode}")
    other = _run(exe, "compare", GOLDEN[0], GOLDEN[1])
    _check(other.returncode == 1, f"compare of two different goldens: exit {other.returncode}")
    _check(_run(exe, "inspect", GOLDEN[0]).returncode == 0, "inspect of a golden log")
    with tempfile.TemporaryDirectory() as tmp:
        for verb, extra, verb_args in (("simulate", "sim", ["scripted:low", "--out", tmp]),
                                       ("perceive", "perception",
                                        ["recordings/demo", "--out", tmp]),
                                       ("run", "all", ["recordings/demo", "--out", tmp])):
            done = _run(exe, verb, *verb_args)
            line = f"handover {verb} needs the [{extra}] extra"
            _check(done.returncode == 2 and done.stderr.count("\n") == 1 and line in done.stderr
                   and f"pip install 'handover-replay[{extra}]'" in done.stderr,
                   f"{verb} without its extra: exit 2, one line ({done.stderr.strip()[-300:]})")
    if args.reference is not None:
        for verb in ("rescore", "diagnose"):
            ref = subprocess.run([str(args.reference), verb, *GOLDEN, "--json"],
                                 capture_output=True, text=True, timeout=600, cwd=REPO)
            _check(ref.returncode == 0 and ref.stdout == outputs[verb],
                   f"{verb}: the same JSON as the full install")
    return 0


if __name__ == "__main__":
    sys.exit(main())
