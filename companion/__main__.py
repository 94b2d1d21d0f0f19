"""``python -m companion --config FILE`` (also the ``precland`` console script).

Exit status: 0 after SIGINT / SIGTERM, 2 for a bad configuration or key file
(one line naming the file and the key), 1 when a link cannot be opened.
Everything start-up loads (camera model, pad, lander config, key file, record
directory) is loaded by :func:`companion.preflight.prepare` before any link
is opened; ``--check`` runs the same and exits.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys

_EPILOG = """\
examples:
  python -m sitl --flavour px4 --scenario thesis &
  python -m companion --config config/sitl-px4.yaml
  scripts/gcs land            # or MAVProxy: long MAV_CMD_NAV_LAND 0 2 0 0 0 0 0  (target component 191)

GCS commands (COMMAND_LONG to component 191):
  MAV_CMD_NAV_LAND with param2=2   start a precision landing (MAV_CMD_USER_1 is an alias)
  MAV_CMD_USER_2                   abort: climb / hold, then hand back to the autopilot
  a mode change away from OFFBOARD / GUIDED_NOGPS also aborts (the pilot has control)

link URLs: udpin://0.0.0.0:14540  udpout://127.0.0.1:14550  tcpout://host:5760
           tcpin://0.0.0.0:5760  serial:///dev/ttyAMA0:921600
"""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="precland",
        description="precland companion daemon: lands a PX4 / ArduPilot quadrotor on a moving AprilTag pad.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--config", required=True, metavar="FILE", help="companion YAML (e.g. config/sitl-px4.yaml)")
    p.add_argument("--autopilot-url", metavar="URL", help="override links.autopilot")
    p.add_argument("--gcs-url", metavar="URL", help="override links.gcs (a direct GCS link)")
    p.add_argument("--camera", metavar="SOURCE", help="override camera.source (none | sitl://HOST:PORT | /dev/videoN | file)")
    p.add_argument("--record-dir", metavar="DIR", help="override record_dir (flight records; 'none' = no records)")
    p.add_argument("--check", action="store_true",
                   help="load and validate everything start-up loads (camera model, pad, lander, key, record dir) and exit")
    return p


def _setup_logging(level: str) -> None:
    logging.basicConfig(
        level=getattr(logging, level.upper(), logging.INFO),
        stream=sys.stderr,
        # key=value, one line per event: journald and grep both read it
        format="ts=%(asctime)s level=%(levelname)s logger=%(name)s msg=%(message)s",
    )


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from config.loader import ConfigError, exit_on_config_error

    from .config import load_companion_config, with_overrides
    from .preflight import prepare

    try:
        cfg = load_companion_config(args.config)
        cfg = with_overrides(
            cfg, autopilot_url=args.autopilot_url, gcs_url=args.gcs_url, camera=args.camera, record_dir=args.record_dir
        )
        # Everything start-up loads, loaded now: before any link is opened, and the same for --check.
        prep = prepare(cfg, args.config, create_record_dir=not args.check)
    except ConfigError as err:
        if not err.source:  # an override from the command line
            err = ConfigError(f"{args.config} (command line)", err.key, err.expected)
        exit_on_config_error(err)
    except ImportError as err:
        print(f"precland: landing core unavailable ({err})", file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # Ctrl-C while loading: no traceback
        return 130
    if args.check:
        print(f"{args.config}: ok")
        rec = (f"{prep.record_dir} (oldest deleted beyond {cfg.record_max_mb:g} MB or {cfg.record_max_count} records)"
               if prep.record_dir else "off (record_dir: null)")
        print(f"flight records: {rec}")
        for note in prep.notes:
            print(f"note: {note}")
        return 0
    _setup_logging(cfg.log_level)
    from .daemon import Daemon, StartupError, default_camera_factory, install_signal_handlers
    from .sdnotify import Notifier

    for note in prep.notes:
        logging.getLogger("precland.daemon").warning("%s", note)
    logging.getLogger("precland.daemon").info("flight records: %s", prep.record_dir or "off")

    def camera_factory(c, to_local):  # the tracker preflight built (and validated)
        return default_camera_factory(c, to_local, tracker=prep.tracker)

    async def _run() -> None:
        stop = asyncio.Event()
        install_signal_handlers(stop)
        d = Daemon(cfg, notifier=Notifier(), signing_key=prep.signing_key, camera_factory=camera_factory)
        await d.run(stop)

    try:
        asyncio.run(_run())
    except StartupError as err:
        print(f"precland: {err}", file=sys.stderr)
        return 1
    except ConfigError as err:  # a lander config problem found when the core is built
        exit_on_config_error(err)
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
