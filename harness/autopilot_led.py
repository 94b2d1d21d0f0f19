"""Autopilot-led landings in the lockstep harness: precland as the sensor, the autopilot's own precland flies.

The modes ``px4_precland`` and ``ardupilot_plnd`` of :func:`harness.fly.fly` (issue 15).  The
Lander still runs, fed exactly as in pilot mode, but only as the sensor: its attitude history
compensates the frames and its vision observations are turned into LANDING_TARGET with
:mod:`companion.landing_target` (the encoding the daemon's sensor mode uses) and handed to the
simulated autopilot (sitl/autopilot/precland.py).  No setpoint is ever sent.

The harness also plays the GCS / pilot, as a user of the autopilot's precision landing would:

1. approach: the hold point follows the target vehicle's broadcast GPS (a GCS "go here",
   PX4 MAV_CMD_DO_REPOSITION / ArduPilot GUIDED goto, :meth:`Autopilot.reposition`) at the
   vehicle's altitude or ``APPROACH_MIN_ALT_M`` above home if that is higher (with metres of
   GPS error between the two vehicles the pad must be in a wide view; PX4's own search climbs
   to the same PLD_SRCH_ALT = 10 m), until the camera sees the pad (``SEEN_FRACTION`` of the frames in the
   last ``SEEN_WINDOW_S``: steadily, what a pilot watching the video waits for; ArduPilot's
   estimator, which runs in every mode, has then acquired the target), or the vehicle has been
   within ``NEAR_GPS_M`` of the target's GPS for ``NEAR_GPS_S`` (arrived where the GPS says the
   pad is: the autopilot's own precland takes it from there, PX4 by searching), or
   ``APPROACH_TIMEOUT_S`` passes;
2. then it starts the autopilot's own precision landing: PX4 ``MAV_CMD_NAV_LAND`` with
   param2 = 2 (precision required -> AUTO.PRECLAND); ArduPilot ``LAND`` (PLND_ENABLED = 1,
   PLND_TYPE = 1, PLND_OPTIONS = 1 moving target, every other PLND_* at its stock value).

Which LANDING_TARGET form: PX4 ``position_valid`` + MAV_FRAME_LOCAL_NED (the vehicle's own
LOCAL_POSITION_NED at the capture time plus the offset; ``time_usec`` = capture time, the
companion's clock, which PX4's timesync maps: zero offset in lockstep); ArduPilot
``position_valid`` + MAV_FRAME_BODY_FRD + distance, expressed in the newest attitude.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from typing import Any

import numpy as np

from companion import landing_target as lt
from companion.frames import enu_to_ned

MODES = ("pilot", "px4_precland", "ardupilot_plnd")
FLAVOUR_OF_MODE = {"px4_precland": "px4", "ardupilot_plnd": "ardupilot"}
SEEN_FRACTION = 0.75
SEEN_WINDOW_S = 2.0
APPROACH_MIN_ALT_M = 10.0
NEAR_GPS_M = 2.0
NEAR_GPS_S = 3.0
APPROACH_TIMEOUT_S = 90.0


class AutopilotLedLanding:
    """The GCS + sensor side of one autopilot-led landing (see module doc)."""

    def __init__(self, mode: str, ap: Any, lander: Any, camera_rate_hz: float) -> None:
        if mode not in FLAVOUR_OF_MODE:
            raise ValueError(f"mode {mode!r}: expected one of {', '.join(MODES)}")
        self.mode = mode
        self.ap = ap
        self.lander = lander
        self.cam_rate_hz = float(camera_rate_hz)
        self._nav_t: list[float] = []
        self._nav_p: list[np.ndarray] = []
        self._R_latest: Any = None
        self._seen: deque[float] = deque()
        self.target_xy: tuple[float, float] | None = None
        self.t_started: float | None = None
        self.sent = 0
        self.not_sent = 0
        self.start_reason = ""
        self._near_since: float | None = None
        self._z_approach: float | None = None

    # ---- inputs (the same streams the Lander gets)
    def on_target_gps(self, p_e_m: np.ndarray) -> None:
        self.target_xy = (float(p_e_m[0]), float(p_e_m[1]))

    def on_attitude(self, R_e_q: Any) -> None:
        self._R_latest = R_e_q

    def on_nav(self, t: float, p_e_m: np.ndarray) -> None:
        self._nav_t.append(t)
        self._nav_p.append(np.asarray(p_e_m, dtype=float).copy())
        if len(self._nav_t) > 600:  # 20 s at 30 Hz: far more than a frame's latency
            del self._nav_t[:300], self._nav_p[:300]

    def _nav_at(self, t: float) -> np.ndarray | None:
        ts = self._nav_t
        if not ts or t < ts[0] - 0.1:
            return None
        i = bisect.bisect_left(ts, t)
        if i <= 0:
            return self._nav_p[0]
        if i >= len(ts):
            return self._nav_p[-1]
        a = (t - ts[i - 1]) / max(ts[i] - ts[i - 1], 1e-9)
        return self._nav_p[i - 1] + a * (self._nav_p[i] - self._nav_p[i - 1])

    def on_frame(self, t: float, result: Any) -> None:
        """A processed frame: an observation becomes one LANDING_TARGET for the autopilot."""
        if type(result).__name__ != "PadObservation":
            return
        self._seen.append(t)
        R_cap = self.lander.attitude_at(result.t_capture_s)
        if R_cap is None:
            self.not_sent += 1
            return
        t_us = int(round(result.t_capture_s * 1e6))
        if self.mode == "px4_precland":
            p_e = self._nav_at(result.t_capture_s)
            msg = None if p_e is None else lt.px4_local_ned(result.p_rel_q0_m, R_cap, enu_to_ned(p_e), t_us,
                                                            R_q0_m=result.R_q0_m)
            stamp = result.t_capture_s
        else:
            msg = lt.ardupilot_body_frd(result.p_rel_q0_m, R_cap, t_us, R_e_q_apply=self._R_latest if self._R_latest is not None else R_cap,
                                        R_q0_m=result.R_q0_m)
            stamp = None
        if msg is None:
            self.not_sent += 1
            return
        self.sent += 1
        self.ap.on_landing_target(msg, t, stamp)

    # ---- the GCS
    def tick(self, t: float) -> None:
        if self.t_started is not None:
            return
        while self._seen and self._seen[0] < t - SEEN_WINDOW_S:
            self._seen.popleft()
        seen = t > SEEN_WINDOW_S and len(self._seen) >= max(2.0, SEEN_FRACTION * SEEN_WINDOW_S * self.cam_rate_hz)
        p = self.ap.nav_est.pos
        near = self.target_xy is not None and math.hypot(self.target_xy[0] - p[0], self.target_xy[1] - p[1]) < NEAR_GPS_M
        self._near_since = (self._near_since if self._near_since is not None else t) if near else None
        arrived = self._near_since is not None and t - self._near_since >= NEAR_GPS_S
        if seen or arrived or t > APPROACH_TIMEOUT_S:
            self.t_started = t
            self.start_reason = ("pad in view" if seen else "at the target's GPS position" if arrived
                                 else f"approach timeout ({APPROACH_TIMEOUT_S:.0f} s)")
            if self.mode == "px4_precland":
                self.ap.precland_sim().px4_required = True  # MAV_CMD_NAV_LAND param2 = 2
                self.ap.request_mode("precland", source="gcs")
            else:
                self.ap.request_mode("land", source="gcs")
            return
        if self.target_xy is not None and t >= 1.0:
            z = max(float(p[2]), float(self.ap.home_e_m[2]) + APPROACH_MIN_ALT_M) if self._z_approach is None else self._z_approach
            self._z_approach = z
            self.ap.reposition(self.target_xy[0], self.target_xy[1], z)

    def summary(self) -> str:
        sim = self.ap._precland_sim
        parts = [f"{self.mode}: started at {self.t_started:.1f} s ({self.start_reason})" if self.t_started is not None
                 else f"{self.mode}: never started", f"{self.sent} LANDING_TARGET"]
        if sim is not None and sim.px4 is not None:
            parts.append("states " + ">".join(s for _, s in sim.px4.transitions))
        if sim is not None and sim.plnd is not None:
            pl = sim.plnd
            parts.append(f"PLND target {pl.target_state}, retries {pl.retry_count}")
        return "; ".join(parts)
