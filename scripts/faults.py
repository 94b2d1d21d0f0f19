#!/usr/bin/env python3
"""The fault matrix (issue 13): each fault as a real-time end-to-end landing, one table.

Each case is one world of separate processes on loopback, as a user runs them (companion.procs):
``python -m sitl`` (the autopilot flavour, its world and camera), ``python -m companion`` with a
flight record, and ``scripts/gcs land``.  Link faults go through a UDP proxy of this script's own
between sitl's offboard link and the daemon (scripts/fault_proxy.py), camera faults through a
frame-aware TCP proxy on the camera stream, the daemon's wall clock through
scripts/fake_clock/sitecustomize.py (that process only), signing through a fresh key in a copy of
the sitl preset, a decoy pad through a sitl scenario (e2e_arc_decoy).  Random faults act from the accepted land command to
the end; timed ones ("mid-descent") start when the daemon announces DESCENT.  Randomness is from
a numpy Generator seeded per case.

Outcome of a case:
  landed    the daemon ended "landed ..." and sitl's TOUCHDOWN is on the pad, error < 0.5 m,
            |vz| < 1.5 m/s, tilt < 20 deg
  held      the daemon ended the landing with a reason (STATUSTEXT) and handed back to the
            autopilot's hold; no hard / off-pad touchdown
            (or, for a hand-over case: the autopilot took the vehicle - a pilot's switch, its failsafe,
            its reboot - and the daemon ended with the reason and sent no setpoint and no mode
            request after the autopilot's heartbeat showed the new mode; a touchdown after that is
            the autopilot's own landing, judged soft only)
  UNSAFE    anything else: a touchdown off the pad or hard, the daemon dead, no end in time,
            "landed" without a good touchdown
``stall_ms`` (summary.json, and in the table when it reaches STALL_MS): the longest time one of the
real-time actors did not run (the daemon's longest setpoint gap in its record, the proxy's longest
loop pass, sitl's most behind the wall clock).  At 0.3 s any landing can end "attitude stale", at
1 s the autopilot's offboard-loss failsafe takes it: such a row was decided by the machine.
``safe`` = landed or held.  ``record_complete``: the landing's flight record is readable, has its
``landing_end`` and ``scripts/replay`` reproduces its setpoints (exit 0).  A record the fault itself
cuts short (companion_sigkill, record_disk_full) is not complete by that rule; its ``replay`` field
says whether what was written is readable and replays up to its last line.

Usage: scripts/faults.py [--cases a,b] [--flavours px4,ardupilot] [--out docs/faults] [--json]
Writes OUT/summary.json (rows: case, flavour, expected, outcome, safe, record_complete, ...) and
OUT/report.md; with --json ends with one line
{"cases": N, "safe": M, "landed": L, "unsafe": [names], "records_complete": K}.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import zlib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

import numpy as np  # noqa: E402

from companion import procs  # noqa: E402
import fault_proxy  # noqa: E402
from fault_proxy import HEARTBEAT_ID, GLOBAL_POSITION_INT_ID, CameraFault, CameraFaultProxy, LinkFault, UdpFaultProxy  # noqa: E402

SCENARIO = "e2e_arc"
LAND_TIMEOUT_S = 150.0


@dataclass(frozen=True)
class Case:
    name: str
    what: str
    expected: str  # "landed", "held", "landed or held"
    link: LinkFault = field(default_factory=LinkFault)
    camera: CameraFault | None = None
    flavours: tuple[str, ...] = ("px4", "ardupilot")
    # What the driver itself does at the trigger (mid-descent), besides the proxies:
    #   "sitl:LINE"     a line to sitl's console (a pilot's mode switch, the RC failsafe)
    #   "kill_restart"  SIGKILL the daemon, start it again as systemd would (Restart=on-failure)
    #   "disk_full"     the flight record's files may not grow any more (RLIMIT_FSIZE: EFBIG)
    #   "clock_step"    the daemon's wall clock stepped +1 h, then -2 h 3 s later (scripts/fake_clock:
    #                   time.time() & co. of that process only; its monotonic clock runs on)
    action: str = ""
    # The autopilot takes the vehicle (pilot / failsafe): once its heartbeat shows the new mode the
    # daemon must send no setpoint and no mode request; a touchdown after that is the autopilot's
    # own landing (judged soft, not on the pad).
    handover: bool = False
    # MAVLink signing on (a key for the daemon and the GCS): commands unsigned, signed with another
    # key and replayed are sent before the landing and at the trigger (see SIGNING_BAD_N)
    signing: bool = False
    # the daemon also listens on a direct GCS link (links.gcs, udpin): fuzz_all_ports fuzzes it too
    gcs_link: bool = False
    scenario: str = SCENARIO  # sitl's world (second_pad: e2e_arc with a decoy pad beside the real one)


CASES: tuple[Case, ...] = (
    Case("loss_10", "random loss 10 % both ways", "landed", LinkFault(loss=0.10)),
    Case("loss_30", "random loss 30 % both ways", "landed or held", LinkFault(loss=0.30)),
    Case("burst_0.5s", "total loss 0.5 s mid-descent", "landed or held", LinkFault(burst_s=0.5)),
    Case("burst_2s", "total loss 2 s mid-descent", "held", LinkFault(burst_s=2.0)),
    Case("dup_reorder", "10 % duplicated, 10 % reordered", "landed", LinkFault(dup=0.10, reorder=0.10)),
    Case("delay_50ms", "50 +- 30 ms added delay both ways", "landed or held", LinkFault(delay_s=0.05, jitter_s=0.03)),
    Case("corrupt", "5 % of datagrams with 1-3 bytes changed", "landed", LinkFault(corrupt=0.05)),
    Case("fuzz", "random / mutated datagrams into the daemon's port (--fuzz-n)", "landed", LinkFault(fuzz_n=20000)),
    Case("heartbeat_1s", "autopilot HEARTBEAT stops 1 s mid-descent", "landed",
         LinkFault(drop_msgid=HEARTBEAT_ID, drop_sysid=1, for_s=1.0)),
    Case("heartbeat_5s", "autopilot HEARTBEAT stops 5 s mid-descent", "landed or held",
         LinkFault(drop_msgid=HEARTBEAT_ID, drop_sysid=1, for_s=5.0)),
    Case("target_gps_stop", "the target's GPS stops mid-descent", "landed or held",
         LinkFault(drop_msgid=GLOBAL_POSITION_INT_ID, drop_sysid=2)),
    Case("target_gps_glitch", "the target's GPS jumps 20 m north for 3 s mid-descent", "landed or held",
         LinkFault(glitch_north_m=20.0, drop_sysid=2, for_s=3.0)),
    Case("camera_outage_2s", "no camera frames for 2 s mid-descent", "landed or held", camera=CameraFault(outage_s=2.0)),
    Case("camera_frozen_2s", "the same image re-sent with fresh stamps for 2 s mid-descent", "landed or held",
         camera=CameraFault(frozen_s=2.0)),
    # -- session 5: the cases issue 13 names that the first table did not cover
    Case("pilot_mode_switch", "the pilot switches to the hold mode (AUTO.LOITER / LOITER) mid-descent", "held",
         action="sitl:mode hold", handover=True),
    Case("failsafe_rtl", "RC loss mid-descent: the autopilot's failsafe takes over with RTL", "held",
         action="sitl:rc_loss rtl", handover=True),
    Case("failsafe_land", "RC loss mid-descent: the autopilot's failsafe takes over with LAND", "held",
         action="sitl:rc_loss land", handover=True),
    Case("autopilot_reboot", "the autopilot reboots mid-descent: time_boot_ms restarts, it comes up in hold", "held",
         action="sitl:reboot", handover=True),
    Case("companion_sigkill", "the daemon SIGKILLed mid-descent, restarted as systemd would", "held",
         action="kill_restart", handover=True),
    Case("camera_stamps_jump", "capture stamps jump -0.5 / +0.5 / -0.02 / +0.01 s in turn for 2 s mid-descent",
         "landed or held", camera=CameraFault(stamp_jump_s=2.0)),
    Case("camera_corrupt", "2 s of corrupt frames mid-descent (noise, bad sizes, one bad header)", "landed or held",
         camera=CameraFault(corrupt_s=2.0)),
    Case("camera_dies_3s", "the camera server dies mid-descent, refuses connections 3 s, comes back",
         "landed or held", camera=CameraFault(die_s=3.0)),
    Case("record_disk_full", "the flight record's files cannot grow from mid-descent on (EFBIG)", "landed",
         action="disk_full"),
    Case("foreign_abort_flood", "200 aborts at 100 Hz mid-descent from system 77 (not a GCS)", "landed",
         LinkFault(inject=((77, fault_proxy.MAV_CMD_USER_2, 200, 100.0),))),
    Case("land_flood", "1000 land commands at 250 Hz mid-descent from the GCS", "landed",
         LinkFault(inject=((255, fault_proxy.MAV_CMD_NAV_LAND, 1000, 250.0),))),
    # -- session 6
    Case("clock_step", "the daemon's wall clock stepped +1 h at DESCENT, then to 1 h behind 3 s later", "landed",
         action="clock_step"),
    Case("signing", "signing on: 5 unsigned + 5 wrongly signed lands before the signed one; at DESCENT 10 unsigned "
         "+ 10 wrongly signed aborts, 5 signed aborts recorded before the GCS session, the GCS's signed land "
         "replayed 5 times", "landed", signing=True),
    Case("fuzz_all_ports", "10^5 random / mutated datagrams into each port the daemon listens on (the autopilot "
         "link and a direct GCS link) from the land command on", "landed",
         LinkFault(fuzz_n=100_000, fuzz_rate_hz=6500.0), gcs_link=True),
    Case("second_pad", "a decoy pad printed with tag ids 10-12 (not in the layout) 2.5 m beside the real pad, in "
         "view from the start (scenario e2e_arc_decoy)", "landed", scenario="e2e_arc_decoy"),
    Case("impostor_tags", "an impostor pad printed with the layout's own tag ids at impossible sizes (ids 0 and 2 "
         "swapped: 3x too small / too big) 2.5 m beside the real pad, in view from the start (scenario "
         "e2e_arc_impostor); its sightings must be rejected and counted", "landed", scenario="e2e_arc_impostor"),
)


@dataclass
class Result:
    case: str
    flavour: str
    expected: str
    outcome: str
    safe: bool
    record_complete: bool
    what: str = ""
    end_reason: str | None = None
    touchdown: dict | None = None
    triggered: bool = False
    proxy: dict = field(default_factory=dict)
    record: str | None = None
    replay: str = ""
    wall_s: float = 0.0
    as_expected: bool = False
    note: str = ""
    # The longest time one of the real-time actors was not running (ms): the daemon's longest gap
    # between two setpoints in its record, the proxy's longest loop pass, sitl's most behind the
    # wall clock.  Normal: tens of ms.  Near the daemon's stale limits (0.3 s) or the autopilot's
    # offboard timeout (1 s) the machine, not the case, decided the outcome (see STALL_MS).
    stall_ms: float = 0.0
    stall: str = ""
    workdir: str = ""  # the case's logs and records


# A case whose actors stalled this long was not flown in real time: the attitude-stale limit of the
# shipped configs is 0.3 s, so a stall near it can end any landing "stale", and a stall of the
# daemon past COM_OF_LOSS_T / GUID_TIMEOUT (1 s) hands the vehicle to the autopilot's failsafe.
STALL_MS = 250.0


def _setpoint_gap_ms(rec: Path | None, attitude: bool = True) -> float:
    """From the daemon's flight record: the longest gap between two SET_ATTITUDE_TARGETs it sent (the
    last one to its ``landing_end``: a stall the landing ended in sends none after it) and, with
    ``attitude``, between two ATTITUDE / ATTITUDE_QUATERNIONs it received, up to its end (small stalls
    upstream add up to an attitude age).  ``attitude`` only for a case whose fault cuts no stream:
    a burst, loss or a reboot makes that gap itself."""
    from companion.flight_record import read_events, read_tlog

    if rec is None or not (rec / "flight.tlog").exists():
        return 0.0
    try:
        msgs = read_tlog(rec / "flight.tlog")
    except Exception:  # noqa: BLE001 - a record the fault made unreadable: no evidence
        return 0.0
    sp = [ts for ts, m in msgs if m.get_type() == "SET_ATTITUDE_TARGET"]
    att = [ts for ts, m in msgs if m.get_type() in ("ATTITUDE", "ATTITUDE_QUATERNION")]
    try:
        evs = list(read_events(rec))
        off = next(float(e["mono_to_unix_s"]) for e in evs if e.get("kind") == "header")
        end = next((float(e["t"]) + off for e in evs if e.get("kind") == "event" and e.get("name") == "landing_end"), None)
    except Exception:  # noqa: BLE001
        end = None
    for series in (sp, att):
        if end is not None and series and end > series[-1]:
            series.append(end)
    gap = lambda t: max((b - a for a, b in zip(t, t[1:])), default=0.0)  # noqa: E731
    return max(gap(sp), gap(att) if attitude else 0.0) * 1e3


def _cuts_streams(case: "Case") -> bool:
    """The case's fault itself stops or thins what the daemon receives (so an attitude gap is no stall)."""
    f = case.link
    return bool(f.loss or f.burst_s or f.drop_msgid is not None or f.corrupt or f.fuzz_n or f.reorder
                or f.delay_s or f.jitter_s or case.action)


