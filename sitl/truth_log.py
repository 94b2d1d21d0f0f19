"""Ground truth of the simulated world, written to a JSON-lines file for evaluation.

Never sent to the companion: it exists so that scripts and tests can compare
what the landing core believed with what happened.

File format (one JSON object per line):

* first line ``{"kind": "header", "scenario": {...}, "seed": N, "rate_hz": R}``;
* ``{"kind": "truth", "t": .., "p": [..], "v": [..], "a": [..], "q": [w,x,y,z], "w": [..],
  "wind": [..], "tgt_p": [..], "tgt_v": [..], "pad_p": [..], "pad_v": [..], "pad_q": [w,x,y,z],
  "on_ground": bool, "b_gps": [..], "b_tgps": [..], "b_baro": .., "b_mag": .., "b_gyro": [..]}``
  at ``rate_hz`` (the b_* are the sensor biases behind the latest readings);
* ``{"kind": "touchdown", ...TouchdownResult fields}`` once, if it happens;
* ``{"kind": "event", "t": .., "text": ".."}`` for anything else worth noting.

Lines are flushed every second of simulated time, so a killed process leaves
a readable file.

API::

    log = TruthLog(path, rate_hz=50.0, header={...})
    log.record(truth_state); log.touchdown(result); log.event(t, text); log.close()
    read_truth_log(path) -> dict: "header", "touchdown", "events", and arrays "t", "p", "v", ...
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Any, TextIO

import numpy as np

_ARRAY_KEYS = ("t", "p", "v", "a", "q", "w", "wind", "tgt_p", "tgt_v", "pad_p", "pad_v", "pad_q", "on_ground",
               "b_gps", "b_tgps", "b_baro", "b_mag", "b_gyro")


def _r(x: np.ndarray, nd: int = 5) -> list[float]:
    return [round(float(c), nd) for c in x]


class TruthLog:
    def __init__(self, path: str | Path, rate_hz: float = 50.0, header: dict[str, Any] | None = None) -> None:
        self.path = Path(path)
        self.rate_hz = float(rate_hz)
        self.period_s = 1.0 / self.rate_hz
        self._next_t = 0.0
        self._last_flush = 0.0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f: TextIO | None = self.path.open("w", encoding="utf-8")
        self._write({"kind": "header", "rate_hz": self.rate_hz, **(header or {})})

    def _write(self, obj: dict[str, Any]) -> None:
        if self._f is not None:
            self._f.write(json.dumps(obj, separators=(",", ":")) + "\n")

    def due(self, t_s: float) -> bool:
        return self._f is not None and t_s + 1e-9 >= self._next_t

    def record(self, truth: Any) -> None:
        """Write one TruthState (call when :meth:`due`)."""
        if self._f is None:
            return
        self._next_t = truth.t_s + self.period_s - 1e-9
        self._write({
            "kind": "truth", "t": round(truth.t_s, 6),
            "p": _r(truth.p_e_m), "v": _r(truth.v_e_mps), "a": _r(truth.a_e_mps2),
            "q": _r(truth.q_e_q_wxyz, 7), "w": _r(truth.omega_q_radps), "wind": _r(truth.wind_e_mps),
            "tgt_p": _r(truth.target_p_e_m), "tgt_v": _r(truth.target_v_e_mps),
            "pad_p": _r(truth.pad_p_e_m), "pad_v": _r(truth.pad_v_e_mps), "pad_q": _r(truth.q_e_m_wxyz, 7),
            "on_ground": bool(truth.on_ground),
            "b_gps": _r(truth.biases["gps_e_m"], 4), "b_tgps": _r(truth.biases["target_gps_e_m"], 4),
            "b_baro": round(truth.biases["baro_m"], 4), "b_mag": round(truth.biases["mag_rad"], 6),
            "b_gyro": _r(truth.biases["gyro_q_radps"], 7),
        })
        if truth.t_s - self._last_flush >= 1.0:
            self._f.flush()
            self._last_flush = truth.t_s

    def touchdown(self, result: Any) -> None:
        self._write({"kind": "touchdown", **asdict(result)})
        if self._f is not None:
            self._f.flush()

    def event(self, t_s: float, text: str) -> None:
        self._write({"kind": "event", "t": t_s, "text": text})

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


def read_truth_log(path: str | Path) -> dict[str, Any]:
    """Parse a truth log: header, touchdown (or None), events, and stacked arrays per key."""
    out: dict[str, Any] = {"header": None, "touchdown": None, "events": []}
    rows: dict[str, list[Any]] = {k: [] for k in _ARRAY_KEYS}
    with Path(path).open(encoding="utf-8") as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            try:
                obj = json.loads(line)
            except json.JSONDecodeError:
                continue  # a truncated last line from a killed process
            kind = obj.get("kind")
            if kind == "header":
                out["header"] = obj
            elif kind == "touchdown":
                out["touchdown"] = obj
            elif kind == "event":
                out["events"].append(obj)
            elif kind == "truth":
                for k in _ARRAY_KEYS:
                    rows[k].append(obj.get(k, np.nan))
    for k, v in rows.items():
        out[k] = np.array(v, dtype=bool if k == "on_ground" else float)
    return out
