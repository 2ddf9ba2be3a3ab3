"""The labelled corpus of ``bench_diagnose.py``: run logs with the failures each holds and
their frames.

Three sources, each run labelled by how it was made (never by running the detectors):

* ``synthetic``: :func:`tests.replay.handover_cases.write_case` episodes with a failure
  injected at documented frames (every perception-side failure lives here: the jug tracked,
  missing / jumping / swapped / implausible hand keypoints, target switching with and without
  a hand contact following), clean ones with other noise seeds;
* ``simulated``: real ``handover simulate`` runs: the golden logs of ``recordings/golden``
  (oracle estimates of the sample recordings and the scripted low case) and scripted
  failures simulated for real (``covering``: no safe region, hold-back, NE;
  ``small_effort``: a grip too weak to hold the cup, which slips and drops); their labels
  come from the scenario (what the recording or script was made to show) and, for the
  frames, from the raw measurement that shows it (the safe-region interval NaN, the
  container leaving the gripper);
* ``injected``: edits of those real logs where simulating the failure is not the honest way
  (a tip-over, a miss at delivery, a lost grip, the simulated container off the hand, a
  robot link pressing on the table or a hand, a target switch between two disjoint regions
  with and without a hand contact following), at known frames.

Example::

    from benchmarks.diagnose_corpus import build_corpus
    runs = build_corpus(Path("out/diagnose_corpus"))   # [CorpusRun(name, path, labels, ...)]
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from replay import schema  # noqa: E402
from replay.derived_log import write_light_copy  # noqa: E402
from replay.log import Channel, Episode, read_episode  # noqa: E402
from tests.replay.handover_cases import Faults, write_case  # noqa: E402

GOLDEN = REPO / "recordings" / "golden"


@dataclasses.dataclass(frozen=True)
class Label:
    """One known failure of a run: finding kind and inclusive frame range."""

    kind: str
    frame_start: int
    frame_end: int


@dataclasses.dataclass(frozen=True)
class CorpusRun:
    """One labelled log of the corpus."""

    name: str
    path: Path
    source: str  # synthetic | simulated | injected
    labels: tuple[Label, ...]

    @property
    def clean(self) -> bool:
        """No failure labelled: no warn or error finding may be reported."""
        return not self.labels


# --- synthetic: handover_cases with injected faults at documented frames -----------------
_END = 149  # last frame of a handover_cases episode (1200 steps / 8)
SYNTHETIC: dict[str, tuple[Faults, tuple[Label, ...]]] = {
    "clean": (Faults(), ()),
    "clean_nogt": (Faults(gt=False), ()),
    "target_switch": (Faults(target_switch=True), (Label("target_switching", 45, 51),)),
    "switch_contact": (Faults(target_switch=True, switch_contact=True),
                       (Label("target_switching", 45, 55),)),
    "wrong_object": (Faults(wrong_object=True), (Label("wrong_object", 40, 55),)),
    "wrong_object_nogt": (Faults(wrong_object=True, gt=False), (Label("wrong_object", 40, 56),)),
    "hand_missing": (Faults(hand_missing=True), (Label("hand_missing", 40, 50),)),
    "hand_bone": (Faults(hand_bone=True), (Label("hand_implausible", 30, 34),)),
    "hand_jump": (Faults(hand_jump=True), (Label("hand_jump", 25, 26),)),
    "hands_swapped": (Faults(hands_swapped=True), (Label("hands_swapped", 50, 61),)),
    "hands_swapped_nogt": (Faults(hands_swapped=True, gt=False),
                           (Label("hands_swapped", 50, 61),)),
    "no_region": (Faults(no_region=True), (Label("no_safe_region", 20, 70),
                                           Label("not_executed", 0, _END))),
    "arm_stuck": (Faults(arm_stuck=True), (Label("arm_cannot_follow", 30, 30),
                                           Label("not_executed", 0, _END))),
    "slip": (Faults(slip=True), (Label("slip", 100, 105),)),
    "drop": (Faults(drop=True), (Label("drop", 100, _END),)),
    "tip_over": (Faults(tip_over=True), (Label("tip_over", 138, 149),)),
    "miss": (Faults(miss=True), (Label("missed_delivery", 138, 149),)),
    "mismatch": (Faults(mismatch=True), (Label("perception_sim_mismatch", 0, 70),)),
    "jump_and_slip": (Faults(hand_jump=True, slip=True),
                      (Label("hand_jump", 25, 26), Label("slip", 100, 105))),
    "missing_and_miss": (Faults(hand_missing=True, miss=True, gt=False),
                         (Label("hand_missing", 40, 50), Label("missed_delivery", 138, 149))),
}
SEEDS: dict[str, tuple[str, int]] = {  # other noise seeds of some cases
    "clean_seed1": ("clean", 1), "clean_seed2": ("clean", 2), "clean_nogt_seed3": ("clean_nogt", 3),
    "hand_jump_seed4": ("hand_jump", 4), "hands_swapped_seed5": ("hands_swapped_nogt", 5),
    "wrong_object_seed6": ("wrong_object_nogt", 6), "wrong_object_seed7": ("wrong_object", 7),
    "wrong_object_seed8": ("wrong_object_nogt", 8), "arm_stuck_seed9": ("arm_stuck", 9),
    "arm_stuck_seed10": ("arm_stuck", 10), "switch_contact_seed11": ("switch_contact", 11),
    "no_region_seed12": ("no_region", 12), "hand_bone_seed13": ("hand_bone", 13),
    "hand_missing_seed14": ("hand_missing", 14),
}


def synthetic_runs(out: Path) -> list[CorpusRun]:
    """Write every synthetic case (and its seed variants) into ``out``."""
    runs = []
    todo = [(name, name, 0) for name in SYNTHETIC] + [(n, c, s) for n, (c, s) in SEEDS.items()]
    for name, case, seed in todo:
        faults, labels = SYNTHETIC[case]
        path = write_case(out, name, faults, formats=("mcap",), seed=seed)["mcap"]
        runs.append(CorpusRun(name, path, "synthetic", labels))
    return runs


# --- simulated: goldens and scripted failures simulated for real -------------------------
def _frames_where(ch: Channel, mask: np.ndarray) -> tuple[int, int] | None:
    idx = np.flatnonzero(mask)
    return (int(ch.frames[idx[0]]), int(ch.frames[idx[-1]])) if idx.size else None


def _no_region_labels(ep: Episode) -> list[Label]:
    """No safe region until the end and the robot held back: frames where the logged
    region interval is NaN (the simulator's own region from the true shape and hands)."""
    iv = ep.channels[schema.SAFE_REGION_INTERVAL.path]
    span = _frames_where(iv, np.isnan(np.asarray(iv.values, np.float64)[:, 0]))
    last = max(int(ch.frames.max()) for ch in ep.channels.values() if len(ch.frames))
    out = [Label("not_executed", 0, last)]
    if span is not None:
        out.insert(0, Label("no_safe_region", span[0], span[1]))
    return out


def _drop_labels(ep: Episode) -> list[Label]:
    """A grip too weak: from the release of the person's hold, the container falls away from
    the gripper (its simulated z more than 2 cm below where it was held)."""
    pose = ep.channels[schema.SIM_CONTAINER_POSE.path]
    t_release = next(int(t) for t, ev in zip(ep.channels[schema.EVENTS.path].times_ns,
                                             ep.channels[schema.EVENTS.path].values, strict=True)
                     if ev.name == "release_constraint")
    z = np.asarray(pose.values, np.float64)[:, 2]
    times = np.asarray(pose.times_ns)
    z0 = float(z[np.searchsorted(times, t_release)])
    fallen = (times >= t_release) & (z < z0 - 0.02)
    span = _frames_where(pose, fallen)
    start = int(pose.frames[np.searchsorted(times, t_release)])
    return [Label("drop", start, span[1] if span else start)]


SIMULATED: dict[str, tuple[str, tuple[str, ...], Callable[[Episode], list[Label]] | None]] = {
    # name: (recording, simulate args, labeller; None = a clean run)
    "sim_covering": ("scripted:covering", ("--estimates", "scripted"), _no_region_labels),
    "sim_small_effort": ("scripted:small_effort", ("--estimates", "scripted"), _drop_labels),
}
def _simulator_events(*kinds: str) -> Callable[[Episode], list[Label]]:
    """Labels from the simulator's own physical measurements logged as events (a slip: the
    container moved > 1 cm in the gripper)."""
    def labels(ep: Episode) -> list[Label]:
        ev = ep.channels[schema.EVENTS.path]
        return [Label(e.name, int(f), int(f)) for f, e in zip(ev.frames, ev.values, strict=True)
                if e.name in kinds]
    return labels


def _disjoint_labels(ep: Episode) -> list[Label]:
    """The two-disjoint-regions sample: the hand in the middle of the flute leaves a part
    above and one below, and the chosen part changes once (frame 137, seen in the viewer:
    the target jumps from below the hand to above it); a 1 cm slip at delivery."""
    return [Label("target_switching", 136, 138), *_simulator_events("slip")(ep)]


GOLDEN_LABELS: dict[str, Callable[[Episode], list[Label]] | None] = {
    "demo": None, "clear_region": None, "disjoint_regions": _disjoint_labels,
    "jug_crossing": None, "scripted_low": None, "no_region": _no_region_labels,
}


def simulated_runs(out: Path) -> list[CorpusRun]:
    """The golden logs (copied) and the scripted failures simulated for real (cached in
    ``out``: simulated again only when missing)."""
    runs = []
    for name, labeller in GOLDEN_LABELS.items():
        ep = read_episode(GOLDEN / f"{name}.mcap")
        runs.append(CorpusRun(f"golden_{name}", GOLDEN / f"{name}.mcap", "simulated",
                              tuple(labeller(ep) if labeller else ())))
    exe = Path(sys.executable).with_name("handover")
    for name, (recording, args, labeller) in SIMULATED.items():
        run_dir = out / name
        log = run_dir / "run.mcap"
        if not log.exists():
            cmd = [str(exe), "simulate", recording, *args, "--out", str(run_dir)]
            done = subprocess.run(cmd, capture_output=True, text=True, check=False)
            if done.returncode != 0:
                raise RuntimeError(f"{' '.join(cmd)}: {done.stderr[-1500:]}")
        ep = read_episode(log)
        runs.append(CorpusRun(name, log, "simulated", tuple(labeller(ep) if labeller else ())))
    return runs


# --- injected: edits of real (golden) logs at known frames ---------------------------------
def _with(ep: Episode, path: str, values: object, frames: np.ndarray | None = None,
          times: np.ndarray | None = None, entity: schema.Entity | None = None) -> Episode:
    old = ep.channels.get(path)
    ch = Channel(entity or old.entity,  # type: ignore[union-attr]
                 np.asarray(frames if frames is not None else old.frames),  # type: ignore[union-attr]
                 np.asarray(times if times is not None else old.times_ns),  # type: ignore[union-attr]
                 values)
    return dataclasses.replace(ep, channels={**ep.channels, path: ch})


def _event_time(ep: Episode, name: str) -> int:
    ev = ep.channels[schema.EVENTS.path]
    return next(int(t) for t, e in zip(ev.times_ns, ev.values, strict=True) if e.name == name)


def _phase_time(ep: Episode, phase: str) -> int:
    ph = ep.channels[schema.PHASE.path]
    return next(int(t) for t, v in zip(ph.times_ns, ph.values, strict=True) if v == phase)


def _frame_at(ep: Episode, t_ns: int) -> int:
    ch = ep.channels[schema.CONTACT_FORCES.path]
    i = min(int(np.searchsorted(ch.times_ns, t_ns)), len(ch.frames) - 1)
    return int(ch.frames[i])


def _set_forces(ep: Episode, column: int, lo_ns: int, hi_ns: int, value: float) -> Episode:
    ch = ep.channels[schema.CONTACT_FORCES.path]
    v = np.array(ch.values, dtype=np.float64)
    t = np.asarray(ch.times_ns)
    v[(t >= lo_ns) & (t < hi_ns), column] = value
    return _with(ep, ch.path, v)


def _set_link_forces(ep: Episode, link: str, column: int, lo_ns: int, hi_ns: int,
                     value: float) -> Episode:
    ch = ep.channels.get(schema.ROBOT_LINK_CONTACT_FORCES.path)
    if ch is None:
        return ep
    names = list(schema.ROBOT_LINK_NAMES)
    v = [np.array(r, dtype=np.float64) for r in ch.values]
    for r, t in zip(v, ch.times_ns, strict=True):
        if lo_ns <= t < hi_ns:
            r[column * len(names) + names.index(link)] = value
    return _with(ep, ch.path, np.stack(v))


def inject(ep: Episode, fault: str) -> tuple[Episode, list[Label]]:
    """One fault edited into a real, delivered run; returns the edited episode and labels."""
    s = schema.NS_PER_S
    t_hold = _event_time(ep, "release_constraint")
    t_deliver = _phase_time(ep, "deliver")
    t_release = _phase_time(ep, "release")
    if fault == "slip":  # the grip lost for 0.3 s in the middle of the delivery
        lo = (t_deliver + t_release) // 2
        ep = _set_forces(ep, 0, lo, lo + int(0.3 * s), 0.0)
        return ep, [Label("slip", _frame_at(ep, lo), _frame_at(ep, lo + int(0.3 * s)))]
    if fault == "drop":  # the grip lost from the delivery on
        ep = _set_forces(ep, 0, t_deliver, t_release + s, 0.0)
        ep = _with(ep, schema.OUTCOME.path, ["dropped"] * len(ep.channels[schema.OUTCOME.path]))
        return ep, [Label("drop", _frame_at(ep, t_deliver), _frame_at(ep, t_release) + 60)]
    dl = ep.channels[schema.DELIVERY.path]
    f_end = int(dl.frames[-1])
    if fault in ("tip_over", "miss"):
        v = np.array(dl.values, dtype=np.float64)
        v[-1] = [0.05, 1.3] if fault == "tip_over" else [0.72, 0.04]
        ep = _with(ep, dl.path, v)
        out = "tipped_over" if fault == "tip_over" else "missed"
        ep = _with(ep, schema.OUTCOME.path, [out] * len(ep.channels[schema.OUTCOME.path]))
        kind = "tip_over" if fault == "tip_over" else "missed_delivery"
        return ep, [Label(kind, f_end, f_end)]
    if fault == "mismatch":  # the simulated container 0.35 m off the hand before the grasp
        pose = ep.channels[schema.SIM_CONTAINER_POSE.path]
        v = np.array(pose.values, dtype=np.float64)
        t = np.asarray(pose.times_ns)
        sel = t < t_hold
        v[sel, 0] += 0.35
        ep = _with(ep, pose.path, v)
        span = _frames_where(pose, sel)
        assert span is not None
        return ep, [Label("perception_sim_mismatch", max(0, span[1] - 60), span[1])]
    if fault == "table_press":  # a finger pressing 300 N on the delivery table for 0.5 s
        lo = t_release - int(0.6 * s)
        ep = _set_forces(ep, 3, lo, lo + s // 2, 300.0)
        ep = _set_link_forces(ep, "finger_left", 0, lo, lo + s // 2, 300.0)
        return ep, [Label("robot_collision", _frame_at(ep, lo), _frame_at(ep, lo + s // 2))]
    if fault == "hand_hit":  # the gripper hitting the person's hand just before the grasp
        lo = t_hold - int(0.8 * s)
        ep = _set_forces(ep, 1, lo, lo + int(0.2 * s), 25.0)
        ep = _set_link_forces(ep, "gripper", 1, lo, lo + int(0.2 * s), 25.0)
        return ep, [Label("robot_collision", _frame_at(ep, lo), _frame_at(ep, lo + int(0.2 * s)))]
    if fault in ("region_switch", "region_switch_contact"):
        iv = ep.channels[schema.SAFE_REGION_INTERVAL.path]
        v = np.array(iv.values, dtype=np.float64)
        ok = np.flatnonzero(~np.isnan(v[:, 0]))
        a = int(ok[len(ok) // 2])
        b = min(a + 5, len(v) - 1)
        v[max(0, a - 5):b + 6, 2] = 2.0  # two disjoint parts around the switch
        hi = float(np.nanmax(v[:, 1]))
        v[a:b + 1, :2] = [hi + 0.01, hi + 0.03]  # the chosen part: the other, above
        ep = _with(ep, iv.path, v)
        labels = [Label("target_switching", int(iv.frames[a]), int(iv.frames[b]) + 1)]
        if fault == "region_switch_contact":
            t = int(ep.channels[schema.CONTACT_FORCES.path].times_ns[
                np.searchsorted(ep.channels[schema.CONTACT_FORCES.path].frames, iv.frames[b])])
            ep = _set_forces(ep, 2, t, t + int(0.1 * s), 6.0)
            ep = _set_link_forces(ep, "finger_right", 1, t, t + int(0.1 * s), 6.0)
            labels.append(Label("robot_collision", _frame_at(ep, t),
                                _frame_at(ep, t + int(0.1 * s))))
        return ep, labels
    raise ValueError(f"unknown fault {fault!r}")


INJECTED: dict[str, tuple[str, ...]] = {
    "demo": ("slip", "drop", "tip_over", "miss", "mismatch", "table_press", "hand_hit",
             "region_switch"),
    "clear_region": ("tip_over", "table_press", "region_switch_contact", "mismatch"),
    "disjoint_regions": ("miss", "drop", "region_switch", "hand_hit"),
    "jug_crossing": ("slip", "mismatch", "region_switch_contact"),
    "scripted_low": ("tip_over", "table_press", "slip"),
}


def injected_runs(out: Path) -> list[CorpusRun]:
    """Faults edited into the delivered golden logs, written as MCAP into ``out``."""
    runs = []
    for golden, faults in INJECTED.items():
        ep = read_episode(GOLDEN / f"{golden}.mcap")
        labeller = GOLDEN_LABELS[golden]
        base = labeller(ep) if labeller else []  # what the real run holds already
        for fault in faults:
            edited, labels = inject(ep, fault)
            # a drop ends the delivery: a slip on the way out is part of it
            base_kept = [lb for lb in base if not (fault == "drop" and lb.kind == "slip")]
            name = f"{golden}+{fault}"
            (path,) = write_light_copy(edited, out, name)
            runs.append(CorpusRun(name, path, "injected", tuple(base_kept + labels)))
    return runs


def build_corpus(out: Path) -> list[CorpusRun]:
    """Write (or reuse the simulated runs of) the whole corpus into ``out`` and its
    ``labels.json``; returns the runs."""
    out.mkdir(parents=True, exist_ok=True)
    runs = synthetic_runs(out / "synthetic") + simulated_runs(out / "simulated")
    runs += injected_runs(out / "injected")
    doc = [{"name": r.name, "path": str(r.path), "source": r.source,
            "labels": [dataclasses.asdict(lb) for lb in r.labels]} for r in runs]
    (out / "labels.json").write_text(json.dumps(doc, indent=1) + "\n")
    return runs