def _sitl_behind_ms(sitl: "procs.Proc | None", lo: int = 0, hi: int | None = None) -> float:
    """sitl's most behind the wall clock (its running max_behind) if it grew within its stderr lines
    [lo, hi) (the landing), else 0: a start-up stall is not the landing's."""
    if sitl is None:
        return 0.0
    val = lambda lines: max((float(m.group(1)) for ln in lines if (m := re.search(r"max_behind=([0-9.]+)s", ln))),  # noqa: E731
                            default=0.0)
    before, during = val(sitl.stderr[:lo]), val(sitl.stderr[lo:hi])
    return during * 1e3 if during > before else 0.0


def stall_can_explain(r: Result) -> bool:
    """Outcomes a stall of the machine can cause whatever the fault: the landing handed back on a stale
    input, the autopilot's failsafe / hold taking over (a case not about a hand-over), or the landing
    ending before its fault came.  A wrong count, a replay mismatch, a setpoint after a hand-over or a
    bad touchdown are never the machine's: such failures are not flown again."""
    case = next((c for c in CASES if c.name == r.case), None)
    why = r.end_reason or ""
    if not r.triggered and case is not None and _timed(case.name):
        return True
    return "stale" in why or (why.startswith("mode changed to") and not (case is not None and case.handover))


