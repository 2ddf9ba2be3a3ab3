"""``handover report`` and the results table, from a small batch's logs alone.

The batch (oracle estimates, three sample recordings, SG and No-SG) is simulated once
per session by :func:`small_batch`; everything after that reads only its logs. The page
is opened in a real headless Chromium (Debian package, installed by ``make test`` via
.ci/system-deps.sh): no console error, every image decoded.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from replay.cli import main
from replay.episode_scores import ScoreParameters
from replay.report.build import build_report, parse_sweep
from replay.report.challenge import challenge_scores, type1, type2, type3, weighted_f1
from replay.results_table import COLUMNS, build_rows

REPO = Path(__file__).resolve().parents[2]
HANDOVER = [sys.executable, "-c", "import sys; from replay.cli import main; sys.exit(main())"]


@pytest.fixture(scope="session")
def small_batch(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished batch (oracle, C4 demo, C6 disjoint regions, C3 no region, both configs)."""
    from tests.pipeline.conftest import make_dataset

    base = tmp_path_factory.mktemp("small_batch")
    ds = make_dataset(base / "ds", ("demo", "disjoint_regions", "no_region"))
    out = base / "res"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    subprocess.run([*HANDOVER, "batch", str(ds), "--out", str(out),
                    "--estimator", "oracle", "--workers", "2", "--no-progress"],
                   check=True, env=env, cwd=REPO, capture_output=True, timeout=900)  # fmt: skip
    return out


def test_challenge_formulas() -> None:
    assert type1([100.0, math.nan], [100.0, 50.0]) == pytest.approx(0.5)  # NaN = not estimated
    assert type1([150.0], [100.0]) == pytest.approx(math.exp(-0.5))
    assert type2([0.0, 250.0, 80.0], [0.0, 100.0, 100.0]) == pytest.approx((1 + 0 + 0.8) / 3)
    assert type3([0.0, 2.0, 110.0], [0.0, 0.0, 100.0]) == pytest.approx(
        (1 + math.exp(-2) + math.exp(-0.1)) / 3)
    # support-weighted F1: class a (2 true) F1 = 2/3, class b (1 true) F1 = 2/3
    assert weighted_f1(["a", "a", "b"], ["a", "b", "b"]) == pytest.approx(2 / 3)
    exact = [{"est_filling": "rice50", "true_filling": "rice50", "est_capacity_ml": 100.0,
              "true_capacity_ml": 100.0, "est_width_top_m": 0.08, "true_width_top_m": 0.08,
              "est_width_bottom_m": 0.05, "true_width_bottom_m": 0.05, "est_height_m": 0.1,
              "true_height_m": 0.1, "est_container_mass_kg": 0.01,
              "true_container_mass_kg": 0.01, "est_filling_mass_kg": 0.0425,
              "true_filling_mass_kg": 0.0425, "psi_f": 1.0, "delta": 1.0}]
    assert challenge_scores(exact)["score"] == pytest.approx(1.0)


def test_results_table_rescored_with_other_parameters(small_batch: Path) -> None:
    rows = build_rows(small_batch)
    assert len(rows) == 6
    assert all(r["live_scores_match"] for r in rows if r["outcome"] != "failed")
    held = [r for r in rows if r["outcome"] == "not_executed"]
    assert held and all(r["psi_f"] is None and r["finding_not_executed"] is not None
                        for r in held)  # fmt: skip
    strict = build_rows(small_batch, ScoreParameters(eta_m=0.01))
    for a, b in zip(rows, strict, strict=True):
        assert a["run"] == b["run"]
        if a["outcome"] == "delivered":
            assert b["delta"] < a["delta"]


