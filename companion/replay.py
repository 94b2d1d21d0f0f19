"""Re-run the landing core offline on a flight record and check it reproduces its setpoints.

A record (:mod:`companion.flight_record`) holds, in call order, every input
the daemon handed the core (``sample`` and ``detection`` lines, each with the
companion-clock times it carried), every ``start`` / ``abort`` and every
``step(t)`` with the Setpoint it answered.  :func:`replay` builds a fresh
``Lander`` from the header's config and autopilot flavour, feeds it the same
calls in the same order, and compares each answer with the recorded one.  The
core is deterministic and never reads a clock, so the difference is zero up to
float rounding; anything larger means the core is not what flew (other code or
config) or something reached it around the recorder.

It also checks the wire: each SET_ATTITUDE_TARGET the companion sent (in the
tlog) against the replayed setpoint of the step that produced it (the last
``setpoint`` line recorded before the frame went out): roll and pitch of the
sent quaternion (float32 on the wire) and its thrust.

The thrust field's meaning is taken from ``event`` lines named
``thrust_mode`` (``mode`` "thrust" | "climb_rate", ArduPilot's reading may
change when GUID_OPTIONS is verified), else ``meta.thrust_mode``, else the
flavour (PX4: thrust).  The companion's component id comes from
``meta.compid`` or ``meta.companion.identity.component_id`` (default 191).

``scripts/replay RECORD_DIR`` prints the table; exit 0 if reproduced within
``--tolerance`` (or the record has no steps: an idle record between
landings), 1 if not, 2 for an unreadable record.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from bisect import bisect_right
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
from scipy.spatial.transform import Rotation

from companion.flight_record import (
    DETECTION_TYPES,
    SAMPLE_METHODS,
    SCHEMA_VERSION,
    TLOG_NAME,
    decode,
    read_events,
    read_tlog,
)

SETPOINT_FIELDS = ("roll_rad", "pitch_rad", "yaw_rate_radps", "thrust_norm", "climb_rate_mps")


class RecordError(ValueError):
    """The record cannot be replayed (missing header, unknown schema ...)."""


@dataclass
class ReplayReport:
    record: str
    steps: int = 0
    inputs: int = 0
    max_diff: dict[str, float] = field(default_factory=lambda: {k: 0.0 for k in (*SETPOINT_FIELDS, "attitude_rad")})
    phase_mismatches: int = 0
    active_mismatches: int = 0
    start_mismatches: int = 0
    first_mismatch_t: float | None = None
    skipped: int = 0
    wire_compared: int = 0
    wire_beyond_end: int = 0  # a cut-short record: wire setpoints after its events' last line, not compared
    wire_max_diff: dict[str, float] = field(default_factory=lambda: {"roll_rad": 0.0, "pitch_rad": 0.0, "thrust": 0.0})
    notes: list[str] = field(default_factory=list)

    def worst(self) -> float:
        return max(self.max_diff.values(), default=0.0)

    def reproduced(self, tol: float = 1e-6, wire_tol: float = 1e-4) -> bool:
        """Same setpoints (within ``tol``), same phases and start answers, wire within float32 rounding."""
        return (
            self.steps > 0
            and self.worst() <= tol
            and self.phase_mismatches == 0
            and self.active_mismatches == 0
            and self.start_mismatches == 0
            and max(self.wire_max_diff.values(), default=0.0) <= wire_tol
        )


def default_lander_factory(header: dict[str, Any]) -> Any:
    """A fresh ``guidance.lander.Lander`` from the record header's config and flavour."""
    from config.loader import from_dict
    from guidance.lander import Lander
    from guidance.params import LanderConfig

    cfg_dict = header.get("lander_config")
    cfg = LanderConfig() if cfg_dict is None else from_dict(LanderConfig, cfg_dict, source="record header", prefix="lander_config")
    return Lander(cfg, autopilot=header.get("autopilot", "px4"))


def _angle(a: Rotation | None, b: Rotation | None) -> float:
    if a is None and b is None:
        return 0.0
    if a is None or b is None:
        return math.inf
    return float((a.inv() * b).magnitude())


def _diff(a: float, b: float) -> float:
    if a == b or (math.isnan(a) and math.isnan(b)):
        return 0.0
    return abs(float(a) - float(b))


def _roll_pitch_of(R: Rotation) -> tuple[float, float]:
    # intrinsic Z-Y-X (yaw, pitch, roll) in ENU/FLU, the order telemetry.setpoint_R_e_q composes
    _yaw, pitch, roll = R.as_euler("ZYX")
    return float(roll), float(pitch)


def _wire_thrust(sp: Any, mode: str, climb: tuple[float, float]) -> float:
    if mode == "climb_rate":
        from companion.telemetry import ardupilot_climb_thrust

        t = ardupilot_climb_thrust(sp.climb_rate_mps, climb[0], climb[1])
    else:
        t = float(sp.thrust_norm) if math.isfinite(sp.thrust_norm) else 0.0
    return min(max(t, 0.0), 1.0)


