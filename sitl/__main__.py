"""``python -m sitl``: the simulated autopilot + world, in real time, on MAVLink 2 / UDP.

    python -m sitl --flavour px4|ardupilot --scenario NAME|PATH --seed N

Links as PX4 SITL: the offboard-API link sends to 127.0.0.1:14540 (MAVSDK
``udpin://0.0.0.0:14540``), the GCS link to 127.0.0.1:14550 (QGroundControl,
MAVProxy); both answer whoever talks to them.  A status line each second on
stderr; console commands on stdin (``mode loiter``, ``arm``, ``disarm``,
``takeoff 5``, ``land``, ``rc_loss rtl``, ``status``, ``modes``); on touchdown after a flight one line
``TOUCHDOWN {json}`` on stdout.  SIGINT / SIGTERM exit cleanly (status 0).

Extensions (the camera renderer): if a module ``sitl.camera.cli`` exists and
defines ``add_arguments(parser)`` and ``install(sim, args)``, they are called to add
flags and to register step hooks / servers on the :class:`sitl.realtime.RealtimeSim`;
``install`` may return a callable run at exit (to close servers).
"""

from __future__ import annotations

import argparse
import asyncio
import importlib
import sys
from typing import Any

from config.loader import ConfigError, exit_on_config_error


def _scenario_names() -> list[str]:
    try:
        from sitl.scenario import list_scenarios

        return list_scenarios()
    except Exception:  # noqa: BLE001 - --help must work even if a scenario file is broken
        return []


def _extension() -> Any | None:
    try:
        return importlib.import_module("sitl.camera.cli")
    except ModuleNotFoundError as err:
        if err.name in ("sitl.camera.cli", "sitl.camera"):
            return None
        raise


def build_parser() -> argparse.ArgumentParser:
    names = _scenario_names()
    p = argparse.ArgumentParser(
        prog="python -m sitl",
        description="Simulated PX4-like / ArduPilot-like quadrotor autopilot and world on MAVLink 2 (UDP).",
        epilog="scenarios: " + (", ".join(names) if names else "(none found)")
        + ".  Console on stdin: mode NAME | arm | disarm [force] | takeoff [ALT] | land | rc_loss [rtl|land] | status | modes",
    )
    p.add_argument("--flavour", choices=("px4", "ardupilot"), default="px4", help="autopilot flavour (default px4)")
    p.add_argument("--scenario", default="thesis",
                   help="scenario name (" + ", ".join(names) + ") or a YAML path (default thesis)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--autopilot-config", default=None, metavar="NAME|PATH",
                   help="autopilot parameters YAML (default config/autopilot/<flavour>.yaml)")
    p.add_argument("--bind", default="127.0.0.1", help="local address both links bind to (default 127.0.0.1)")
    p.add_argument("--remote-host", default="127.0.0.1", help="where the links send before anyone talks (default 127.0.0.1)")
    p.add_argument("--api-port", type=int, default=14540, help="offboard-API link remote port (default 14540)")
    p.add_argument("--gcs-port", type=int, default=14550, help="GCS link remote port (default 14550)")
    p.add_argument("--api-local-port", type=int, default=14580, help="API link local port, 0 = any (default 14580)")
    p.add_argument("--gcs-local-port", type=int, default=18570, help="GCS link local port, 0 = any (default 18570)")
    p.add_argument("--step-hz", type=float, default=None, help="simulation step rate (default: the control rate)")
    p.add_argument("--speed", type=float, default=1.0, help="simulated seconds per wall second (default 1.0)")
    p.add_argument("--duration", type=float, default=0.0, help="stop after this many simulated seconds (0 = run until signalled)")
    p.add_argument("--truth-log", default=None, metavar="PATH", help="write ground truth (JSON lines) to PATH")
    p.add_argument("--truth-log-hz", type=float, default=50.0, help="ground-truth log rate (default 50 Hz)")
    p.add_argument("--no-console", action="store_true", help="do not read console commands from stdin")
    p.add_argument("--quiet", action="store_true", help="no status line each second")
    ext = _extension()
    if ext is not None and hasattr(ext, "add_arguments"):
        ext.add_arguments(p)
    return p


def _port(v: int, flag: str) -> int:
    if not (0 <= v <= 65535):
        print(f"sitl: {flag} must be 0..65535, got {v}", file=sys.stderr)
        raise SystemExit(2)
    return v


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    for flag in ("api_port", "gcs_port", "api_local_port", "gcs_local_port"):
        _port(getattr(args, flag), "--" + flag.replace("_", "-"))
    # imports after argument parsing so that --help is fast
    from sitl.autopilot import Autopilot
    from sitl.autopilot.params import default_params, load_autopilot_params
    from sitl.realtime import LinkConfig, RealtimeSim
    from sitl.scenario import load_scenario
    from sitl.world import World

    try:
        scenario = load_scenario(args.scenario)
        params = load_autopilot_params(args.autopilot_config) if args.autopilot_config else default_params(args.flavour)
    except ConfigError as err:
        exit_on_config_error(err)
    if params.flavour != args.flavour:
        print(f"sitl: {args.autopilot_config}: flavour is {params.flavour!r} but --flavour is {args.flavour!r}",
              file=sys.stderr)
        return 2
    world = World(scenario, args.seed)
    if args.truth_log:
        world.start_truth_log(args.truth_log, args.truth_log_hz)
    ap = Autopilot(world, args.flavour, params)
    links = [
        LinkConfig("api", args.api_local_port, args.remote_host, args.api_port),
        LinkConfig("gcs", args.gcs_local_port, args.remote_host, args.gcs_port),
    ]
    try:
        sim = RealtimeSim(
            ap, links, bind_host=args.bind, step_hz=args.step_hz or params.control_rate_hz, speed=args.speed,
            duration_s=args.duration, status_interval_s=0.0 if args.quiet else 1.0,
            console_in=None if args.no_console else sys.stdin,
        )
    except ValueError as err:
        print(f"sitl: {err}", file=sys.stderr)
        return 2
    cleanup = None
    ext = _extension()
    if ext is not None and hasattr(ext, "install"):
        try:
            cleanup = ext.install(sim, args)
        except OSError as err:  # e.g. the camera port in use
            print(f"sitl: {ext.__name__}: {err}", file=sys.stderr)
            return 1
    try:
        asyncio.run(sim.run())
    except OSError as err:  # e.g. a port in use
        print(f"sitl: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        pass
    finally:
        if callable(cleanup):
            cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