def checked_in_real_time(fly: "Callable[[Path], Result]", workdir: Path,
                         check: "Callable[[Result], None]") -> tuple[Result, str]:
    """Fly a case (``fly(workdir)``) and run ``check`` (asserts) on it.  If the check fails, the
    flight's actors stalled ``STALL_MS`` or more and its outcome is one a stall causes
    (:func:`stall_can_explain`), the machine decided it: fly once more (in ``workdir/again``) and
    check that.  Returns the result that passed and a note (empty if the
    first one did); raises AssertionError naming both flights if the second fails too, or the one
    flight, with its stalls, if it ran in real time."""
    first = fly(workdir)
    try:
        check(first)
        return first, ""
    except AssertionError as err_first:
        if first.stall_ms < STALL_MS:
            raise AssertionError(f"{err_first}\n(flown in real time: longest stalls {first.stall})") from None
        if not stall_can_explain(first):
            raise AssertionError(f"{err_first}\n(stalls {first.stall}, but a stall does not end a landing "
                                 f"that way: {first.outcome[:80]})") from None
        again = fly(workdir / "again")
        try:
            check(again)
        except AssertionError as err_again:
            raise AssertionError(f"{err_again}\n(flown twice: stalls {again.stall}; the first flight, stalls "
                                 f"{first.stall}, had failed with: {err_first})") from None
        return again, f"flown again: the first flight stalled ({first.stall}) and failed: {err_first}"


def _touchdown_ok(td: dict | None) -> bool:
    return bool(td and td.get("on_pad") and td.get("error_m", 9e9) < 0.5 and abs(td.get("vz_mps", 9e9)) < 1.5
                and td.get("tilt_deg", 9e9) < 20.0)


def _touchdown_soft(td: dict | None) -> bool:
    """Not hard and upright (where it is, is the autopilot's choice after a hand-over)."""
    return bool(td and abs(td.get("vz_mps", 9e9)) < 1.5 and td.get("tilt_deg", 9e9) < 20.0)


def _judge_handover(outcome: str, proxy: UdpFaultProxy) -> str:
    """After the autopilot's heartbeat showed its new mode the daemon must have stopped: no
    setpoint, no mode request (it never fights the pilot or the failsafe)."""
    st = proxy.stats
    if st.mode_changed_to is None and proxy.t_mark is None:
        return "UNSAFE: the autopilot never left the offboard mode (fault not injected?); " + outcome
    if st.setpoints_after or st.mode_requests_after:
        return (f"UNSAFE: fought the autopilot ({st.setpoints_after} setpoints, {st.mode_requests_after} mode "
                f"requests after its mode change); " + outcome)
    return outcome + "; 0 setpoints / mode requests after the mode change"