def test_report_files_and_sweep(small_batch: Path, tmp_path: Path) -> None:
    out = tmp_path / "report"
    code = main(["report", str(small_batch), "--out", str(out), "--sweep", "c=0.9:0.999:4",
                 "--no-progress"])
    assert code == 0
    for name in ("report.html", "results.csv", "results.parquet", "heatmap_oracle_SG.png",
                 "heatmap_oracle_No-SG.png", "scatter_sg_nosg_oracle.png", "counts.png",
                 "counts.csv", "challenge.csv", "estimator_table.csv", "sweep_c.png",
                 "sweep_c.csv", "paper_comparison.csv", "heatmaps.csv"):
        assert (out / name).stat().st_size > 0, name
    sweep = list(csv.DictReader((out / "sweep_c.csv").open()))
    assert sorted({float(r["value"]) for r in sweep}) == [0.9, 0.933, 0.966, 0.999]
    counts = {r["series"]: r for r in csv.DictReader((out / "counts.csv").open())}
    assert int(counts["oracle SG"]["runs"]) == 3
    table = list(csv.DictReader((out / "estimator_table.csv").open()))
    assert any(r["psi_f"] == "NE" for r in table)  # the no-region recording is held back
    challenge = next(csv.DictReader((out / "challenge.csv").open()))
    assert float(challenge["s3"]) == pytest.approx(1.0)  # oracle capacity is exact
    page = (out / "report.html").read_text()
    assert "The paper's findings" in page and "12/112" in page and "35/112" in page


def test_report_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "nothing").mkdir()
    assert main(["report", str(tmp_path / "nothing"), "--out", str(tmp_path / "r")]) == 2
    assert "not a batch results folder" in capsys.readouterr().err
    with pytest.raises(Exception, match="NAME=START:STOP:N"):
        parse_sweep("q=1:2:3")