def _meta_get(header: dict[str, Any], *path: str, default: Any = None) -> Any:
    cur: Any = header.get("meta") or {}
    for k in path:
        if not isinstance(cur, dict) or k not in cur:
            return default
        cur = cur[k]
    return cur


def replay(record: str | Path, *, lander_factory: Callable[[dict[str, Any]], Any] | None = None) -> ReplayReport:
    """Feed a fresh core the recorded calls; compare its setpoints with the recorded ones and the wire."""
    record = Path(record)
    events = list(read_events(record))
    if not events or events[0].get("kind") != "header":
        raise RecordError(f"{record}: no header line (not a flight record?)")
    header = events[0]
    if header.get("v") != SCHEMA_VERSION:
        raise RecordError(f"{record}: record schema v{header.get('v')}, this replay reads v{SCHEMA_VERSION}")
    if header.get("lander_config") is None:
        note = "header has no lander_config: replaying with LanderConfig() defaults"
    else:
        note = ""
    lander = (lander_factory or default_lander_factory)(header)
    rep = ReplayReport(record=str(record))
    if note:
        rep.notes.append(note)

    replayed: list[tuple[float, Any]] = []  # (record time t, replayed setpoint)
    modes: list[tuple[float, str]] = []  # the daemon's "thrust_mode" events: how the wire thrust was meant
    for ev in events[1:]:
        kind = ev.get("kind")
        if kind == "event" and ev.get("name") == "thrust_mode" and ev.get("mode") in ("thrust", "climb_rate"):
            modes.append((float(ev["t"]), str(ev["mode"])))
            set_flown = getattr(lander, "set_thrust_flown", None)
            if set_flown is not None:  # as the daemon told its core (companion/session.py)
                set_flown(ev["mode"] != "climb_rate")
        if kind == "sample":
            method = SAMPLE_METHODS.get(ev.get("type", ""))
            if method is None:
                rep.skipped += 1
                continue
            getattr(lander, method)(decode(ev["type"], ev["data"]))
            rep.inputs += 1
        elif kind == "detection":
            if ev.get("type") not in DETECTION_TYPES:
                rep.skipped += 1
                continue
            lander.on_frame_detections(decode(ev["type"], ev["data"]))
            rep.inputs += 1
        elif kind == "command":
            if ev.get("cmd") == "start":
                res = lander.start(float(ev["arg_t"]))
                if "result" in ev and list(res) != list(ev["result"]):
                    rep.start_mismatches += 1
                    rep.notes.append(f"start at {ev['arg_t']}: recorded {ev['result']}, replayed {list(res)}")
            elif ev.get("cmd") == "abort":
                lander.abort(float(ev["arg_t"]), str(ev.get("reason", "")))
            else:
                rep.skipped += 1
        elif kind == "setpoint":
            sp = lander.step(float(ev["arg_t"]))
            rec = decode("Setpoint", ev["data"])
            rep.steps += 1
            replayed.append((float(ev["t"]), sp))
            bad = False
            for k in SETPOINT_FIELDS:
                d = _diff(getattr(sp, k), getattr(rec, k))
                rep.max_diff[k] = max(rep.max_diff[k], d)
                bad |= d > 1e-9
            d = _angle(sp.R_e_q_target, rec.R_e_q_target)
            rep.max_diff["attitude_rad"] = max(rep.max_diff["attitude_rad"], d)
            bad |= d > 1e-9
            if sp.phase != rec.phase:
                rep.phase_mismatches += 1
                bad = True
            if sp.active != rec.active:
                rep.active_mismatches += 1
                bad = True
            if bad and rep.first_mismatch_t is None:
                rep.first_mismatch_t = float(ev["arg_t"])
        # state / event / footer lines are for people and plots, not inputs

    # A record without its footer was cut short (the daemon killed, the disk full): its two files were
    # flushed at different moments, so the tlog may hold setpoints whose steps the events file lost.
    # Those are not compared (they would be paired with an older step); everything before is.
    t_end = None
    if events[-1].get("kind") != "footer":
        t_end = max((float(ev["t"]) for ev in events if isinstance(ev.get("t"), (int, float))), default=None)
        rep.notes.append("record cut short (no footer: the daemon died or the disk filled): replayed up to its last line")
    tlog = record / TLOG_NAME if record.is_dir() else record.with_name(TLOG_NAME)
    if tlog.exists() and replayed:
        _compare_wire(rep, header, tlog, replayed, modes, t_end)
    return rep