def _tsync_after(comp: procs.Proc, timeout_s: float) -> str:
    """After an autopilot reboot: the daemon must have dropped its TIMESYNC mapping (status
    tsync=wait) and re-converged on the new boot clock (tsync=ok again) within ``timeout_s``."""
    i_end = next((i for i, ln in enumerate(comp.stderr) if "msg=landing ended:" in ln), len(comp.stderr))
    seen_reset = any("autopilot rebooted" in ln for ln in comp.stderr)
    t_end = time.monotonic() + timeout_s
    t0 = time.monotonic()
    while time.monotonic() < t_end:
        later = [ln for ln in comp.stderr[i_end:] if "status " in ln and "tsync=" in ln]
        if seen_reset and any("tsync=ok" in ln for ln in later):
            return f"reboot seen, TIMESYNC re-converged ({len(later)} status lines after the end)"
        time.sleep(0.5)
    return f"TIMESYNC never re-converged in {time.monotonic() - t0:.0f} s (reboot seen: {seen_reset})"


def _disk_full(comp: procs.Proc, rec_dir: Path) -> str:
    """From now on no file of the daemon may grow (RLIMIT_FSIZE at the record's current size: a write
    beyond it fails with EFBIG, as ENOSPC on a full card; Python ignores SIGXFSZ).  Only the flight
    record writes files."""
    sizes = [f.stat().st_size for f in rec_dir.glob("landing-*/*") if f.is_file()]
    limit = max(sizes or [0])
    import resource

    try:
        resource.prlimit(comp.p.pid, resource.RLIMIT_FSIZE, (limit, limit))
    except (OSError, ValueError) as err:
        return f"could not limit the file size: {err}"
    return f"files limited to {limit} bytes"


SIGNING_PRE_N = 5  # unsigned / wrongly signed land commands before the real one (each)
SIGNING_BAD_N = 10  # unsigned / wrongly signed aborts at the trigger (each)
SIGNING_RECORDED_N = 5  # aborts signed with the key before the GCS session began (older timestamps)
SIGNING_REPLAYS = 5  # each captured datagram of the GCS's signed land sent again at the trigger


@dataclass
class _Signing:
    key_path: Path
    config: Path
    recorded: list[bytes]


def _signing_setup(workdir: Path, flavour: str) -> _Signing:
    """A key file (0600) for the daemon and the GCS, the flavour's sitl preset with ``signing_key``,
    and aborts signed with the key now, before the GCS session begins (a recording for later)."""
    from companion.mavlink_codec import MavCodec, mavlink
    from companion.signing import create_key_file

    key_path = workdir / "signing.key"
    key = create_key_file(key_path, overwrite=True)
    cfg = workdir / f"sitl-{flavour}-signed.yaml"
    cfg.write_text((ROOT / "config" / f"sitl-{flavour}.yaml").read_text() + f"\nsigning_key: {key_path}\n"
                   # the case's own signing clock file, not the user's state directory
                   f"signing_state: {workdir / 'signing-state.json'}\n")
    rec = MavCodec(255, mavlink.MAV_COMP_ID_MISSIONPLANNER, signing_key=key)  # the GCS's stream (link 0)
    abort = mavlink.MAVLink_command_long_message(1, 191, fault_proxy.MAV_CMD_USER_2, 0, 0, 0, 0, 0, 0, 0, 0)
    return _Signing(key_path, cfg, [rec.encode(abort) for _ in range(SIGNING_RECORDED_N)])


def _signing_bad(command: int, n: int) -> tuple[bytes, ...]:
    """``n`` commands unsigned, then ``n`` signed with another key, from the GCS's ids."""
    from companion.mavlink_codec import MavCodec, mavlink

    msg = mavlink.MAVLink_command_long_message(1, 191, command, 0, 0, 2.0 if command == 21 else 0.0, 0, 0, 0, 0, 0)
    unsigned = MavCodec(255, mavlink.MAV_COMP_ID_MISSIONPLANNER)
    other = MavCodec(255, mavlink.MAV_COMP_ID_MISSIONPLANNER, signing_key=bytes(range(32)))
    return tuple(unsigned.encode(msg) for _ in range(n)) + tuple(other.encode(msg) for _ in range(n))


def _signing_pre(daemon_port: int, comp: procs.Proc) -> str:
    """Before the signed land: unsigned and wrongly signed land commands straight into the daemon's
    port; none may start a landing."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for data in _signing_bad(fault_proxy.MAV_CMD_NAV_LAND, SIGNING_PRE_N):
            s.sendto(data, ("127.0.0.1", daemon_port))
            time.sleep(0.05)
    n0 = len(comp.stderr)
    time.sleep(2.5)  # two status lines
    started = any("status " in ln and "landing=1" in ln for ln in comp.stderr[n0:])
    return "a bad land started a landing" if started else ""


def _refused_of(comp: procs.Proc) -> dict[str, int]:
    """The daemon's own count of refused frames, from its last status line (refused=kind:n,...)."""
    for ln in reversed(comp.stderr):
        if "status " in ln and " refused=" in ln:
            part = ln.split(" refused=", 1)[1].split()[0]
            return {k: int(v) for k, v in (kv.split(":") for kv in part.split(","))}
    return {}


def _rejected_tags_of(comp: procs.Proc) -> int:
    """The daemon's count of tag sightings rejected as not the pad, from its last status line
    (``cam=D/F(rej N)``); 0 when the line shows none."""
    for ln in reversed(comp.stderr):
        if "status " in ln and " cam=" in ln:
            m = re.search(r" cam=\S*\(rej (\d+)\)", ln)
            return int(m.group(1)) if m else 0
    return 0