def test_report_from_another_version(small_batch: Path, tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    old = tmp_path / "old"
    shutil.copytree(small_batch, old, symlinks=True)
    doc = json.loads((old / "batch.json").read_text())
    (old / "batch.json").write_text(json.dumps({**doc, "schema_version": "0.1"}))
    assert main(["report", str(old), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "another version" in err


def _columns(rows: list[dict[str, object]]) -> list[dict[str, object]]:
    return [{c: r[c] for c in COLUMNS} for r in rows]


def test_findings_cache_follows_the_logs(small_batch: Path, tmp_path: Path,
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """Cold (2 processes) = warm = uncached rows; a cached entry is used only while the
    run's logs, the code and the thresholds are those it was made from; scores are always
    re-computed from the logs (other parameters with a warm cache = without)."""
    from replay import results_table as rt

    res = tmp_path / "res"
    shutil.copytree(small_batch, res, symlinks=True, ignore=shutil.ignore_patterns(".cache"))
    fresh = build_rows(res, use_cache=False)
    assert not (res / rt.CACHE_DIR).exists()
    cold = build_rows(res, jobs=2)
    ok = [r["run"] for r in cold if r["outcome"] != "failed"]
    assert ok and all(rt.cache_path(res, k).is_file() for k in ok)
    assert not list((res / rt.CACHE_DIR / ".partial").glob("*"))  # no temp file left
    assert _columns(cold) == _columns(fresh) == _columns(build_rows(res, jobs=1))
    strict = ScoreParameters(eta_m=0.01)
    assert _columns(build_rows(res, strict)) == _columns(build_rows(res, strict, use_cache=False))
    # a planted entry with a valid key is what a warm build reads...
    a, b = ok[0], next(k for k in ok if k.split("/")[2] == ok[0].split("/")[2] and k != ok[0])
    entry = json.loads(rt.cache_path(res, a).read_text())
    rt.cache_path(res, a).write_text(json.dumps({**entry, "findings": [["drop", 7]]}))
    assert next(r for r in build_rows(res) if r["run"] == a)["findings"] == "drop@7"
    # ...until the code (or the thresholds) change...
    monkeypatch.setattr(rt, "code_digest", lambda: "another version")
    assert next(r for r in build_rows(res) if r["run"] == a)["findings"] != "drop@7"
    monkeypatch.undo()
    rt.cache_path(res, a).write_text(json.dumps({**entry, "findings": [["drop", 7]]}))
    # ...or the log changes: another run's log in its place is diagnosed and scored anew
    shutil.copyfile(res / b / "run.mcap", res / a / "run.mcap")
    row = next(r for r in build_rows(res) if r["run"] == a)
    want = next(r for r in build_rows(res, use_cache=False) if r["run"] == a)
    assert row["findings"] != "drop@7" and _columns([row]) == _columns([want])
    assert row["findings"] == next(r for r in fresh if r["run"] == b)["findings"]


CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run")
CHECK = """<script>
window.__errors = [];
window.addEventListener('error', e => window.__errors.push(String(e.message || e.type)), true);
const origError = console.error;
console.error = (...a) => { window.__errors.push(a.join(' ')); origError(...a); };
window.addEventListener('load', () => {
  const imgs = Array.from(document.images);
  const out = document.createElement('pre');
  out.id = 'check';
  out.textContent = JSON.stringify({n: imgs.length,
    decoded: imgs.filter(i => i.complete && i.naturalWidth > 0).length,
    widths: imgs.map(i => i.naturalWidth), errors: window.__errors});
  document.body.appendChild(out);
});
</script>"""


def _chromium(argv: list[str], stem: Path, timeout_s: float = 120.0
              ) -> tuple[int, str, str] | None:  # fmt: skip
    """Run a headless chromium: (exit status, stdout, stderr), or None when it did not end
    within ``timeout_s``. Its output goes to files, not pipes (a pipe held open by one of
    its leftover processes would block the test forever), in a process group of its own,
    stopped whole on a timeout: each process is first put back on the normal scheduler (on
    this VM a zygote once spun at real-time priority in the kernel, where SIGKILL did not
    reach it), then killed."""
    import signal

    out, err = stem.with_suffix(".out"), stem.with_suffix(".err")
    with out.open("w") as fo, err.open("w") as fe:
        proc = subprocess.Popen(argv, stdout=fo, stderr=fe, start_new_session=True)
        try:
            code = proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            for stat in Path("/proc").glob("[0-9]*/stat"):
                try:
                    pid = int(stat.parent.name)
                    pgrp = int(stat.read_text().rsplit(")", 1)[1].split()[2])
                    if pgrp == proc.pid:
                        os.sched_setscheduler(pid, os.SCHED_OTHER, os.sched_param(0))
                except (OSError, ValueError, IndexError):
                    continue
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            return None
    return code, out.read_text(), err.read_text()


def test_report_page_in_headless_chromium(small_batch: Path, tmp_path: Path) -> None:
    """The page loads without console errors and every figure is decoded (naturalWidth>0)."""
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("no chromium (make test installs it with .ci/system-deps.sh)")
    out = tmp_path / "report"
    page = build_report(small_batch, out)
    probe = out / "probe.html"  # the page with a checking script put first into <head>
    probe.write_text(page.read_text().replace("<head>", "<head>" + CHECK, 1))
    for attempt in range(2):  # a browser that hangs once on a loaded machine gets a second go
        done = _chromium([chromium, *CHROMIUM_FLAGS,
                          f"--user-data-dir={tmp_path / f'profile{attempt}'}",
                          "--enable-logging=stderr", "--v=0", "--virtual-time-budget=10000",
                          "--dump-dom", probe.as_uri()], tmp_path / f"chromium{attempt}")
        if done is not None:
            break
    else:
        pytest.fail("headless chromium hung twice (120 s each) on the report page")
    code, dom, stderr = done
    assert code == 0, stderr[-2000:]
    start = dom.index('<pre id="check">') + len('<pre id="check">')
    check = json.loads(dom[start:dom.index("</pre>", start)].replace("&quot;", '"'))
    assert check["n"] >= 4 and check["decoded"] == check["n"], check
    assert min(check["widths"]) > 100
    assert check["errors"] == []
    console_errors = [ln for ln in stderr.splitlines()
                      if "CONSOLE" in ln and ("ERROR" in ln or "Uncaught" in ln)]  # fmt: skip
    assert console_errors == []


def test_why_delivery_short_names_slips_and_light_masses() -> None:
    """The report's reason for delivered runs below Δ = 0.8 comes from their rows."""
    from replay.report.build import _why_delivery_short

    why = _why_delivery_short([
        {"findings": "hand_missing@14; slip@267", "delta_m": -0.96},
        {"findings": "", "delta_m": -0.10},
    ])  # fmt: skip
    assert why.startswith("2 delivered run(s) below 0.8")
    assert "1 of them slipped" in why and "1 had the mass underestimated" in why
    assert "released off target" in _why_delivery_short([{"findings": "", "delta_m": 0.0}])
