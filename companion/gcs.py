"""A minimal ground station for precland: ``land``, ``abort``, ``status`` (``scripts/gcs``).

It speaks MAVLink 2 through the shared codec over UDP, like any GCS:

- ``udpin://0.0.0.0:14550`` (default) listens where the autopilot's GCS link
  sends (PX4 SITL, ``python -m sitl``, a telemetry radio bridge) and replies
  to whoever spoke last;
- ``udpout://HOST:PORT`` sends to a fixed address (our own heartbeat at 1 Hz
  announces us, so the far side learns where to answer).
  mavutil-style ``udpin:HOST:PORT`` / ``udpout:HOST:PORT`` / ``udp:...`` work too.

Commands go to the companion (target system = the autopilot's system id,
default 1; target component 191) as COMMAND_LONG, following the MAVLink
command protocol: resent with ``confirmation`` incremented when no
COMMAND_ACK arrives within ``--ack-timeout``; IN_PROGRESS stops the resends.

- ``land``:  MAV_CMD_NAV_LAND with param2 = 2 ("precision landing required");
- ``abort``: MAV_CMD_USER_2;
- ``status``: prints the vehicle's heartbeats (flight mode by name), the companion's STATUSTEXT
  and, every second, its status line (phase, time in phase, height above the pad, horizontal
  error, estimator health, reason: the fixed set of companion/status_wire.py).

``land --wait`` prints that status line at least every 2 s until the final ACK.  When nothing
answers it says what it heard (the companion's 1:191 heartbeat or not, signed or not) and
whether MAVLink signing is the likely cause.  ``udpin`` binds its port exclusively (no
SO_REUSEADDR): a second ``scripts/gcs`` (or QGC, MAVProxy) on the same port fails with a clear
message instead of the two silently sharing, and missing, the vehicle's datagrams.

Exit codes: 0 accepted (ACCEPTED or IN_PROGRESS) / companion seen;
1 refused (DENIED, FAILED, UNSUPPORTED, ...; the reason the companion sent as
STATUSTEXT is printed); 3 timeout (no vehicle, no answer); 2 bad usage.
``land --wait S`` follows the long-running landing command to its final ACK
(ACCEPTED on touchdown -> 0, FAILED / CANCELLED -> 1, none in S s -> 3).
"""

from __future__ import annotations

import argparse
import errno
import math
import socket
import sys
import time
from dataclasses import dataclass, field
from typing import Callable, TextIO

from companion.mav_names import mode_name, result_name
from companion.mavlink_codec import MavCodec, MAVLinkMessage, mavlink
from companion.status_wire import StatusView

EXIT_OK, EXIT_REFUSED, EXIT_USAGE, EXIT_TIMEOUT = 0, 1, 2, 3
COMPANION_COMPID = 191
PROGRESS_PERIOD_S = 2.0  # land --wait: a status line at least this often
STATUS_PERIOD_S = 1.0  # status: a status line this often

__all__ = ["GcsClient", "UdpLink", "main", "parse_udp_url", "result_name"]


_ARMED = 0x80  # MAV_MODE_FLAG_SAFETY_ARMED


def _autopilot_name(ap: int) -> str:
    return {3: "ArduPilot", 12: "PX4"}.get(int(ap), "component")


def _mav_state_name(state: int) -> str:
    e = mavlink.enums["MAV_STATE"].get(int(state))
    return e.name.replace("MAV_STATE_", "") if e is not None else str(state)


def _mav_type_name(t: int) -> str:
    e = mavlink.enums["MAV_TYPE"].get(int(t))
    return e.name.replace("MAV_TYPE_", "") if e is not None else str(t)


# ------------------------------------------------------------------ link
@dataclass(frozen=True)
class UdpUrl:
    mode: str  # "in" or "out"
    host: str
    port: int