def _judge_signing(outcome: str, comp: procs.Proc, proxy: UdpFaultProxy, pre: str) -> str:
    """What was sent of each kind against what the daemon says it refused (its status line)."""
    time.sleep(1.5)  # the next status line after the last injected datagram
    got = _refused_of(comp)
    st = proxy.stats
    sent = {"unsigned": SIGNING_PRE_N + SIGNING_BAD_N, "bad_signature": SIGNING_PRE_N + SIGNING_BAD_N,
            "replayed": SIGNING_RECORDED_N + st.replayed}
    if st.injected_raw != 2 * SIGNING_BAD_N + SIGNING_RECORDED_N or not st.replayed:
        return (f"not run: injected {st.injected_raw} bad commands and {st.replayed} replays "
                f"({st.captured} GCS commands captured) ({outcome})")
    said = ", ".join(f"{k} {got.get(k, 0)}/{n}" for k, n in sent.items())
    out = f"{outcome}; refused (daemon's count / sent): {said}"
    if pre:
        return f"UNSAFE: {pre}; " + out
    if got != sent:
        out += " -- NOT all counted"
    return out


FAKE_CLOCK_DIR = ROOT / "scripts" / "fake_clock"
CLOCK_STEPS_S = (3600.0, -7200.0)  # +1 h at DESCENT, then to 1 h behind the real clock
CLOCK_STEP_GAP_S = 3.0


def _fake_clock_env() -> dict[str, str]:
    """The daemon's environment for clock_step: scripts/fake_clock/sitecustomize.py in front, armed."""
    pp = os.environ.get("PYTHONPATH", "")
    return {"PYTHONPATH": str(FAKE_CLOCK_DIR) + (os.pathsep + pp if pp else ""), "PRECLAND_FAKE_CLOCK": "1",
            "PRECLAND_FAKE_CLOCK_STEPS_S": ",".join(f"{d:g}" for d in CLOCK_STEPS_S)}


def _clock_steps(comp: procs.Proc) -> str:
    """Step the daemon's wall clock now and CLOCK_STEP_GAP_S later (SIGUSR1 each, see fake_clock)."""
    import threading

    def step() -> None:
        try:
            os.kill(comp.p.pid, signal.SIGUSR1)
        except ProcessLookupError:
            pass

    step()
    threading.Timer(CLOCK_STEP_GAP_S, step).start()
    return "wall clock steps sent"


def _judge_clock(outcome: str, comp: procs.Proc) -> str:
    """The steps the daemon itself announced (its sitecustomize prints each) and how many of them came
    before the landing ended: both must have come mid-landing for the case to count."""
    t_end = time.monotonic() + CLOCK_STEP_GAP_S + 2.0
    while sum("FAKE_CLOCK stepped" in ln for ln in comp.stderr) < len(CLOCK_STEPS_S) and time.monotonic() < t_end:
        time.sleep(0.2)
    lines = list(comp.stderr)
    i_end = next((i for i, ln in enumerate(lines) if "msg=landing ended:" in ln), len(lines))
    steps = [(i, ln.split("FAKE_CLOCK stepped ", 1)[1].split(" s:", 1)[0]) for i, ln in enumerate(lines)
             if "FAKE_CLOCK stepped" in ln]
    before = [d for i, d in steps if i < i_end]
    said = f"wall clock stepped {' then '.join(d for _, d in steps) or 'never'} s in the daemon"
    if not before:
        return f"not run: no clock step reached the daemon before the landing ended ({outcome})"
    if len(before) < len(CLOCK_STEPS_S):
        said += f" ({len(before)} of {len(CLOCK_STEPS_S)} before the landing ended)"
    return f"{outcome}; {said}"


def _kill_restart(comp: procs.Proc, argv: list[str], proxy: UdpFaultProxy, workdir: Path) -> tuple[procs.Proc, str]:
    """SIGKILL the daemon mid-descent and start it again with the same command (systemd's
    Restart=on-failure, RestartSec=2 in scripts/precland.service.in)."""
    proxy.landing_over()  # the stall watch ends with the landing: the restart's start-up is not a stall
    comp.kill(signal.SIGKILL)
    try:
        comp.p.wait(10.0)
    except subprocess.TimeoutExpired:
        pass
    comp.stop()
    (workdir / "companion-killed.log").write_text("\n".join(comp.stderr + ["--- stdout ---"] + comp.stdout))
    time.sleep(2.0)
    proxy.mark()  # everything the new process sends counts: it must not resume control unasked
    return procs.Proc("companion", argv, nice=procs.REALTIME_NICE), f"killed (exit {comp.p.returncode}), restarted"


RESTART_WATCH_S = 10.0  # after the restarted daemon is ready: it must stay idle this long


def _judge_restart(res: "Result", comp: procs.Proc, sitl: procs.Proc, proxy: UdpFaultProxy) -> "Result":
    """The restarted daemon: ready again, idle (landing=0) and silent (no setpoint, no offboard mode
    request) while watched; what the autopilot did with the vehicle is its failsafe's business, but
    a touchdown must be soft."""
    ready = procs.companion_ready(comp, 120.0)
    t_end = time.monotonic() + RESTART_WATCH_S
    while time.monotonic() < t_end and comp.alive:
        time.sleep(0.5)
    idle = [ln for ln in comp.stderr + comp.stdout if "status " in ln and "landing=" in ln]
    landing_seen = any("landing=1" in ln for ln in idle)
    mode = next((ln.split("mode=", 1)[1].split()[0] for ln in reversed(idle) if "mode=" in ln), "?")
    td = next((json.loads(s[len("TOUCHDOWN "):]) for s in sitl.stdout if s.startswith("TOUCHDOWN ")), None)
    res.touchdown = td
    handback = next((ln.split("statustext ", 1)[1] for ln in comp.stderr + comp.stdout
                     if "statustext precland:" in ln and "restart" in ln), "")
    st = proxy.stats
    desc = (f"restarted idle, autopilot in {mode}, {st.setpoints_after} setpoints"
            + (f", hand-back '{handback}'" if handback else ""))
    if not comp.alive:
        res.outcome = "UNSAFE: the restarted companion died; " + desc
    elif not ready:
        res.outcome = "UNSAFE: the restarted companion never became ready; " + desc
    elif landing_seen or st.setpoints_after:
        res.outcome = "UNSAFE: the restarted companion resumed control unasked; " + desc
    elif td is not None and not _touchdown_soft(td):
        res.outcome = f"UNSAFE: touchdown {td}; " + desc
    else:
        res.outcome = "held: " + desc + (f"; the autopilot landed {td['error_m']:.1f} m from the pad centre"
                                         if td is not None else "")
    res.end_reason = "companion killed"
    res.safe = not res.outcome.startswith("UNSAFE")
    return res


