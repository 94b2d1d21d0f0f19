"""``python -m companion --config FILE`` (also the ``precland`` console script).

Exit status: 0 after SIGINT / SIGTERM, 2 for a bad configuration or key file
(one line naming the file and the key), 1 when a link cannot be opened.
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
    p.add_argument("--record-dir", metavar="DIR", help="override record_dir (flight records)")
    p.add_argument("--check", action="store_true", help="validate the config (and key file) and exit")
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

    try:
        cfg = load_companion_config(args.config)
        cfg = with_overrides(
            cfg, autopilot_url=args.autopilot_url, gcs_url=args.gcs_url, camera=args.camera, record_dir=args.record_dir
        )
        from .config import LinksConfig

        LinksConfig(cfg.links.autopilot, cfg.links.gcs)  # re-validate overridden URLs
    except ConfigError as err:
        if not err.source:
            err = ConfigError(f"{args.config} (command line)", err.key, err.expected)
        exit_on_config_error(err)
    key = None
    if cfg.signing_key:
        from .signing import SigningKeyError, load_key

        try:
            key = load_key(cfg.signing_key)
        except SigningKeyError as err:
            exit_on_config_error(ConfigError(args.config, "signing_key", str(err)))
    if not cfg.lander_inline:
        from .config import resolve_lander_path

        if not resolve_lander_path(cfg).exists():
            exit_on_config_error(ConfigError(args.config, "lander", f"no such lander config {cfg.lander!r}"))
    try:  # validate the landing core's config now, not at the first heartbeat
        from .daemon import load_lander_cfg

        load_lander_cfg(cfg, source=args.config)
    except ConfigError as err:
        exit_on_config_error(err)
    except ImportError as err:
        print(f"precland: landing core unavailable ({err})", file=sys.stderr)
        return 1
    if args.check:
        print(f"{args.config}: ok")
        return 0
    _setup_logging(cfg.log_level)
    from .daemon import Daemon, StartupError, install_signal_handlers
    from .sdnotify import Notifier

    async def _run() -> None:
        stop = asyncio.Event()
        install_signal_handlers(stop)
        d = Daemon(cfg, notifier=Notifier(), signing_key=key)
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