def parse_udp_url(url: str) -> UdpUrl:
    """``udpin://H:P``, ``udpout://H:P``, ``udp://H:P`` (= udpin) and mavutil's ``udpin:H:P`` forms."""
    u = url.strip()
    scheme, sep, rest = u.partition("://")
    if not sep:
        scheme, sep, rest = u.partition(":")
    if not sep:
        raise ValueError(f"expected a URL like udpin://0.0.0.0:14550 or udpout://127.0.0.1:14550, got {url!r}")
    scheme = scheme.lower()
    if scheme in ("udpin", "udp"):
        mode = "in"
    elif scheme == "udpout":
        mode = "out"
    else:
        raise ValueError(f"unsupported link scheme {scheme!r} in {url!r} (scripts/gcs speaks udpin / udpout)")
    host, sep, port_s = rest.rpartition(":")
    if not sep or not port_s.isdigit() or not 0 < int(port_s) < 65536:
        raise ValueError(f"missing or bad :port in {url!r}")
    host = host.strip("[]") or ("0.0.0.0" if mode == "in" else "")
    if not host:
        raise ValueError(f"udpout needs a host in {url!r}")
    return UdpUrl(mode, host, int(port_s))


class PortInUse(OSError):
    """``udpin`` could not bind: the port is taken (the message says by whom it may be and what to do)."""


def signed_on_wire(m: MAVLinkMessage) -> bool:
    """Whether the datagram carried a MAVLink 2 signature (incompat flag 0x01), checked or not."""
    buf = m.get_msgbuf()
    return len(buf) > 2 and buf[0] == 0xFD and bool(buf[2] & 0x01)


class UdpLink:
    """A blocking UDP MAVLink link with a receive timeout; no threads."""

    def __init__(self, url: str, codec: MavCodec) -> None:
        self.url = parse_udp_url(url)
        self.codec = codec
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.peer: tuple[str, int] | None = None
        if self.url.mode == "in":
            # No SO_REUSEADDR: with it, Linux lets a second listener bind the same UDP port and the
            # vehicle's datagrams then go to one of the two only; each silently misses messages.
            try:
                self.sock.bind((self.url.host, self.url.port))
            except OSError as err:
                self.sock.close()
                if err.errno == errno.EADDRINUSE:
                    raise PortInUse(
                        f"UDP port {self.url.port} is already bound by another program (another scripts/gcs, "
                        f"QGroundControl, MAVProxy ...): two listeners on one port each miss messages. Close it, or "
                        f"listen elsewhere (--url udpin://0.0.0.0:PORT, with the vehicle's GCS link sent to PORT)"
                    ) from None
                raise
        else:
            self.sock.bind(("0.0.0.0", 0))
            self.peer = (socket.gethostbyname(self.url.host), self.url.port)

    def send(self, msg: MAVLinkMessage) -> bool:
        if self.peer is None:
            return False  # udpin: nobody has spoken yet, nowhere to answer
        try:
            self.sock.sendto(self.codec.encode(msg), self.peer)
        except OSError:
            return False
        return True

    def recv(self, timeout_s: float) -> list[MAVLinkMessage]:
        self.sock.settimeout(max(1e-3, timeout_s))
        try:
            data, addr = self.sock.recvfrom(65535)
        except (socket.timeout, BlockingIOError):
            return []
        except OSError:  # e.g. ICMP port unreachable on udpout before the far side is up
            return []
        if self.url.mode == "in":
            self.peer = addr
        return self.codec.decode_datagram(data)

    def close(self) -> None:
        self.sock.close()


# ------------------------------------------------------------------ client
@dataclass
class CommandOutcome:
    code: int
    result: int | None = None
    progress: int | None = None
    texts: list[str] = field(default_factory=list)


