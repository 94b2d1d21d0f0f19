"""companion/status_wire.py: the status set both the daemon and scripts/gcs use (issue 14, 6 and 8)."""

from __future__ import annotations

from pathlib import Path

from companion import status_wire as sw
from companion.mavlink_codec import MavCodec
from estimation.measurements import Phase

REPO = Path(__file__).resolve().parents[1]


def _through_the_wire(msgs, view, t=0.0):
    tx, rx = MavCodec(1, 191), MavCodec(255, 190)
    for m in msgs:
        for got in rx.decode_datagram(tx.encode(m)):
            view.on_message(got, t)


def test_phases_are_the_cores_phases_in_order():
    assert sw.PHASES == tuple(p.value for p in Phase)


def test_round_trip_gives_a_readable_line_with_units():
    status = {"phase_time_s": 12.34, "height_m": 2.4149, "horiz_err_m": 0.181, "rel_accepted": 312.0,
              "rel_rejected": 4.0, "pad_seen_age_s": 0.05, "t_s": 1012.0, "dist_to_target_m": 1234.5678,
              "wind_x_mps": 0.0, "wind_y_mps": 2.0}
    view = sw.StatusView()
    _through_the_wire(sw.encode(status, "DESCENT", 1000, 0), view)
    line = view.line()
    assert line.startswith("DESCENT 12.3 s | height 2.41 m above pad (vision) | error 0.18 m | 1234.6 m to target GPS")
    assert "e+" not in line and "fixes 312 accepted / 4 rejected" in line


def test_a_figure_left_out_of_the_newest_batch_does_not_linger():
    view = sw.StatusView()
    _through_the_wire(sw.encode({"height_m": 3.0, "horiz_err_m": 0.2}, "TRACKING", 1000, 0), view)
    assert "error 0.20 m" in view.line()
    # the pad is lost: the core has no vision error any more, only the GPS height
    _through_the_wire(sw.encode({"height_above_target_m": 3.4}, "ACQUISITION", 1200, 0), view)
    line = view.line()
    assert line.startswith("ACQUISITION") and "error" not in line and "height 3.40 m above pad (GPS)" in line


def test_nan_and_missing_figures_are_not_sent():
    vals = sw.wire_values({"height_m": float("nan"), "dist_to_target_m": None, "rel_accepted": 3}, "RENDEZVOUS")
    assert vals == {"PL_PHASE": 1.0, "PL_FIX_OK": 3.0}


def test_the_reason_comes_from_the_periodic_status_text():
    view = sw.StatusView()
    assert view.on_text(sw.status_text("IDLE", "not armed"))
    assert not view.on_text("precland: TRACKING - pad acquired")  # phase-change texts are printed as they are
    _through_the_wire(sw.encode({}, "IDLE", 5, 0), view)
    assert view.line() == "IDLE | reason: not armed"


def test_docs_gcs_md_lists_the_wire_table():
    assert sw.wire_table_markdown() in (REPO / "docs" / "gcs.md").read_text()


def test_a_lost_datagram_is_bridged_within_the_phase_only():
    view = sw.StatusView()
    _through_the_wire(sw.encode({"height_m": 3.0, "horiz_err_m": 0.2, "phase_time_s": 1.0}, "DESCENT", 1000, 0), view)
    batch = sw.encode({"height_m": 2.9, "horiz_err_m": 0.25, "phase_time_s": 1.2}, "DESCENT", 1200, 0)
    _through_the_wire([m for m in batch if m.name != "PL_HGT"], view)  # PL_HGT lost on the way
    line = view.line()
    assert "DESCENT 1.2 s" in line and "height 3.00 m" in line and "error 0.25 m" in line
    batch = sw.encode({"height_m": 2.8, "phase_time_s": 0.1}, "FINAL", 1400, 0)
    _through_the_wire([m for m in batch if m.name != "PL_HGT"], view)
    assert "height" not in view.line() and "error" not in view.line()  # not across a phase change
