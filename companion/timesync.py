"""TIMESYNC with the autopilot: its boot clock mapped onto the companion's monotonic clock.

Sans-IO: the daemon hands in ``(t_local_s, tc1, ts1)`` for every TIMESYNC it
receives and sends what :meth:`TimeSync.request` / :meth:`TimeSync.on_timesync`
return.  The protocol (as PX4 implements it): a request carries ``tc1 = 0`` and
``ts1 =`` the sender's clock in ns; the answer carries ``tc1 =`` the
responder's clock in ns and echoes ``ts1``.  From our own request coming back
at ``t_local`` with round trip ``rtt = t_local - ts1``, the remote clock read
``tc1`` about ``rtt / 2`` ago, so one sample of the offset is

    offset = tc1 - (ts1 + t_local) / 2        (remote = local + offset)

Two effects are filtered: jitter (samples with a long round trip are
discarded, the rest averaged) and drift (crystal clocks differ by tens of
ppm; over a landing of minutes that is milliseconds).  Steps are followed:
a lone outlier is ignored, a run of consistent ones moves the estimate at
once (a simulator that slipped behind real time); a jump beyond
``reset_jump_s`` (a reboot) restarts the filter and distrusts it again.  A two-state Kalman
filter on (offset, drift rate) does both; it calls itself converged once it
has enough samples and its offset sigma is small.  Until then no autopilot
timestamp is trusted (:meth:`to_local` returns ``None``): a camera frame must
be matched to the attitude of its capture instant (DESIGN.md, thesis 4.13),
and a wrong clock map makes that silently wrong.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

_NS = 1e-9


@dataclass(frozen=True)
class TimeSyncStatus:
    converged: bool
    samples: int
    offset_s: float  # remote - local
    drift_ppm: float
    sigma_s: float
    rtt_s: float  # latest accepted round trip
    rejected: int
    resets: int
    steps: int = 0


class TimeSync:
    """Offset + drift estimate between the autopilot's boot clock and ours.

    ``remote(t) = t + offset(t)`` with ``offset(t) = offset_ref + drift * (t - t_ref)``.
    """

    def __init__(
        self,
        *,
        max_rtt_s: float = 0.05,
        min_samples: int = 5,
        converged_sigma_s: float = 0.002,
        reset_jump_s: float = 1.0,
        drift_psd: float = 1e-14,  # (1/s)^2 per s: how fast the drift rate itself wanders
        offset_psd: float = 1e-8,  # s^2 per s: offset random walk (0.1 ms / sqrt(s))
        step_min_s: float = 0.005,  # outliers smaller than this are never a step
        step_samples: int = 3,  # consistent outliers in a row that make a step
    ) -> None:
        self.max_rtt_s = max_rtt_s
        self.min_samples = min_samples
        self.converged_sigma_s = converged_sigma_s
        self.reset_jump_s = reset_jump_s
        self.drift_psd = drift_psd
        self.offset_psd = offset_psd
        self.step_min_s = step_min_s
        self.step_samples = step_samples
        self.steps = 0
        self._outliers: list[tuple[float, float, float]] = []
        self.rejected = 0
        self.resets = 0
        self._last_rtt = math.nan
        self._reset()

    def restart(self) -> None:
        """Forget the mapping now (the autopilot rebooted: its clock started again); unconverged until
        ``min_samples`` fresh samples agree."""
        self.resets += 1
        self._reset()

    def _reset(self) -> None:
        self._outliers = []
        self._x = np.zeros(2)  # offset at t_ref (s), drift (s/s)
        self._P = np.diag([1e6, (200e-6) ** 2])
        self._t_ref: float | None = None
        self._n = 0

    # -------------------------------------------------------------- protocol
    @staticmethod
    def request(t_local_s: float) -> tuple[int, int]:
        """(tc1, ts1) of a request we send now."""
        return 0, int(round(t_local_s * 1e9))

    def on_timesync(self, t_local_s: float, tc1: int, ts1: int) -> tuple[int, int] | None:
        """Handle a received TIMESYNC.  Returns (tc1, ts1) to send back, or None.

        A request from the autopilot (tc1 == 0) is answered with our clock; an
        answer to one of our requests (ts1 = our ns) becomes a sample.
        """
        if tc1 == 0:
            return int(round(t_local_s * 1e9)), int(ts1)
        t_sent = ts1 * _NS
        rtt = t_local_s - t_sent
        if not (0.0 <= rtt <= self.max_rtt_s):
            # Not ours, from before a restart, or stuck in a queue too long to be useful.
            self.rejected += 1
            return None
        self._last_rtt = rtt
        self.add_sample(0.5 * (t_sent + t_local_s), tc1 * _NS, rtt)
        return None

    # ---------------------------------------------------------------- filter
    def add_sample(self, t_local_mid_s: float, t_remote_s: float, rtt_s: float) -> None:
        """One offset sample: the remote clock read ``t_remote_s`` at local ``t_local_mid_s``."""
        z = t_remote_s - t_local_mid_s
        if self._t_ref is None:
            self._t_ref = t_local_mid_s
            self._x[:] = (z, 0.0)
            self._P = np.diag([(rtt_s / 2.0 + 1e-4) ** 2, (200e-6) ** 2])
            self._n = 1
            return
        # Predict to this sample's time: offset moves with the drift.
        dt = t_local_mid_s - self._t_ref
        if dt < 0:
            dt = 0.0
        F = np.array([[1.0, dt], [0.0, 1.0]])
        x = F @ self._x
        Q = self.drift_psd * np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])
        Q[0, 0] += self.offset_psd * dt  # small wander of the offset itself (jittery time bases)
        P = F @ self._P @ F.T + Q
        # The true instant of the remote read is anywhere in the round trip: uniform -> var = rtt^2 / 12.
        R = rtt_s**2 / 12.0 + (50e-6) ** 2
        innov = z - x[0]
        S = P[0, 0] + R
        if self._n >= self.min_samples and abs(innov) > max(self.reset_jump_s, 10.0 * math.sqrt(S)):
            # The autopilot rebooted or its clock was set: start over, distrust everything.
            self.resets += 1
            self._reset()
            self.add_sample(t_local_mid_s, t_remote_s, rtt_s)
            return
        if self._n >= self.min_samples and abs(innov) > max(self.step_min_s, 6.0 * math.sqrt(S)):
            # An outlier.  One alone (a packet held up one way only) is ignored; a run of them that
            # agree with each other is a step of the remote clock against ours (a simulator that
            # fell behind real time and slipped, a time-base change): follow it at once rather
            # than average it in over hundreds of samples, and stay converged.
            self._outliers.append((t_local_mid_s, z, R))
            if len(self._outliers) < self.step_samples:
                self.rejected += 1
                return
            zs = np.array([o[1] for o in self._outliers])
            spread = float(np.ptp(zs))
            if spread > max(self.step_min_s, 6.0 * math.sqrt(max(o[2] for o in self._outliers))):
                self._outliers = self._outliers[1:]  # not consistent: keep looking
                self.rejected += 1
                return
            self.steps += 1
            self._x = np.array([float(zs[-1]), x[1]])
            self._P = np.diag([max(spread**2, R), P[1, 1]])
            self._t_ref = t_local_mid_s
            self._outliers = []
            return
        self._outliers = []
        K = P[:, 0] / S
        self._x = x + K * innov
        self._P = P - np.outer(K, P[0, :])
        self._t_ref = t_local_mid_s
        self._n += 1

    # ----------------------------------------------------------------- query
    @property
    def converged(self) -> bool:
        return self._n >= self.min_samples and math.sqrt(max(self._P[0, 0], 0.0)) <= self.converged_sigma_s

    def offset_at(self, t_local_s: float) -> float:
        if self._t_ref is None:
            return math.nan
        return float(self._x[0] + self._x[1] * (t_local_s - self._t_ref))

    def to_local(self, t_remote_s: float) -> float | None:
        """Autopilot boot time (s) -> companion monotonic time (s); None until converged."""
        if not self.converged:
            return None
        # local = remote - offset(local); the drift term is ppm, so one fixed-point pass is exact to ns.
        t = t_remote_s - self.offset_at(t_remote_s - self._x[0])
        return float(t_remote_s - self.offset_at(t))

    def to_remote(self, t_local_s: float) -> float | None:
        if not self.converged:
            return None
        return float(t_local_s + self.offset_at(t_local_s))

    def boot_ms_to_local(self, time_boot_ms: int) -> float | None:
        return self.to_local(time_boot_ms * 1e-3)

    def usec_to_local(self, time_usec: int) -> float | None:
        return self.to_local(time_usec * 1e-6)

    def status(self) -> TimeSyncStatus:
        return TimeSyncStatus(
            converged=self.converged,
            samples=self._n,
            offset_s=self.offset_at(self._t_ref) if self._t_ref is not None else math.nan,
            drift_ppm=float(self._x[1] * 1e6),
            sigma_s=float(math.sqrt(max(self._P[0, 0], 0.0))) if self._n else math.nan,
            rtt_s=self._last_rtt,
            rejected=self.rejected,
            resets=self.resets,
            steps=self.steps,
        )