class GcsClient:
    """Talks to one vehicle (autopilot ``target_system``) and its companion (``target_component``)."""

    def __init__(
        self,
        link: UdpLink,
        *,
        target_system: int = 1,
        target_component: int = COMPANION_COMPID,
        out: TextIO = sys.stdout,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.link = link
        self.target_system = target_system
        self.target_component = target_component
        self.out = out
        self.clock = clock
        self._last_hb_s = -math.inf
        self.seen: dict[tuple[int, int], MAVLinkMessage] = {}  # last HEARTBEAT per (sys, comp)
        self.signed: dict[tuple[int, int], bool] = {}  # per source: its last message was signed on the wire
        self.sig_ok: dict[tuple[int, int], bool] = {}  # ... and the signature matched our key
        self.status_view = StatusView()
        self.we_sign = link.codec.mav.signing.secret_key is not None if hasattr(link, "codec") else False
        self._chunks: dict[tuple[tuple[int, int], int], str] = {}

    def _print(self, text: str) -> None:
        print(text, file=self.out, flush=True)

    def _heartbeat(self) -> None:
        now = self.clock()
        if now - self._last_hb_s >= 1.0:
            hb = mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE, 3
            )
            if self.link.send(hb):
                self._last_hb_s = now

    def pump(self, timeout_s: float) -> list[MAVLinkMessage]:
        """Receive for up to ``timeout_s`` (one datagram), keep our heartbeat going, note what is seen."""
        self._heartbeat()
        msgs = self.link.recv(timeout_s)
        now = self.clock()
        for m in msgs:
            key = (m.get_srcSystem(), m.get_srcComponent())
            t = m.get_type()
            self.signed[key] = signed_on_wire(m)
            self.sig_ok[key] = bool(getattr(m, "_signed", False))
            if t == "HEARTBEAT":
                prev = self.seen.get(key)
                changed = prev is None or (prev.system_status, prev.base_mode & _ARMED, prev.custom_mode) != (
                    m.system_status, m.base_mode & _ARMED, m.custom_mode)
                if changed and key[0] == self.target_system:  # our vehicle only; others are noted, not printed
                    self._print(self._heartbeat_line(key, m))
                self.seen[key] = m
            elif t == "NAMED_VALUE_FLOAT" and key == (self.target_system, self.target_component):
                self.status_view.on_message(m, now)
        return msgs

    def _heartbeat_line(self, key: tuple[int, int], m: MAVLinkMessage) -> str:
        """``heartbeat 1:1 PX4 QUADROTOR STANDBY disarmed, mode AUTO.LOITER``."""
        who = "companion" if key[1] == self.target_component else _autopilot_name(m.autopilot)
        line = f"heartbeat {key[0]}:{key[1]} {who} {_mav_type_name(m.type)} {_mav_state_name(m.system_status)}"
        mode = mode_name(int(m.autopilot), int(m.custom_mode))
        if mode is not None:
            line += f" {'armed' if m.base_mode & _ARMED else 'disarmed'}, mode {mode}"
        return line

    def diagnose_silence(self) -> str:
        """Why the companion may not be answering, from what was heard (printed when nothing answers)."""
        comp = (self.target_system, self.target_component)
        ts, tc = comp
        heard = sorted(self.seen)
        if comp not in self.seen:
            if not heard:
                return (f"nothing heard at all on {self._url_text()}: is the vehicle's GCS link sent here "
                        f"(port, address), and is the vehicle on?")
            others = ", ".join(f"{s}:{c}" for s, c in heard)
            sysids = sorted({s for s, _ in heard})
            hint = (f"; the vehicle may be system {sysids[0]} (--target-system {sysids[0]})"
                    if ts not in sysids and len(sysids) == 1 else "")
            return (f"no heartbeat from the companion {ts}:{tc} was seen (heard {others}): is the companion running, "
                    f"and does the autopilot route its messages to this link?{hint}")
        if self.signed.get(comp) and not self.we_sign:
            return (f"the companion {ts}:{tc} was heard, and it signs its messages (MAVLink 2 signing): it ignores "
                    f"unsigned commands. Give its key: --signing-key FILE")
        if self.signed.get(comp) and self.we_sign and not self.sig_ok.get(comp):
            return (f"the companion {ts}:{tc} was heard, but its signatures do not match --signing-key: "
                    f"a different key; it ignores our commands")
        return (f"the companion {ts}:{tc} was heard ({'signed' if self.signed.get(comp) else 'unsigned'}) but did not "
                f"answer: check the link's return path (udpout to the right address?)")

    def _url_text(self) -> str:
        u = getattr(self.link, "url", None)
        return f"udp{u.mode}://{u.host}:{u.port}" if u is not None else "the link"

    def _statustext(self, m: MAVLinkMessage) -> str | None:
        """The printable line for a STATUSTEXT, or None while a chunked (MAVLink 2 ``id``) text is incomplete."""
        text = m.text if isinstance(m.text, str) else m.text.decode(errors="replace")
        text = text.rstrip(chr(0))
        src = (m.get_srcSystem(), m.get_srcComponent())
        text_id = int(getattr(m, "id", 0) or 0)
        if text_id:
            key = (src, text_id)
            self._chunks[key] = self._chunks.get(key, "") + text
            if len(text) >= 50:  # a full 50-char chunk: more may follow
                return None
            text = self._chunks.pop(key)
        if src == (self.target_system, self.target_component) and self.status_view.on_text(text):
            return None  # the companion's periodic "precland status: ..." goes into the status line
        sev = mavlink.enums["MAV_SEVERITY"].get(int(m.severity))
        sev_name = sev.name.replace("MAV_SEVERITY_", "") if sev is not None else str(m.severity)
        return f"[{src[0]}:{src[1]} {sev_name}] {text}"

    def wait_vehicle(self, timeout_s: float) -> bool:
        """Until a heartbeat from the target system (any component) or the companion is seen."""
        end = self.clock() + timeout_s
        while self.clock() < end:
            self.pump(min(0.2, max(0.0, end - self.clock())))
            if any(s == self.target_system for s, _ in self.seen):
                return True
        return False

    def command(
        self,
        command: int,
        params: tuple[float, ...],
        *,
        ack_timeout_s: float = 1.0,
        retries: int = 3,
        linger_s: float = 0.3,
        wait_final_s: float = 0.0,
    ) -> CommandOutcome:
        """Send COMMAND_LONG and wait for its COMMAND_ACK from the companion (command protocol).

        IN_PROGRESS stops the resends.  With ``wait_final_s`` > 0 it then keeps
        listening (progress and STATUSTEXT printed) for the final ACK of a
        long-running command: ACCEPTED -> exit 0; FAILED / CANCELLED / ... -> 1;
        none within ``wait_final_s`` -> 3.  Without it, IN_PROGRESS is success.
        """
        p = list(params) + [0.0] * (7 - len(params))
        outcome = CommandOutcome(EXIT_TIMEOUT)
        for confirmation in range(retries + 1):
            self.link.send(
                mavlink.MAVLink_command_long_message(
                    self.target_system, self.target_component, command, min(confirmation, 255), *p
                )
            )
            ack = self._wait_ack(command, outcome, ack_timeout_s)
            if ack is None:
                continue
            if ack.result == mavlink.MAV_RESULT_IN_PROGRESS:
                if wait_final_s <= 0:
                    outcome.code = EXIT_OK
                    self._linger(outcome, linger_s)
                    return outcome
                end = self.clock() + wait_final_s
                while self.clock() < end:
                    ack = self._wait_ack(command, outcome, end - self.clock(), progress=True)
                    if ack is not None and ack.result != mavlink.MAV_RESULT_IN_PROGRESS:
                        break
                else:
                    self._print(f"no final COMMAND_ACK for {_cmd_name(command)} within {wait_final_s:g} s")
                    outcome.code = EXIT_TIMEOUT
                    return outcome
                if ack is None:
                    outcome.code = EXIT_TIMEOUT
                    return outcome
            outcome.code = EXIT_OK if ack.result == mavlink.MAV_RESULT_ACCEPTED else EXIT_REFUSED
            self._linger(outcome, linger_s)
            return outcome
        self._print(
            f"no COMMAND_ACK for {_cmd_name(command)} from {self.target_system}:{self.target_component} "
            f"after {retries + 1} tries: {self.diagnose_silence()}"
        )
        return outcome

    def _wait_ack(self, command: int, outcome: CommandOutcome, timeout_s: float,
                  progress: bool = False) -> MAVLinkMessage | None:
        """The next COMMAND_ACK for ``command`` from the target within ``timeout_s`` (printing what comes).

        ``progress``: also print the companion's status line every PROGRESS_PERIOD_S (a landing
        is quiet for tens of seconds between phase changes)."""
        end = self.clock() + max(0.0, timeout_s)
        last_progress = self.clock()
        while self.clock() < end:
            if progress and self.clock() - last_progress >= PROGRESS_PERIOD_S:
                last_progress = self.clock()
                line = self.status_view.line()
                self._print(f"progress: {line}" if line else "progress: no status from the companion yet")
            for m in self.pump(min(0.1, max(0.0, end - self.clock()))):
                t = m.get_type()
                if t == "STATUSTEXT" and m.get_srcComponent() == self.target_component:
                    line = self._statustext(m)
                    if line is not None:
                        outcome.texts.append(line)
                        self._print(line)
                elif t == "COMMAND_ACK" and m.command == command and self._from_target(m):
                    outcome.result = int(m.result)
                    outcome.progress = int(getattr(m, "progress", 0))
                    extra = f" progress {outcome.progress}%" if m.result == mavlink.MAV_RESULT_IN_PROGRESS else ""
                    self._print(f"COMMAND_ACK {_cmd_name(command)}: {result_name(m.result)}{extra}")
                    return m
        return None

    def _linger(self, outcome: CommandOutcome, linger_s: float) -> None:
        # The reason of a DENIED may come as STATUSTEXT just after the ACK: catch it.
        end = self.clock() + linger_s
        while self.clock() < end:
            for m in self.pump(min(0.05, max(0.0, end - self.clock()))):
                if m.get_type() == "STATUSTEXT" and m.get_srcComponent() == self.target_component:
                    line = self._statustext(m)
                    if line is not None:
                        outcome.texts.append(line)
                        self._print(line)

    def _from_target(self, m: MAVLinkMessage) -> bool:
        return m.get_srcSystem() == self.target_system and m.get_srcComponent() == self.target_component

    def status(self, duration_s: float) -> int:
        """Print what the vehicle and companion say for ``duration_s`` (0 = until Ctrl-C)."""
        end = math.inf if duration_s <= 0 else self.clock() + duration_s
        last_print = -math.inf
        printed_any = False
        try:
            while self.clock() < end:
                for m in self.pump(min(0.2, max(0.0, end - self.clock()))):
                    if m.get_type() == "STATUSTEXT" and m.get_srcSystem() == self.target_system:
                        line = self._statustext(m)
                        if line is not None:
                            self._print(line)
                now = self.clock()
                line = self.status_view.line()
                if line and now - last_print >= STATUS_PERIOD_S:
                    last_print = now
                    printed_any = True
                    self._print(f"status: {line}")
        except KeyboardInterrupt:
            pass
        if not printed_any and (line := self.status_view.line()):
            self._print(f"status: {line}")  # a short window: what arrived, once
        if (self.target_system, self.target_component) in self.seen:
            return EXIT_OK
        self._print(f"no heartbeat from companion {self.target_system}:{self.target_component}: {self.diagnose_silence()}")
        return EXIT_TIMEOUT


