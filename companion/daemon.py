"""The companion daemon: one asyncio loop joining the autopilot, the camera and the landing core.

Two jobs, two modules, one object:

- the link side (:mod:`companion.link`): message intake, TIMESYNC, stream health, HEARTBEAT,
  the autopilot adapters' handshakes;
- the landing session (:mod:`companion.session`): GCS start / abort / progress / hand-back and
  the control tick;

and this module runs them: the control step (:mod:`companion.control_clock`: as soon as a frame's
measurement has been fed to the core, else ``1 / control_hz`` after the last step; never two steps
closer than ``MIN_STEP_GAP_FRACTION`` of the period), the periodic jobs on absolute deadlines (1 Hz
housekeeping, TIMESYNC requests, live figures), the camera thread
(:mod:`companion.camera_worker`) whose detections are handed to the core on the loop, the
sd_notify watchdog fed only while healthy, and shutdown.
"""

from __future__ import annotations

import asyncio
import signal
import sys
import time
from typing import Any, Callable

from .config import CompanionConfig
from .control_clock import ControlLoop
from .link import LINK_HANDLERS, MAX_FUTURE_STAMP_S, STREAMS, Counters, RateMeter, StartupError, log
from .mavlink_codec import mavlink
from .sensor_mode import SENSOR_HANDLERS, SensorSide, sensor_streams
from .session import (MAV_CMD_USER_1, MAV_CMD_USER_2, MAV_RESULT_CANCELLED,
                      PRECISION_LAND_REQUIRED, SESSION_HANDLERS, LandingSession, default_core_factory,
                      lean_limit_reason, load_lander_cfg)

# What tests, tools and the CLI import from here (the daemon's public names live in link / session).
__all__ = ["Daemon", "StartupError", "Counters", "RateMeter", "STREAMS", "MAX_FUTURE_STAMP_S", "MAV_CMD_USER_1",
           "MAV_CMD_USER_2", "MAV_RESULT_CANCELLED", "PRECISION_LAND_REQUIRED", "default_camera_factory",
           "default_core_factory", "lean_limit_reason", "load_lander_cfg", "install_signal_handlers",
           "MIN_STEP_GAP_FRACTION"]

# Two control steps are never closer than this share of the control period (4 ms at 50 Hz): a
# frame's measurement steps the core at once unless a step ran just before; then it waits that long.
MIN_STEP_GAP_FRACTION = 0.2


def default_camera_factory(cfg: CompanionConfig, to_local: Callable[[float], float | None],
                           tracker: Any = None) -> tuple[Callable[[], Any], Callable[[], Any]] | None:
    """(open_source, make_tracker) for the configured camera, or None when there is none.

    ``tracker``: the one :func:`companion.preflight.prepare` already built (else built here)."""
    if cfg.camera.source.strip().lower() in ("", "none"):
        return None
    from . import vision_glue

    return vision_glue.camera_factory(cfg, to_local, tracker=tracker)


