"""``diagnose --explain``: which what-if branch would have avoided a failure.

For each warn or error finding, a few changes that address its kind (see
:data:`CANDIDATES`: the person holding still for a target switch, a firmer
grip for a slip, a slower arm for a tip-over, …) are tried as branches of the
run from a little before the finding's first frame. Each branch is diagnosed
in turn; a change *avoids* the finding when the branch has no finding of that
kind from the branch frame on.

The branches run in the simulator, which ``replay`` never imports: the
``branch`` subcommand is loaded through the ``handover.commands`` entry point
(like the dispatcher does), so ``--explain`` needs the ``[sim]`` extra and
says so in one line when it is missing.

>>> [c.label for c in CANDIDATES["target_switching"]]
['--freeze-hand']
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import math
from collections.abc import Callable
from importlib.metadata import entry_points
from pathlib import Path

import numpy as np

from replay import schema
from replay.errors import InputError
from replay.findings import Finding
from replay.log import Episode, read_episode

LEAD_FRAMES = 5
"""Branch this many frames before the finding's first frame (the cause comes before)."""

PERSON_FLAGS = ("--freeze-hand", "--hand-offset", "--estimator")
"""``handover branch`` flags that change the person's per-frame estimates from frame K."""


@dataclasses.dataclass(frozen=True)
class Candidate:
    """One change to try: its ``handover branch`` flags, and where to branch: a little before
    the finding (``"finding"``) or where the run entered a phase (``"grasp"``: a grip is
    decided when the gripper closes, long before the container slips)."""

    args: tuple[str, ...]
    anchor: str = "finding"

    @property
    def label(self) -> str:
        """The flags as typed on the command line."""
        return " ".join(self.args)

    @property
    def changes_person(self) -> bool:
        """Whether it changes the person's per-frame estimates (hands, container pose): a
        branch can only do that at a frame the recording has (see :func:`explain`)."""
        return any(a in PERSON_FLAGS for a in self.args)


CANDIDATES: dict[str, tuple[Candidate, ...]] = {
    "target_switching": (Candidate(("--freeze-hand",)),),
    "no_safe_region": (Candidate(("--hand-offset", "0,0,-0.06")),),
    "not_executed": (Candidate(("--hand-offset", "0,0,-0.06")), Candidate(("--freeze-hand",))),
    "arm_cannot_follow": (Candidate(("--set", "max_speed_m_s=0.25")),),
    "slip": (Candidate(("--set", "effort_override=1.25"), "grasp"),
             Candidate(("--set", "tighter_m=0.02"), "grasp")),
    "drop": (Candidate(("--set", "effort_override=1.25"), "grasp"),
             Candidate(("--set", "tighter_m=0.02"), "grasp")),
    "tip_over": (Candidate(("--set", "max_accel_m_s2=1.0", "--set", "max_speed_m_s=0.25")),),
    "missed_delivery": (Candidate(("--set", "deliver_timeout_s=12")),),
    "robot_collision": (Candidate(("--set", "max_speed_m_s=0.25")),),
}
"""Changes worth trying per finding kind (kinds without an entry are not explained)."""


@dataclasses.dataclass(frozen=True)
class Explanation:
    """A tried branch: the finding, the change, where it branched, and whether it helped."""

    finding: Finding
    change: str
    at_frame: int
    avoided: bool
    outcome: str
    branch_log: str

    def as_dict(self) -> dict[str, object]:
        """JSON-ready dict."""
        return {"kind": self.finding.kind, "frames": self.finding.frames, "change": self.change,
                "at_frame": self.at_frame, "avoided": self.avoided, "outcome": self.outcome,
                "branch_log": self.branch_log}  # fmt: skip


@dataclasses.dataclass(frozen=True)
class BranchCommand:
    """The simulator's ``branch`` subcommand: its argument parser and its runner."""

    parser: argparse.ArgumentParser
    run: Callable[[argparse.Namespace], int]