def _cmd_name(command: int) -> str:
    e = mavlink.enums["MAV_CMD"].get(int(command))
    return e.name if e is not None else str(command)


# ------------------------------------------------------------------ CLI
def _add_common(ap: argparse.ArgumentParser, suppress: bool) -> None:
    # The link options work before or after the action (``gcs --url U land`` == ``gcs land --url U``).
    def d(v):  # noqa: ANN001, ANN202
        return argparse.SUPPRESS if suppress else v

    ap.add_argument("--url", default=d("udpin://0.0.0.0:14550"),
                    help="vehicle link: udpin://HOST:PORT (listen, default udpin://0.0.0.0:14550) or udpout://HOST:PORT")
    ap.add_argument("--target-system", type=int, default=d(1), help="autopilot system id (default 1)")
    ap.add_argument("--target-component", type=int, default=d(COMPANION_COMPID),
                    help=f"companion component id (default {COMPANION_COMPID})")
    ap.add_argument("--sysid", type=int, default=d(255), help="our system id (default 255)")
    ap.add_argument("--compid", type=int, default=d(mavlink.MAV_COMP_ID_MISSIONPLANNER),
                    help="our component id (default 190)")
    ap.add_argument("--signing-key", metavar="FILE", default=d(None),
                    help="MAVLink 2 signing key file (mode 0600): sign what we send")
    ap.add_argument("--timeout", type=float, default=d(10.0), help="seconds to wait for the vehicle (default 10)")
    ap.add_argument("--ack-timeout", type=float, default=d(1.0), help="seconds per try for COMMAND_ACK (default 1)")
    ap.add_argument("--retries", type=int, default=d(3), help="resends without an ACK (default 3)")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="scripts/gcs",
        description=(
            "Command a precland companion over MAVLink 2: start a precision landing, abort it, "
            "or watch its status. Exit 0 = accepted, 1 = refused (reason printed), 3 = no answer."
        ),
        epilog=(
            "examples:\n"
            "  scripts/gcs land                          # listen on udp 14550 (sitl / PX4 SITL GCS link)\n"
            "  scripts/gcs --url udpout:192.168.1.10:14550 abort\n"
            "  scripts/gcs status --duration 0           # until Ctrl-C\n"
            "  scripts/gcs land --wait 300               # follow the landing to touchdown, a status line every 2 s\n"
            "  scripts/gcs --signing-key ~/.precland/key land\n"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_common(ap, suppress=False)
    sub = ap.add_subparsers(dest="action", required=True, metavar="{land,abort,status}")
    common = argparse.ArgumentParser(add_help=False)
    _add_common(common, suppress=True)
    ld = sub.add_parser("land", parents=[common], help="start a precision landing (MAV_CMD_NAV_LAND, param2 = 2)")
    ld.add_argument("--wait", type=float, default=0.0, metavar="S",
                    help="after IN_PROGRESS, wait up to S seconds for the final ACK (ACCEPTED on touchdown)")
    sub.add_parser("abort", parents=[common], help="abort the landing (MAV_CMD_USER_2): climb / hold, hand back")
    st = sub.add_parser("status", parents=[common],
                        help="print the vehicle's heartbeats (mode names), the companion's messages and its status line")
    st.add_argument("--duration", type=float, default=5.0, help="seconds to listen, 0 = until Ctrl-C (default 5)")
    return ap


def main(argv: list[str] | None = None, out: TextIO = sys.stdout) -> int:
    args = build_parser().parse_args(argv)
    key = None
    if args.signing_key:
        from companion.signing import SigningKeyError, load_key

        try:
            key = load_key(args.signing_key)
        except SigningKeyError as err:
            print(f"gcs: {err}", file=sys.stderr)
            return EXIT_USAGE
    # A GCS hears the autopilot too, which may not sign: accept unsigned incoming, sign outgoing.
    codec = MavCodec(args.sysid, args.compid, signing_key=key, accept_unsigned=lambda _mid: True)
    if key is not None:
        from companion.signing import harden_signature_check

        harden_signature_check(codec.mav)
    try:
        link = UdpLink(args.url, codec)
    except (ValueError, OSError) as err:
        print(f"gcs: cannot open {args.url}: {err}", file=sys.stderr)
        return EXIT_USAGE
    client = GcsClient(link, target_system=args.target_system, target_component=args.target_component, out=out)
    try:
        if args.action == "status":
            return client.status(args.duration)
        if not client.wait_vehicle(args.timeout):
            print(f"no heartbeat from system {args.target_system} on {args.url} within {args.timeout:g} s: "
                  f"{client.diagnose_silence()}", file=out)
            return EXIT_TIMEOUT
        if args.action == "land":
            cmd, params = mavlink.MAV_CMD_NAV_LAND, (0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        else:
            cmd, params = mavlink.MAV_CMD_USER_2, ()
        res = client.command(cmd, params, ack_timeout_s=args.ack_timeout, retries=args.retries,
                             wait_final_s=getattr(args, "wait", 0.0))
        return res.code
    finally:
        link.close()


if __name__ == "__main__":
    raise SystemExit(main())