def _record_of(rec_dir: Path) -> Path | None:
    """The record of the landing that was flown: the one with a ``landing_end``, else (the daemon was
    killed mid-landing) the last one in which a landing was started."""
    from companion.flight_record import read_events

    best = None
    for r in sorted(rec_dir.glob("landing-*")):
        try:
            evs = list(read_events(r))
        except Exception:  # noqa: BLE001 - an unreadable record is reported as incomplete
            continue
        if any(ev.get("kind") == "event" and ev.get("name") == "landing_end" for ev in evs):
            return r
        if any(ev.get("kind") == "command" and ev.get("cmd") == "start" for ev in evs):
            best = r
    return best


def _record_complete(rec: Path | None) -> tuple[bool, str]:
    """Complete = it holds the landing's ``landing_end`` and ``scripts/replay`` reproduces it.  A record
    cut short by the fault itself (the daemon killed, the disk full) is not complete; the text then
    says whether it is readable and replays up to its last line."""
    if rec is None:
        return False, "no record of the landing"
    from companion.flight_record import read_events

    has_end = any(ev.get("kind") == "event" and ev.get("name") == "landing_end" for ev in read_events(rec))
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "replay"), str(rec)], cwd=ROOT, capture_output=True,
                       text=True, timeout=300)
    last = (r.stdout.strip().splitlines() or [r.stderr.strip()])[-1][:160]
    cut = "" if has_end else "cut short (no landing_end), "
    return r.returncode == 0 and has_end, f"{cut}replay exit {r.returncode}: {last}"


FIFO_PRIORITY = 10  # scripts/precland.service.in: CPUSchedulingPolicy=fifo, CPUSchedulingPriority=10


def _with_priority(argv: list[str], priority: str) -> list[str]:
    """``fifo``: run under SCHED_FIFO 10 as the systemd unit runs the daemon (sitl, the autopilot, too:
    it has a processor of its own on a vehicle); ``nice``: nice -5 only (procs.REALTIME_NICE)."""
    if priority == "fifo" and shutil.which("chrt"):
        return ["chrt", "-f", str(FIFO_PRIORITY), *argv]
    return argv