class Daemon(SensorSide, LandingSession):
    """The link side and the landing session of one companion, run by one asyncio loop
    (and, with ``mode: sensor``, the LANDING_TARGET sender of companion/sensor_mode.py)."""

    _handlers = {**LINK_HANDLERS, **SESSION_HANDLERS}
    _handlers_sensor = {**_handlers, **SENSOR_HANDLERS}

    def __init__(
        self,
        cfg: CompanionConfig,
        *,
        core_factory: Callable[[CompanionConfig, str], Any] = default_core_factory,
        camera_factory: Callable[..., Any] = default_camera_factory,
        clock: Callable[[], float] = time.monotonic,
        notifier: Any = None,
        signing_key: bytes | None = None,
    ) -> None:
        cfg = sensor_streams(cfg)
        self._init_link(cfg, clock, signing_key)
        self._init_session(core_factory)
        self._init_sensor()
        if self.sensor is not None:
            self._handlers = self._handlers_sensor
        self.camera_factory = camera_factory
        self.camera: Any = None
        self.camera_configured = cfg.camera.source.strip().lower() not in ("", "none")
        self.notifier = notifier
        self.watchdog: Any = None
        self._healthy = True
        self._loop: asyncio.AbstractEventLoop | None = None
        self._control: ControlLoop | None = None

    async def _every(self, period_s: float, fn: Callable[[float], None], *, track: bool = False) -> None:
        """Call ``fn(t)`` on absolute deadlines (no drift from the work's own duration)."""
        next_t = self.clock()
        while True:
            now = self.clock()
            if track:
                self._tick_late_s = now - next_t
            try:
                fn(now)
            except Exception:  # noqa: BLE001 - a periodic job must survive a bug in one run
                log.exception("periodic %s failed", getattr(fn, "__name__", fn))
            next_t += period_s
            now = self.clock()
            if next_t < now - period_s:  # fell far behind (suspend, debugger): do not burst
                next_t = now
            await asyncio.sleep(max(0.0, next_t - now))

    def _control_step(self, t: float, late_s: float, measured: bool) -> None:
        """One control step (:meth:`LandingSession.control_tick`), due on the tick or kicked by a frame."""
        self._tick_late_s = late_s
        try:
            if not self.landing and self.adapter is not None:
                self.adapter.follow_up(t)  # a hand-back's hold request, until the autopilot shows it
            self.control_tick(t)
        except Exception:  # noqa: BLE001 - the control loop must survive a bug in one step
            log.exception("control step failed")

    def _on_frame_result(self, result: Any) -> None:
        """On the loop: feed the frame's result to the core, then step it if it saw the pad."""
        self._on_detection(result)
        if self.landing and self._control is not None and type(result).__name__ == "PadObservation":
            self._control.kick()

    def _slow_tick(self, t: float) -> None:
        """1 Hz: heartbeat, streams, params, timesync, status line, record rotation."""
        self._heartbeat()
        if self.ap_seen_s is not None:
            self._check_streams(t)
            if self.adapter is not None and self.sensor is None:  # sensor mode changes no autopilot parameter
                self.adapter.prepare(t)
        refused = self.signing_refused()
        if refused != getattr(self, "_refused_said", refused) or (any(refused.values()) and not hasattr(self, "_refused_said")):
            log.warning("MAVLink signing: refused %s so far (unsigned / signed with another key / replayed)",
                        ", ".join(f"{n} {k}" for k, n in refused.items()))
        self._refused_said = refused
        self.save_signing_state()
        st = self.status_line(t)
        log.info("%s", st)
        if self.notifier is not None:
            self.notifier.status(st)
        if not self.landing and self.core is not None and t - self._core_created_s > self.cfg.record_idle_s:
            self._new_core_after_landing(t)
        if self.recorder is not None:
            ts = self.timesync.status()
            # lets tools put record times (companion clock) beside autopilot / sitl times
            self.recorder.event(t, "timesync", converged=ts.converged, offset_s=ts.offset_s if ts.samples else None,
                                drift_ppm=ts.drift_ppm, sigma_s=ts.sigma_s if ts.samples else None)
            self.recorder.tick(t)

    def signing_refused(self) -> dict[str, int]:
        """Frames refused by MAVLink signing on all links, by kind (mavlink_codec.REFUSED_KINDS)."""
        from .mavlink_codec import REFUSED_KINDS

        return {k: sum(ep.codec.stats.refused.get(k, 0) for ep in self.endpoints) for k in REFUSED_KINDS}

    def status_line(self, t: float) -> str:
        ts = self.timesync.status()
        cam = self.camera.stats if self.camera is not None else None
        ad = self.adapter
        parts = [
            f"ap={self.flavour or '?'}",
            f"mode={ad.mode_name(ad.custom_mode) if ad else '?'}",
            f"armed={int(ad.armed) if ad else 0}",
            f"landing={int(self.landing)}",
            f"phase={self.phase}",
            f"adapter={ad.state.value if ad else '-'}",
            f"tsync={'ok' if ts.converged else 'wait'}({ts.samples},{ts.sigma_s * 1e3:.2f}ms,{ts.drift_ppm:.0f}ppm)",
            f"att={self.rates.rates.get('ATTITUDE_QUATERNION', 0):.0f}Hz",
            "streams=" + (("low:" + ",".join(k for k, v in self.streams_ok.items() if not v))
                          if not all(self.streams_ok.values()) else ("ok" if self.streams_ok else "?")),
            f"cam={('%d/%d' % (cam.detections, cam.frames)) if cam else 'none'}"
            + (f"(old {cam.too_old})" if cam and cam.too_old else "")
            + (f"(frozen {getattr(cam, 'frozen', 0)})" if cam and getattr(cam, "frozen", 0) else "")
            + (f"(rej {cam.rejected_tags})" if cam and cam.rejected_tags else ""),
            f"sp={self.counters.setpoints}",
            f"rej={self.counters.rejected_samples}",
            f"future={self.counters.future_samples}",
            f"bad={sum(ep.codec.stats.bad_data for ep in self.endpoints)}",
            f"late={self.counters.late_ticks}/{self.counters.max_tick_late_ms:.0f}ms",
            f"skip={self.counters.skipped_ticks}",
        ]
        if self.counters.foreign_commands:
            parts.append(f"foreign={self.counters.foreign_commands}")
        refused = self.signing_refused()
        if any(refused.values()):  # commands refused by MAVLink signing, by kind
            parts.append("refused=" + ",".join(f"{k}:{n}" for k, n in refused.items()))
        if self.sensor is not None:
            parts.insert(4, f"sensor_lt={self.sensor.stats.sent}")
        return "status " + " ".join(parts)

    async def run(self, stop: asyncio.Event | None = None) -> None:
        self._loop = asyncio.get_running_loop()
        # The camera thread runs Python between the GIL-free detector calls; a 5 ms default switch
        # interval would let it hold the loop off for whole control periods.
        sys.setswitchinterval(0.001)
        stop = stop or asyncio.Event()
        await self.open_links()
        self._start_camera()
        if self.notifier is not None:
            from .sdnotify import WatchdogFeeder

            self.watchdog = WatchdogFeeder.from_env(self.notifier)
            self.notifier.ready("links up")
        period = 1.0 / self.cfg.control_hz
        self._control = ControlLoop(self.clock, period, MIN_STEP_GAP_FRACTION * period, self._control_step)
        tasks = [
            asyncio.ensure_future(self._control.run()),
            asyncio.ensure_future(self._every(1.0, self._slow_tick)),
            asyncio.ensure_future(self._every(1.0 / self.cfg.timesync.request_hz, self._timesync_tick)),
            asyncio.ensure_future(self._every(1.0 / self.cfg.status_hz, self._debug_tick)),
        ]
        self._heartbeat()
        try:
            await stop.wait()
        finally:
            for tk in tasks:
                tk.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            self.shutdown()

    def shutdown(self) -> None:
        t = self.clock()
        if self.landing and self.adapter is not None:
            # Leaving mid-landing: hand the vehicle to the autopilot's hold rather than let it time out.
            self.adapter.release(t, to_hold=True)
            self.statustext("precland: daemon stopping, autopilot hold", mavlink.MAV_SEVERITY_WARNING)
            self.landing = False
        if self.notifier is not None:
            self.notifier.stopping("stopping")
        if self.camera is not None:
            self.camera.stop()
        if self.recorder is not None:
            try:
                self.recorder.close(t, keep=self._core_flew)
            except Exception:  # noqa: BLE001
                pass
        try:
            self.save_signing_state(wait=True)
        except Exception:  # noqa: BLE001 - shutting down: the state is a nicety, the hand-back above is not
            log.exception("saving the signing state failed")
        for ep in self.endpoints:
            ep.close()

    def _start_camera(self) -> None:
        if not self.camera_configured:
            return
        from .camera_worker import CameraWorker

        made = self.camera_factory(self.cfg, self._to_local)
        if made is None:
            self.camera_configured = False
            return
        open_source, make_tracker = made
        loop = self._loop
        assert loop is not None

        def deliver(result: Any, frame: Any, t_done: float) -> None:
            loop.call_soon_threadsafe(self._on_frame_result, result)

        self.camera = CameraWorker(open_source, make_tracker, lambda: self.core, self.core_lock, deliver, clock=self.clock,
                                   max_age_s=self.cfg.camera.max_age_s)
        self.camera.start()



def install_signal_handlers(stop: asyncio.Event) -> None:
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            loop.add_signal_handler(sig, stop.set)
        except (NotImplementedError, RuntimeError):  # pragma: no cover - not on Linux
            pass

