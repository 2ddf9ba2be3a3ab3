"""The gripper's effort model F = a·ε + b and its units.

The controller issues an effort ε (the Robotiq-style command, [0.01, 1.25]);
each finger's motor force limit is ``FORCE_PER_EFFORT_N · ε`` newtons, so the
normal force on a grasped object (both pads summed) is ≈ 2·12.5·ε — our
gripper's gain is chosen so that the fitted line lands near the paper's
(a = 25.35, b = 0.045 N). The fitted model lives in
``sim/data/gripper_effort.json`` (written by ``handover calibrate-gripper``)
and is what the controller uses by default.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

FORCE_PER_EFFORT_N = 12.5
EFFORT_RANGE: tuple[float, float] = (0.01, 1.25)
PAPER_A, PAPER_B = 25.35, 0.045
DEFAULT_MODEL_PATH = Path(__file__).resolve().parent / "data" / "gripper_effort.json"


@dataclasses.dataclass(frozen=True)
class EffortModel:
    """F = a·ε + b (F in N, ε dimensionless effort), with the fit's R² when fitted."""

    a: float = PAPER_A
    b: float = PAPER_B
    r2: float = float("nan")
    source: str = "paper"

    def effort_for(self, force_n: float) -> float:
        """Effort ε for a desired normal force (inverse model), clipped to EFFORT_RANGE."""
        from replay.scoring import effort_from_force

        eps = float(effort_from_force(force_n, self.a, self.b))
        return min(max(eps, EFFORT_RANGE[0]), EFFORT_RANGE[1])


def load_effort_model(path: Path | None = None) -> EffortModel:
    """The fitted model from ``path`` (default ``sim/data/gripper_effort.json``); the paper's
    coefficients when the default file does not exist yet."""
    target = Path(path) if path is not None else DEFAULT_MODEL_PATH
    if not target.exists():
        if path is not None:
            from replay.errors import InputError

            raise InputError(f"{target}: effort model not found; run handover calibrate-gripper")
        return EffortModel()
    from replay.errors import InputError

    what = ('give a JSON object {"a": ..., "b": ..., "r2": ...} as handover calibrate-gripper '
            "writes it")
    try:
        data = json.loads(target.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{target}: cannot read the effort model "
                         f"({getattr(exc, 'strerror', None) or exc}); {what}") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{target}: not JSON (line {exc.lineno}, column {exc.colno}: "
                         f"{exc.msg}); {what}") from None
    try:
        a, b, r2 = (float(data[k]) for k in ("a", "b", "r2"))
    except (KeyError, TypeError, ValueError):
        raise InputError(f"{target}: not an effort model (need numbers a, b, r2); {what}") from None
    if not (math.isfinite(a) and a > 0 and math.isfinite(b)):
        raise InputError(f"{target}: effort model a={a}, b={b}: the slope a (N per unit effort) "
                         f"must be finite and > 0, the offset b (N) finite; {what}")
    return EffortModel(a, b, r2, str(target.name))