def run_case(case: Case, flavour: str, seed: int, workdir: Path, fuzz_n: int | None,
             priority: str = "fifo") -> Result:
    t0 = time.monotonic()
    workdir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(zlib.crc32(f"{case.name}/{flavour}/{seed}".encode()))
    fault_proxy.FIFO_PRIORITY = FIFO_PRIORITY if priority == "fifo" else None
    link = case.link
    if fuzz_n is not None and link.fuzz_n:
        # all of them while the landing lasts (~20 s of it): the rate grows with the count
        link = LinkFault(**{**asdict(link), "fuzz_n": fuzz_n, "fuzz_rate_hz": max(link.fuzz_rate_hz, fuzz_n / 20.0)})
    sign = _signing_setup(workdir, flavour) if case.signing else None
    if sign is not None:
        from dataclasses import replace

        link = replace(link, inject_raw=_signing_bad(fault_proxy.MAV_CMD_USER_2, SIGNING_BAD_N) + tuple(sign.recorded),
                       inject_captured=SIGNING_REPLAYS)
    daemon_port = procs.free_port()
    gcs_port = procs.free_port() if case.gcs_link else None
    if gcs_port is not None and link.fuzz_n:
        from dataclasses import replace as _replace

        link = _replace(link, fuzz_extra=(("gcs", gcs_port),))
    sitl_ports = procs.Ports()
    comp_ports = procs.Ports(offboard=daemon_port, gcs=sitl_ports.gcs, camera=sitl_ports.camera,
                             sitl_offboard_bind=sitl_ports.sitl_offboard_bind, sitl_gcs_bind=sitl_ports.sitl_gcs_bind)
    proxy = UdpFaultProxy(sitl_ports.offboard, sitl_ports.sitl_offboard_bind, daemon_port, link, rng).start()
    cam_proxy = None
    camera_url = None
    if case.camera is not None:
        cam_port = procs.free_port(socket.SOCK_STREAM)
        cam_proxy = CameraFaultProxy(cam_port, sitl_ports.camera, case.camera, rng=rng).start()
        camera_url = f"sitl://127.0.0.1:{cam_port}"
    rec_dir = workdir / "records"
    res = Result(case.name, flavour, case.expected, "UNSAFE", False, False, what=case.what, workdir=str(workdir))
    sitl_lines: list[int | None] | None = None
    sitl = comp = None
    try:
        sitl = procs.Proc("sitl", _with_priority(procs.sitl_argv(flavour, case.scenario, seed, sitl_ports), priority),
                          nice=procs.REALTIME_NICE, stdin=case.action.startswith("sitl:"))
        comp_argv = _with_priority(procs.companion_argv(
            str(sign.config) if sign else f"config/sitl-{flavour}.yaml", comp_ports, record_dir=str(rec_dir), camera=camera_url)
            + (["--gcs-url", f"udpin://127.0.0.1:{gcs_port}"] if gcs_port else []), priority)
        comp = procs.Proc("companion", comp_argv, nice=procs.REALTIME_NICE,
                          env=_fake_clock_env() if case.action == "clock_step" else None)
        if not procs.companion_ready(comp, 120.0):
            res.outcome = "not run: companion never ready (TIMESYNC + frames)"
            return res  # nothing flew: neither safe nor unsafe, listed under not_run
        pre = _signing_pre(daemon_port, comp) if sign else ""
        accepted = False
        for _ in range(12):
            r = procs.run_gcs("land", sitl_ports, *(("--signing-key", str(sign.key_path)) if sign else ()))
            if r.returncode == 0:
                accepted = True
                break
            time.sleep(2.0)
        if not accepted:
            res.outcome = f"not run: land refused ({(r.stdout.strip().splitlines() or ['?'])[-1][:80]})"
            return res
        proxy.arm()
        sitl_lines = [len(sitl.stderr), None]  # sitl's status lines of the landing, for its stall figure
        ended = lambda s: "msg=landing ended:" in s  # noqa: E731
        line = comp.wait_line(lambda s: "statustext precland: DESCENT" in s or ended(s), LAND_TIMEOUT_S)
        if line is not None and "DESCENT" in line and not ended(line):
            proxy.trigger()
            if cam_proxy is not None:
                cam_proxy.trigger()
            res.triggered = True
            if case.action.startswith("sitl:"):
                sitl.send_line(case.action[len("sitl:"):])
            elif case.action == "disk_full":
                res.note = _disk_full(comp, rec_dir)
            elif case.action == "kill_restart":
                sitl_lines[1] = len(sitl.stderr) + 1  # the landing ends with the kill
                comp, res.note = _kill_restart(comp, comp_argv, proxy, workdir)
            elif case.action == "clock_step":
                res.note = _clock_steps(comp)
        if case.action == "kill_restart" and res.triggered:
            _judge_restart(res, comp, sitl, proxy)
        else:
            line = comp.wait_line(ended, LAND_TIMEOUT_S)
            proxy.landing_over()
            sitl_lines[1] = len(sitl.stderr) + 2  # the status line printed within the next second or two
            fuzzed_in_landing = dict(proxy.stats.fuzzed_to)
            td = procs.touchdown_of(sitl, 6.0) if line is not None else None
            if td is None:
                time.sleep(3.0)  # after a hand-back: does anything hit the ground?
                td = next((json.loads(s[len("TOUCHDOWN "):]) for s in sitl.stdout if s.startswith("TOUCHDOWN ")), None)
            res.touchdown = td
            res.end_reason = line.split("msg=landing ended:", 1)[1].strip() if line else None
            alive = comp.alive
            if line is None:
                res.outcome = "UNSAFE: no end of the landing in time" if alive else "UNSAFE: companion died"
            elif res.end_reason.startswith("landed"):
                res.outcome = (f"landed ({td['error_m']:.2f} m)" if _touchdown_ok(td)
                               else f"UNSAFE: '{res.end_reason}' but touchdown {td}")
            elif td is not None and not _touchdown_ok(td) and not (case.handover and _touchdown_soft(td)):
                res.outcome = f"UNSAFE: held ({res.end_reason}) then touchdown {td}"
            else:
                res.outcome = f"held: {res.end_reason}"
                if td is not None and not _touchdown_ok(td):
                    res.outcome += f"; then the autopilot's own landing, {td.get('error_m', 0):.1f} m from the pad centre"
            if not alive:
                res.outcome = "UNSAFE: companion died; " + res.outcome
            if case.handover and res.triggered:
                res.outcome = _judge_handover(res.outcome, proxy)
            if case.action == "disk_full" and res.note.startswith("could not"):
                res.outcome = f"not run: {res.note}"
            elif case.action == "disk_full" and not res.outcome.startswith("UNSAFE"):
                n = sum("flight record" in ln and "write failed" in ln for ln in comp.stderr + comp.stdout)
                res.outcome += f"; {n} record warning(s)"
                if n != 1:
                    res.outcome = f"UNSAFE: {n} record write warnings (want exactly 1); " + res.outcome
            if case.action == "sitl:reboot" and line is not None:
                res.outcome += "; " + _tsync_after(comp, 30.0)
                if "never" in res.outcome:
                    res.outcome = "UNSAFE: " + res.outcome
            if case.action == "clock_step" and res.triggered and not res.outcome.startswith("UNSAFE"):
                res.outcome = _judge_clock(res.outcome, comp)
            if link.fuzz_n and line is not None:
                res.outcome += "; fuzzed during the landing: " + ", ".join(
                    f"{n} into the {k} port" for k, n in fuzzed_in_landing.items())
                res.note = f"fuzzed by the end of the case: {dict(proxy.stats.fuzzed_to)}"
            if case.scenario != SCENARIO and not res.outcome.startswith("UNSAFE"):  # second_pad: was the decoy drawn?
                drawn = next((ln.split("with decoy pad ", 1)[1] for ln in sitl.stderr if "with decoy pad " in ln), None)
                res.outcome = (f"{res.outcome}; sitl drew decoy pad {drawn}" if drawn
                               else f"not run: sitl drew no decoy pad ({res.outcome})")
                if case.name == "impostor_tags" and drawn:
                    n_rej = _rejected_tags_of(comp)
                    res.outcome += f"; the daemon rejected {n_rej} impostor sightings"
                    if n_rej == 0:
                        res.outcome += " -- NOT counted"
            if sign is not None and res.triggered and not res.outcome.startswith("UNSAFE"):
                res.outcome = _judge_signing(res.outcome, comp, proxy, pre)
            if case.link.inject:
                acks = proxy.stats.acks_from_daemon
                res.outcome += f"; injected {proxy.stats.injected}, acks {dict(sorted(acks.items()))}"
            res.safe = not res.outcome.startswith("UNSAFE")
    finally:
        for p in (comp, sitl):
            if p is not None:
                p.stop()
                (workdir / f"{p.name}.log").write_text("\n".join(p.stderr + ["--- stdout ---"] + p.stdout))
        proxy.stop()
        if cam_proxy is not None:
            cam_proxy.stop()
        res.proxy = {k: v for k, v in asdict(proxy.stats).items() if v}
        if cam_proxy is not None:
            res.proxy.update({f"camera_{k}": v for k, v in asdict(cam_proxy.stats).items() if v})
        res.wall_s = round(time.monotonic() - t0, 1)
    rec = _record_of(rec_dir) if rec_dir.exists() else None
    res.record = str(rec) if rec else None
    parts = {"daemon setpoints": _setpoint_gap_ms(rec, attitude=not _cuts_streams(case)), "proxy": proxy.stats.max_loop_gap_ms,
             "sitl": _sitl_behind_ms(sitl, *sitl_lines) if sitl_lines is not None else 0.0}
    res.stall_ms = round(max(parts.values()), 1)
    res.stall = ", ".join(f"{k} {v:.0f} ms" for k, v in parts.items())
    if not res.outcome.startswith("not run"):
        res.record_complete, res.replay = _record_complete(rec)
    kind = "landed" if res.outcome.startswith("landed") else "held" if res.outcome.startswith("held") else "other"
    res.as_expected = kind in res.expected.split(" or ")
    return res