def load_branch_command() -> BranchCommand:
    """The simulator's ``branch`` subcommand, through its entry point (replay imports no sim);
    InputError (one line) when the ``[sim]`` extra is not installed."""
    found = [ep for ep in entry_points(group="handover.commands") if ep.name == "branch"]
    if not found:
        raise InputError("diagnose --explain runs what-if branches in the simulator: install the "
                         "[sim] extra (pip install 'handover-replay[sim]')")  # fmt: skip
    command = found[0].load()
    parser = argparse.ArgumentParser(prog="handover branch")
    command.add_arguments(parser)
    return BranchCommand(parser, command.run)


def explain(
    log_path: Path, findings: list[Finding], out_dir: Path,
    branch: BranchCommand | None = None,
) -> list[Explanation]:  # fmt: skip
    """Try the :data:`CANDIDATES` of every warn/error finding of ``log_path`` as branches
    into ``out_dir/<kind>-<n>/``; returns one :class:`Explanation` per branch tried."""
    from replay.diagnose import diagnose

    command = branch or load_branch_command()
    out: list[Explanation] = []
    parent = read_episode(log_path, entities=["sim/phase", "scores",
                                              schema.SIM_INPUT_PROPERTIES.path])  # fmt: skip
    last = int(parent.require("scores").frames[-1])
    recorded = _recorded_frames(parent)
    for f in findings:
        if f.severity == "info":
            continue
        for i, cand in enumerate(CANDIDATES.get(f.kind, ())):
            start, end = f.frame_start, last
            if cand.changes_person and recorded is not None:
                # the run goes on past the recording holding the person's last pose, and a
                # change of the person can only start at a recorded frame: a finding at or
                # after the end is addressed a little before the recording ends
                start, end = min(start, recorded), min(end, recorded)
            k = _phase_frame(parent, cand.anchor) if cand.anchor != "finding" else None
            if k is None or k > start:
                k = start - LEAD_FRAMES
            k = min(max(k, 0), max(end - 1, 0))
            target = out_dir / f"{f.kind}-{f.frame_start}-{i}"
            ns = command.parser.parse_args(
                [str(log_path), "--at-frame", str(k), "--out", str(target), *cand.args])
            with contextlib.redirect_stdout(io.StringIO()):
                command.run(ns)
            child_log = target / "run.mcap"
            child = read_episode(child_log)
            again = [g for g in diagnose(child) if g.kind == f.kind and g.frame_end >= k
                     and g.severity != "info"]  # fmt: skip
            outcome_ch = child.get("sim/outcome")
            outcome = str(outcome_ch.last()) if outcome_ch is not None and len(outcome_ch) else ""
            out.append(Explanation(f, cand.label, k, not again, outcome, str(child_log)))
    return out


def _recorded_frames(ep: Episode) -> int | None:
    """How many frames of the person the run read (its inputs' ``n_frames``; the simulation
    goes on after them with the last pose held); None for a log without simulator inputs."""
    ch = ep.get(schema.SIM_INPUT_PROPERTIES.path)
    if ch is None or not len(ch):
        return None
    props = dict(zip(schema.SIM_INPUT_PROPERTIES.fields,
                     np.asarray(ch.last(), np.float64), strict=True))  # fmt: skip
    n = float(props["n_frames_1"])
    return int(n) if math.isfinite(n) else None


def _phase_frame(ep: Episode, phase: str) -> int | None:
    """The frame at which the logged run entered ``phase`` (None when it never did)."""
    ch = ep.get("sim/phase")
    if ch is None:
        return None
    for frame, value in zip(ch.frames, ch.values, strict=True):
        if str(value) == phase:
            return int(frame)
    return None


def format_explanations(items: list[Explanation]) -> str:
    """Terminal lines: per tried branch, whether it avoided the finding."""
    if not items:
        return "  explain: no warn/error finding with a branch to try"
    lines = []
    for e in items:
        verdict = "avoids it" if e.avoided else "does not avoid it"
        lines.append(f"  explain {e.finding.kind} (frames {e.finding.frames}): branch --at-frame "
                     f"{e.at_frame} {e.change} {verdict} (outcome {e.outcome}) -> {e.branch_log}")
    return "\n".join(lines)
