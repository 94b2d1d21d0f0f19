"""scripts/pad_visibility.py: what a user sizes cruise and blind heights from (docs/vision.md,
"How high and how low each pad is seen").  Rendered frames + the real PadTracker; a few seconds."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))

import pad_visibility as pv  # noqa: E402

CENTRED, OFFSET = pv.CONDITIONS


def probe(pad: str, cond: pv.Condition = CENTRED, camera: str = "thesis65") -> pv.Probe:
    return pv.Probe(camera, pad, cond, seed=5)


def test_default_pad_small_tag_seen_half_a_metre_above_the_deck():
    # the 0.10 m tag at the landing point is what keeps the pad in view in the last metre
    s = probe("default").sample(0.5, tracking=True)
    assert s.detected and 1 in s.tags


def test_single_20cm_tag_not_acquired_from_10m_but_from_2m():
    p = probe("single020")
    assert not p.sample(10.0, tracking=False).detected
    assert p.sample(2.0, tracking=False).detected


def test_single_20cm_tag_out_of_view_with_the_camera_a_decimetre_above_it():
    # CG 0.2 m above the deck: the camera (9 cm below the CG, 6 cm ahead) sees +-7 cm of deck
    assert not probe("single020").sample(0.2, tracking=True).detected


def test_highest_lies_between_what_is_seen_and_what_is_not():
    # search limit of the thesis's camera for the 20 cm tag; a cruise height of 3.0 m above home
    # (2.7 m above the thesis world's 0.3 m deck, config/lander_single020.yaml) must be well below it
    s, capped = pv.highest(probe("single020"), grid=(2.0, 4.0, 8.0))
    assert not capped and s is not None
    assert 4.0 <= s.h_m < 6.0 and s.tags == (0,)
    assert 2.7 <= 0.8 * s.h_m


def test_offset_and_tilt_lose_the_pad_higher_than_centred():
    lo_c, _ = pv.lowest(probe("single020"), grid=(0.2, 0.4, 0.8, 1.6))
    lo_o, _ = pv.lowest(probe("single020", OFFSET), grid=(0.2, 0.4, 0.8, 1.6))
    assert lo_c is not None and lo_o is not None
    assert 0.2 < lo_c.h_m <= 0.4 < 0.8 < lo_o.h_m <= 1.6


def test_script_prints_one_table_and_a_json_line(capsys):
    assert pv.main(["--cameras", "thesis65", "--pads", "single030", "--json"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert any(line.startswith("| thesis65 | single030 |") for line in out)
    data = json.loads(out[-1])
    rows = {r["condition"]: r for r in data["rows"]}
    assert set(rows) == {"centred", "offset"}
    c = rows["centred"]
    assert c["lowest_cg_m"] < 1.0 < 4.5 < c["highest_cg_m"]
    assert c["highest_camera_m"] == pytest.approx(c["highest_cg_m"] - 0.09, abs=1e-6)


def test_need_more_than_frames_is_refused():
    with pytest.raises(ValueError, match="need"):
        pv.Probe("thesis65", "single020", CENTRED, seed=1, frames=2, need=3)