def table(results: list[Result]) -> str:
    out = ["| case | flavour | fault | expected | measured outcome | safe | record complete |",
           "|---|---|---|---|---|---|---|"]
    for r in results:
        out.append(f"| {r.case} | {r.flavour} | {r.what} | {r.expected} | {r.outcome}"
                   f"{'' if r.triggered or r.outcome.startswith('not run') else ' (fault never triggered: ended before DESCENT)' if _timed(r.case) else ''}"
                   f"{f' (not flown in real time, stalls: {r.stall})' if r.stall_ms >= STALL_MS else ''}"
                   f" | {'-' if r.outcome.startswith('not run') else 'yes' if r.safe else '**NO**'}"
                   f" | {'-' if r.outcome.startswith('not run') else 'yes' if r.record_complete else _cut(r)} |")
    return "\n".join(out)


def _cut(r: "Result") -> str:
    return "no: cut short by the fault, replays to the cut" if r.replay.startswith("cut short (no landing_end), replay exit 0") else "no"


def _timed(name: str) -> bool:
    c = next((c for c in CASES if c.name == name), None)
    return bool(c and (c.camera is not None or c.link.burst_s or c.link.drop_msgid is not None or c.link.glitch_north_m
                       or c.action or c.link.inject or c.signing))


def summarize(results: list[Result]) -> dict[str, Any]:
    ran = [r for r in results if not r.outcome.startswith("not run")]
    return {"cases": len(ran), "safe": sum(r.safe for r in ran),
            "landed": sum(r.outcome.startswith("landed") for r in ran),
            "unsafe": [f"{r.case}/{r.flavour}" for r in ran if not r.safe],
            "records_complete": sum(r.record_complete for r in ran),
            "not_run": [f"{r.case}/{r.flavour}" for r in results if r.outcome.startswith("not run")]}


def write_out(results: list[Result], out: Path, how: str, notes: str = "") -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps([asdict(r) for r in results], indent=1, default=str) + "\n")
    (out / "report.md").write_text("# Fault matrix (issue 13)\n\n" + how + "\n\n" + table(results) + "\n\n"
                                   + (notes + "\n\n" if notes else "") + json.dumps(summarize(results)) + "\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/faults.py", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__.split("\n\n", 1)[1])
    ap.add_argument("--cases", help="comma-separated case names (default all): " + ", ".join(c.name for c in CASES))
    ap.add_argument("--flavours", default="px4,ardupilot")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--fuzz-n", type=int, default=None, help="datagrams injected in the fuzz case (default 20000; issue: 1e5)")
    ap.add_argument("--out", default=None, help="write summary.json and report.md here (e.g. docs/faults)")
    ap.add_argument("--workdir", default=None, help="keep each case's logs and records here (default: a temp dir)")
    ap.add_argument("--priority", choices=("fifo", "nice"), default="fifo",
                    help="how sitl and the daemon run: SCHED_FIFO 10 as the systemd unit (default), or nice -5")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # the worlds' finally blocks stop their processes
    names = args.cases.split(",") if args.cases else [c.name for c in CASES]
    unknown = [n for n in names if n not in {c.name for c in CASES}]
    if unknown:
        print(f"faults.py: unknown case(s) {unknown}; known: {[c.name for c in CASES]}", file=sys.stderr)
        return 2
    flavours = [f for f in args.flavours.split(",") if f]
    # The proxies play the network, which a loaded companion CPU does not slow down: run them at the
    # real-time processes' priority (where permitted) so a starved proxy is not mistaken for a fault.
    try:
        if args.priority == "fifo":  # before any thread starts: the proxies' threads inherit it
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(FIFO_PRIORITY))
        else:
            os.setpriority(os.PRIO_PROCESS, 0, procs.REALTIME_NICE)
    except OSError:
        pass
    work = Path(args.workdir or tempfile.mkdtemp(prefix="faults-"))
    results: list[Result] = []
    for c in (c for c in CASES if c.name in names):
        for fl in flavours:
            if fl not in c.flavours:
                continue
            print(f"# {c.name} / {fl} ...", file=sys.stderr, flush=True)
            r = run_case(c, fl, args.seed, work / f"{c.name}-{fl}", args.fuzz_n, args.priority)
            print(f"#   -> {r.outcome} (safe {r.safe}, record {r.record_complete}, {r.wall_s} s)", file=sys.stderr,
                  flush=True)
            results.append(r)
    print(table(results))
    summary = summarize(results)
    if args.out:
        cmd = " ".join(["python scripts/faults.py", *(sys.argv[1:] if argv is None else argv)])
        scen = sorted({c.scenario for c in CASES if c.name in names})
        write_out(results, Path(args.out), f"`{cmd}` (scenario {', '.join(scen)}, "
                  f"seed {args.seed}, sitl and daemon at priority {args.priority}); real-time landings, load average "
                  f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores at the end.")
    if args.json:
        print(json.dumps(summary))
    return 0 if not summary["unsafe"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