def _compare_wire(
    rep: ReplayReport, header: dict[str, Any], tlog: Path, replayed: list[tuple[float, Any]], modes: list[tuple[float, str]],
    t_end: float | None = None,
) -> None:
    from companion.frames import mavlink_quat_to_R_e_q

    compid = int(_meta_get(header, "compid", default=_meta_get(header, "companion", "identity", "component_id", default=191)))
    climb = (
        float(_meta_get(header, "max_climb_mps", default=_meta_get(header, "companion", "ardupilot", "max_climb_mps", default=2.5))),
        float(_meta_get(header, "max_descent_mps", default=_meta_get(header, "companion", "ardupilot", "max_descent_mps", default=1.5))),
    )
    # How the thrust field was meant: the daemon's thrust_mode events, else the header, else the
    # flavour's only reading (PX4).  ArduPilot with neither: unknown, so thrust is not compared.
    default_mode = _meta_get(header, "thrust_mode") or ("thrust" if header.get("autopilot", "px4") == "px4" else None)
    if default_mode is None and not modes:
        rep.notes.append("ardupilot record without thrust_mode: wire thrust not compared")
    mode_t = [t for t, _ in modes]
    offset = float(header.get("mono_to_unix_s", 0.0))
    times = [t for t, _ in replayed]
    for t_unix, m in read_tlog(tlog):
        if m.get_type() != "SET_ATTITUDE_TARGET" or m.get_srcComponent() != compid:
            continue
        t_mono = t_unix - offset
        if t_end is not None and t_mono > t_end + 1e-6:
            rep.wire_beyond_end += 1  # sent after the events file's last line: its step was not recorded
            continue
        i = bisect_right(times, t_mono + 1e-6) - 1  # tlog stamps are whole microseconds
        if i < 0:
            continue
        sp = replayed[i][1]
        rep.wire_compared += 1
        if not m.type_mask & 128:  # attitude not ignored
            R = mavlink_quat_to_R_e_q(np.asarray(m.q, dtype=float))
            roll, pitch = _roll_pitch_of(R)
            if sp.R_e_q_target is not None:
                roll_sp, pitch_sp = _roll_pitch_of(sp.R_e_q_target)
            else:
                roll_sp, pitch_sp = sp.roll_rad, sp.pitch_rad
            rep.wire_max_diff["roll_rad"] = max(rep.wire_max_diff["roll_rad"], _diff(roll, roll_sp))
            rep.wire_max_diff["pitch_rad"] = max(rep.wire_max_diff["pitch_rad"], _diff(pitch, pitch_sp))
        j = bisect_right(mode_t, t_mono + 1e-6) - 1
        mode = modes[j][1] if j >= 0 else default_mode
        if mode is not None and not m.type_mask & 64:
            rep.wire_max_diff["thrust"] = max(rep.wire_max_diff["thrust"], _diff(float(m.thrust), _wire_thrust(sp, mode, climb)))


def format_report(rep: ReplayReport, tol: float) -> str:
    lines = [
        f"record   {rep.record}",
        f"inputs   {rep.inputs} fed, {rep.skipped} skipped;  steps {rep.steps}",
        "",
        f"{'setpoint field':<18}{'max |replay - recorded|':>26}",
    ]
    for k, v in rep.max_diff.items():
        lines.append(f"{k:<18}{v:>26.3e}")
    lines.append(f"{'phase mismatches':<18}{rep.phase_mismatches:>26d}")
    lines.append(f"{'active mismatches':<18}{rep.active_mismatches:>26d}")
    lines.append(f"{'start mismatches':<18}{rep.start_mismatches:>26d}")
    lines.append("")
    lines.append(f"wire: {rep.wire_compared} SET_ATTITUDE_TARGET compared (float32 on the wire)"
                 + (f"; {rep.wire_beyond_end} after the record's last line not compared" if rep.wire_beyond_end else ""))
    for k, v in rep.wire_max_diff.items():
        lines.append(f"  {k:<16}{v:>26.3e}")
    for n in rep.notes[:10]:
        lines.append(f"note: {n}")
    if rep.steps == 0:
        lines.append("")
        lines.append("NOTHING TO REPLAY: the core was never stepped in this record (no landing in it)")
        return "\n".join(lines)
    verdict = "REPRODUCED" if rep.reproduced(tol) else "NOT REPRODUCED"
    if rep.first_mismatch_t is not None:
        verdict += f" (first difference at t = {rep.first_mismatch_t:.3f} s)"
    lines.append("")
    lines.append(f"{verdict}  (tolerance {tol:g}, worst {rep.worst():.3e})")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="scripts/replay",
        description="Re-run the landing core on a flight record and compare its setpoints with the recorded ones.",
    )
    ap.add_argument("record", help="a record directory (landing-*/) or its events.jsonl")
    ap.add_argument("--tolerance", type=float, default=1e-6, help="max allowed setpoint difference (default 1e-6)")
    ap.add_argument("--json", action="store_true", help="end with one JSON line of the report")
    args = ap.parse_args(argv)
    try:
        rep = replay(args.record)
    except (RecordError, OSError, KeyError, ValueError) as err:
        print(f"replay: {err}", file=sys.stderr)
        return 2
    print(format_report(rep, args.tolerance))
    if args.json:
        d = asdict(rep)
        d["reproduced"] = rep.reproduced(args.tolerance)
        d["max_diff_worst"] = rep.worst()
        print(json.dumps(d, default=lambda v: None if isinstance(v, float) and not math.isfinite(v) else v))
    if rep.steps == 0:
        return 0  # an idle record: nothing to compare is not a failure
    return 0 if rep.reproduced(args.tolerance) else 1


if __name__ == "__main__":
    raise SystemExit(main())
