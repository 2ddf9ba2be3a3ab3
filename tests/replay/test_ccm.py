"""The official CCM annotation file read into our annotation rows (real file from ../shared)."""

from __future__ import annotations

import math

import pytest

from replay.ccm import (
    ccm_container_id,
    container_number,
    old_layout_row,
    parse_official_annotations,
    read_official_annotations,
)
from replay.containers import CONTAINERS
from replay.errors import InputError
from tests.ccm_fixture import ANNOTATION, require_corsmal


def test_real_annotation_file_reads_into_our_rows() -> None:
    require_corsmal()
    rows = read_official_annotations(ANNOTATION)
    assert len(rows) == 684
    assert {r["container_id"] for r in rows.values()} == {
        "C1", "C2", "C3", "C4", "C5", "C6", "CCM7", "CCM8", "CCM9"}
    for r in rows.values():
        spec = CONTAINERS.get(r["container_id"])
        if spec is not None:  # CCM 1-6 are the paper's C1-C6: same dimensions and masses
            assert (r["width_top_m"], r["width_bottom_m"], r["height_m"]) == (
                spec.width_top_m, spec.width_bottom_m, spec.height_m)
            assert (r["capacity_ml"], r["container_mass_kg"]) == (spec.capacity_ml, spec.mass_kg)
            assert math.isnan(r["depth_m"])
        else:  # the food boxes have a depth
            assert r["depth_m"] > 0
        # object mass = container + filling (the file rounds each to the gram)
        assert r["mass_kg"] == pytest.approx(r["container_mass_kg"] + r["filling_mass_kg"],
                                             abs=1.5e-3)
        # filling masses are weighed, not λ·V·ρ: only empty means none
        assert (r["filling_mass_kg"] == 0) == (r["filling_type"] == "none")
        assert r["scenario"] in (1, 2, 3) and r["sequence"].startswith(f"s{r['scenario'] - 1}_")
        # the public training file annotates no handover start: None, not -1
        assert r["handover_start_frame"] is None and r["handover_hand"] is None
    # (container, sS_fiF_fuU_bB_lL) names each recording once: old-layout folders match
    assert len({(r["container_id"], r["sequence"]) for r in rows.values()}) == 684
    one = old_layout_row(rows, "C1", "s0_fi3_fu2_b0_l0")
    assert one is not None and one["recording_id"] == "C1/s0_fi3_fu2_b0_l0"
    assert one["filling_type"] == "water" and one["filling_level"] == 0.9
    assert old_layout_row(rows, "1", "s0_fi3_fu2_b0_l0")["ccm_recording_id"] == \
        one["ccm_recording_id"]


def test_container_ids() -> None:
    assert [ccm_container_id(n) for n in (1, 6, 7, 15)] == ["C1", "C6", "CCM7", "CCM15"]
    assert [container_number(c) for c in ("C3", "CCM8", "3", "jug")] == [3, 8, 3, None]


def test_malformed_annotation_files_say_where() -> None:
    with pytest.raises(InputError, match="x.csv: not a CCM annotation file .*missing columns"):
        parse_official_annotations("id,container id\n1,2\n", "x.csv")
    head = ("id,container id,scenario,background,illumination,width at the top,"
            "width at the bottom,height,depth,container capacity,container mass,filling type,"
            "filling level,filling density,filling mass,object mass,handover starting frame,"
            "handover start timestamp,handover hand\n")
    good = "1,2,2,1,0,69.0,42.0,72.0,-1.0,185.0,2.0,2,1,0.82,76.0,78.0,-1,-1,-1\n"
    with pytest.raises(InputError, match="x.csv:3: could not convert"):
        parse_official_annotations(head + good + good.replace("69.0", "wide"), "x.csv")
    with pytest.raises(InputError, match="x.csv:3: recording id 1 appears twice"):
        parse_official_annotations(head + good + good, "x.csv")
    with pytest.raises(InputError, match="x.csv:2: filling type 7"):
        parse_official_annotations(head + good.replace(",2,1,0.82", ",7,1,0.82"), "x.csv")
    annotated = parse_official_annotations(head + good.replace("-1,-1,-1", "57,1.9,R"), "x.csv")
    assert annotated["train/000001"]["handover_start_frame"] == 57
    assert annotated["train/000001"]["handover_hand"] == "right"
