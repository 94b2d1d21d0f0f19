"""The companion's live landing status on the wire: one fixed table that both ends share.

Sender: the daemon's status tick (``companion/session.py`` ``_debug_tick``) turns the landing
core's ``status()`` dict, its phase and the reason for it into MAVLink messages with
:func:`encode`.  Receiver: ``scripts/gcs`` (``companion/gcs.py``) feeds every message to a
:class:`StatusView` and prints :meth:`StatusView.line`, a readable line with units.

What goes over the wire (component 191, broadcast, ``status_hz`` while landing, ~1 Hz idle):

- ``NAMED_VALUE_FLOAT`` for each row of :data:`FIELDS`: short names defined here (MAVLink gives
  a name 10 characters), SI units, sent only when the core has the figure now (a height above
  the pad from vision exists only while tracking, a distance to the target GPS only before);
  ``PL_PHASE`` carries the phase as its index in :data:`PHASES`;
- ``DEBUG_VECT "PL_REL"``: the relative-position estimate P_r in Q0 (x, y, z, m) for plots;
- every :data:`STATUS_TEXT_PERIOD_S` a ``STATUSTEXT`` (severity DEBUG) ``"precland status:
  PHASE: reason"``: the reason the phase was entered (idle: why a landing cannot start now, or
  "ready to land"), so a GCS that starts listening mid-phase still learns it.  Phase changes
  keep their own NOTICE STATUSTEXT.

Any GCS can plot the NAMED_VALUE_FLOATs (QGC's MAVLink Inspector, MAVProxy's graph); the names
are stable: change a row only with both ends and docs/gcs.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

from .mavlink_codec import MAVLinkMessage, mavlink

#: phase index on the wire (``PL_PHASE``) -> name; the order of estimation.measurements.Phase
PHASES: tuple[str, ...] = ("IDLE", "RENDEZVOUS", "ACQUISITION", "TRACKING", "DESCENT", "FINAL", "LANDED", "ABORT")

STATUS_TEXT_PREFIX = "precland status: "
STATUS_TEXT_PERIOD_S = 2.0
DEBUG_VECT_NAME = b"PL_REL"

#: PL_HSRC values: where the height above the pad comes from
HEIGHT_FROM_GPS, HEIGHT_FROM_VISION = 0.0, 1.0


@dataclass(frozen=True)
class WireField:
    """One NAMED_VALUE_FLOAT of the status set."""

    wire: str  # NAMED_VALUE_FLOAT name (<= 10 characters)
    meaning: str  # what it is, with its unit (docs/gcs.md's table)
    unit: str
    decimals: int


FIELDS: tuple[WireField, ...] = (
    WireField("PL_PHASE", "landing phase, index in PHASES", "", 0),
    WireField("PL_T_PHASE", "time in the current phase", "s", 1),
    WireField("PL_HGT", "height of the vehicle above the pad", "m", 2),
    WireField("PL_HSRC", "source of PL_HGT: 0 = GPS / baro (vehicle minus target GPS), 1 = vision estimate", "", 0),
    WireField("PL_HERR", "horizontal error to the pad (vision estimate, TRACKING and after)", "m", 2),
    WireField("PL_DIST", "horizontal distance to the target's GPS (RENDEZVOUS / ACQUISITION)", "m", 1),
    WireField("PL_TTG", "time to the rendezvous point", "s", 1),
    WireField("PL_PAD_AGE", "time since the pad was last detected", "s", 2),
    WireField("PL_FIX_OK", "camera fixes accepted by the relative filter (count)", "", 0),
    WireField("PL_FIX_REJ", "camera fixes rejected by the relative filter's gate (count)", "", 0),
    WireField("PL_WIND", "estimated horizontal wind speed", "m/s", 1),
    WireField("PL_THRUST", "commanded normalised thrust", "", 2),
)
FIELD_BY_WIRE: dict[str, WireField] = {f.wire: f for f in FIELDS}
assert all(len(f.wire) <= 10 for f in FIELDS)


def _finite(v: Any) -> float | None:
    try:
        fv = float(v)
    except (TypeError, ValueError):
        return None
    return fv if math.isfinite(fv) else None


def wire_values(status: Mapping[str, Any], phase: str) -> dict[str, float]:
    """The status set (wire name -> value) from a ``Lander.status()`` dict and the phase name.

    Only figures the core has now are included (a missing key or NaN is left out, never sent as 0).
    """
    s = {k: _finite(v) for k, v in status.items()}
    out: dict[str, float] = {}
    if phase in PHASES:
        out["PL_PHASE"] = float(PHASES.index(phase))

    def put(wire: str, v: float | None) -> None:
        if v is not None:
            out[wire] = v

    put("PL_T_PHASE", s.get("phase_time_s"))
    if s.get("height_m") is not None:  # relative stages: the vision / height filter's estimate
        put("PL_HGT", s["height_m"])
        out["PL_HSRC"] = HEIGHT_FROM_VISION
    elif s.get("height_above_target_m") is not None:
        put("PL_HGT", s["height_above_target_m"])
        out["PL_HSRC"] = HEIGHT_FROM_GPS
    put("PL_HERR", s.get("horiz_err_m"))
    put("PL_DIST", s.get("dist_to_target_m"))
    put("PL_TTG", s.get("time_to_go_s"))
    put("PL_PAD_AGE", s.get("pad_seen_age_s"))
    put("PL_FIX_OK", s.get("rel_accepted"))
    put("PL_FIX_REJ", s.get("rel_rejected"))
    if s.get("wind_x_mps") is not None and s.get("wind_y_mps") is not None:
        out["PL_WIND"] = math.hypot(s["wind_x_mps"], s["wind_y_mps"])  # type: ignore[arg-type]
    put("PL_THRUST", s.get("thrust_norm"))
    return out


def status_text(phase: str, reason: str) -> str:
    """The periodic STATUSTEXT: ``precland status: TRACKING: pad acquired``."""
    return f"{STATUS_TEXT_PREFIX}{phase}: {reason}" if reason else f"{STATUS_TEXT_PREFIX}{phase}"


def encode(status: Mapping[str, Any], phase: str, time_boot_ms: int, t_usec: int) -> list[MAVLinkMessage]:
    """NAMED_VALUE_FLOAT per :func:`wire_values` entry (PL_PHASE last), then DEBUG_VECT PL_REL when P_r is known."""
    ms = int(time_boot_ms) & 0xFFFFFFFF
    vals = wire_values(status, phase)
    # PL_PHASE last: a receiver that sees it knows the batch (one time_boot_ms) is complete
    order = [k for k in vals if k != "PL_PHASE"] + (["PL_PHASE"] if "PL_PHASE" in vals else [])
    msgs: list[MAVLinkMessage] = [mavlink.MAVLink_named_value_float_message(ms, k.encode(), vals[k]) for k in order]
    rel = [_finite(status.get(k)) for k in ("rel_x_m", "rel_y_m", "rel_z_m")]
    if all(v is not None for v in rel):
        msgs.append(mavlink.MAVLink_debug_vect_message(DEBUG_VECT_NAME, int(t_usec), *rel))  # type: ignore[arg-type]
    return msgs


# ------------------------------------------------------------------ receiver
def _fmt(v: float, decimals: int) -> str:
    return f"{v:.{decimals}f}"


def _name_of(m: MAVLinkMessage) -> str:
    name = m.name if isinstance(m.name, str) else m.name.decode(errors="replace")
    return name.rstrip("\0")


class StatusView:
    """What a GCS knows of the companion's status, from the messages of :func:`encode` / :func:`status_text`."""

    HOLD_MS = 1000

    def __init__(self) -> None:
        self._batch: dict[str, tuple[float, int]] = {}  # wire name -> (value, time_boot_ms of its batch)
        self._batch_phase: dict[int, float] = {}  # time_boot_ms of a complete batch -> its PL_PHASE
        self.other: dict[str, float] = {}  # NAMED_VALUE_FLOATs not in our table (another sender)
        self.reason: str = ""
        self.reason_phase: str = ""
        self.t_rx_s: float | None = None  # when the last status value arrived (receiver's clock)

    def on_message(self, m: MAVLinkMessage, t_s: float) -> bool:
        """Take one message; True when it was part of the status (the caller need not print it)."""
        t = m.get_type()
        if t == "NAMED_VALUE_FLOAT":
            name = _name_of(m)
            if name in FIELD_BY_WIRE:
                self._batch[name] = (float(m.value), int(m.time_boot_ms))
                if name == "PL_PHASE":
                    self._batch_phase[int(m.time_boot_ms)] = float(m.value)
                    if len(self._batch_phase) > 32:
                        for k in sorted(self._batch_phase)[:-16]:
                            del self._batch_phase[k]
                self.t_rx_s = t_s
            else:
                self.other[name] = float(m.value)
            return True
        if t == "STATUSTEXT":
            text = m.text if isinstance(m.text, str) else m.text.decode(errors="replace")
            return self.on_text(text.rstrip("\0"))
        return False

    def on_text(self, text: str) -> bool:
        """A (reassembled) STATUSTEXT; True when it was the periodic status text."""
        if not text.startswith(STATUS_TEXT_PREFIX):
            return False
        body = text[len(STATUS_TEXT_PREFIX):]
        phase, _, reason = body.partition(": ")
        self.reason_phase, self.reason = phase.strip(), reason.strip()
        return True

    @property
    def values(self) -> dict[str, float]:
        """The newest status set: the values sent with the last PL_PHASE (one batch shares its
        ``time_boot_ms``). A figure the core no longer has (the vision error after the pad was
        lost) is left out of a batch, so it must not linger from an older one.  A datagram lost
        on the link (a radio, a starved receiver) is bridged by the same figure of a batch up to
        ``HOLD_MS`` older *in the same phase*: nothing is carried across a phase change."""
        ph = self._batch.get("PL_PHASE")
        if ph is None:
            return {k: v for k, (v, _) in self._batch.items()}
        now_ms, phase = ph[1], ph[0]

        def current(ms: int) -> bool:
            return ms == now_ms or (0 <= now_ms - ms <= self.HOLD_MS and self._batch_phase.get(ms) == phase)

        return {k: v for k, (v, ms) in self._batch.items() if current(ms)}

    @property
    def phase(self) -> str | None:
        v = self.values.get("PL_PHASE")
        if v is None:
            return self.reason_phase or None
        i = int(round(v))
        return PHASES[i] if 0 <= i < len(PHASES) else f"phase {i}"

    def line(self) -> str | None:
        """``TRACKING 4.2 s | height 2.41 m above pad (vision) | error 0.18 m | ...``; None before any status."""
        ph = self.phase
        if ph is None and not self.other:
            return None
        v = self.values
        parts: list[str] = []
        if ph is not None:
            parts.append(ph + (f" {_fmt(v['PL_T_PHASE'], 1)} s" if "PL_T_PHASE" in v else ""))
        if "PL_HGT" in v:
            src = "vision" if v.get("PL_HSRC") == HEIGHT_FROM_VISION else "GPS"
            parts.append(f"height {_fmt(v['PL_HGT'], 2)} m above pad ({src})")
        if "PL_HERR" in v:
            parts.append(f"error {_fmt(v['PL_HERR'], 2)} m")
        if "PL_DIST" in v:
            parts.append(f"{_fmt(v['PL_DIST'], 1)} m to target GPS")
        if "PL_TTG" in v:
            parts.append(f"rendezvous in {_fmt(v['PL_TTG'], 1)} s")
        est = []
        if "PL_PAD_AGE" in v:
            est.append(f"pad seen {_fmt(v['PL_PAD_AGE'], 2)} s ago")
        elif ph not in (None, "IDLE"):
            est.append("pad not seen yet")
        if "PL_FIX_OK" in v or "PL_FIX_REJ" in v:
            ok, rej = int(v.get("PL_FIX_OK", 0)), int(v.get("PL_FIX_REJ", 0))
            share = f" ({100.0 * rej / (ok + rej):.0f} % rejected)" if ok + rej else ""
            est.append(f"fixes {ok} accepted / {rej} rejected{share}")
        if est:
            parts.append("estimator: " + ", ".join(est))
        if "PL_WIND" in v:
            parts.append(f"wind {_fmt(v['PL_WIND'], 1)} m/s")
        if self.reason and (ph is None or self.reason_phase == ph):
            parts.append(f"reason: {self.reason}")
        if self.other:
            parts.append("other values: " + " ".join(f"{k}={_fmt_other(x)}" for k, x in sorted(self.other.items())))
        return " | ".join(parts)


def _fmt_other(x: float) -> str:
    """A value of unknown meaning: fixed-point, never exponent notation."""
    if x == int(x) and abs(x) < 1e9:
        return str(int(x))
    return f"{x:.3f}".rstrip("0").rstrip(".") if abs(x) < 1e6 else f"{x:.0f}"


def wire_table_markdown(fields: Iterable[WireField] = FIELDS) -> str:
    """The table in docs/gcs.md (a test keeps the two in step)."""
    rows = ["| NAMED_VALUE_FLOAT | meaning | unit |", "| --- | --- | --- |"]
    rows += [f"| `{f.wire}` | {f.meaning} | {f.unit or '-'} |" for f in fields]
    return "\n".join(rows)
