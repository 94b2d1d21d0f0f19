"""Campaigns: N seeds x a grid of scenarios flown in lockstep, locally or on Dask (issue 6).

Each run is one :func:`harness.fly.fly` call, deterministic for its
(scenario, seed, options), so the same spec gives the same row wherever it
runs: a local process pool (``concurrent.futures``) or a Dask distributed
cluster (``scheduler="tcp://host:port"``, or a ``distributed.Client``).
Finished rows are appended to ``<out>/runs.jsonl`` as they complete; a
restarted campaign skips every spec already there (resumable).

API summary
-----------
- ``RunSpec(scenario, seed, vision="synthetic", control_hz=50.0, flavour="px4", max_sim_s=None,
  lander="lander_tuned")``;
  ``spec.key``.
- ``campaign_scenarios() -> list[str]`` (the "all" set: the issue-6 grid, then the issue-11 rows
  ``ISSUE11_ROWS`` with the default lander and as ``name@lander_tuned_legacy``; ``split_grid_name``), ``resolve_scenarios("all" | "a,b")``,
  ``parse_seeds("1-50" | "1,3,5-7") -> list[int]``, ``expand(scenarios, seeds, **opts) -> list[RunSpec]``.
- ``run_one(spec) -> dict``: one flight -> a JSON-able row (errors become rows with
  ``outcome="error"``; a campaign never dies on one bad run).
- ``run_campaign(specs, out_dir, *, workers=None, scheduler=None, progress=True) -> list[dict]``:
  rows in spec order.
- ``summarise(rows) -> list[dict]`` (one row per scenario; keys include ``scenario``, ``runs``,
  ``success_rate``, ``touchdown_error_p50_m``, ``touchdown_error_p95_m``, ``rms_tracking_x_m``,
  ``rms_tracking_y_m``), ``write_tables(rows, summary, out_dir)``,
  ``comparable(row)`` (the row without wall-clock fields, for determinism checks).
The markdown / PNG report is ``harness.report.write_report``.
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import json
import math
import os
import re
import sys
import time
import traceback
from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from config.loader import CONFIG_DIR

#: The issue-6 campaign grid (files in config/scenarios/).
CAMPAIGN_SCENARIOS = (
    "thesis",
    "stationary",
    "arc_then_straight",
    "campaign_outdoor_gusts",
    "campaign_strong_wind",
    "campaign_speed_1",
    "campaign_speed_3",
    "campaign_speed_5",
    "campaign_speed_10",
    "campaign_speed_15",
    "ship",
    "campaign_latency",
    "campaign_dropouts",
    "campaign_gps_glitch",
)  # the issue-11 rows are appended below (ISSUE11_ROWS, in both lander variants)

#: Issue 11: the core outside its tuning.  Capture stamps off by -50..+50 ms (+-5 ms jitter) and
#: manoeuvring targets at two severities; each flown with the default lander and with
#: ``lander_tuned_legacy`` (the estimator and descent logic before issue 11) as ``name@lander_tuned_legacy``,
#: so one report shows before and after.
ISSUE11_ROWS = (
    "stamp_early_50", "stamp_early_20", "stamp_late_20", "stamp_late_50",
    "weave_mild", "weave_hard", "accel_brake_mild", "accel_brake_hard", "stop_and_go_mild", "stop_and_go_hard",
    "zigzag_mild", "zigzag_hard", "random_mild", "random_hard",
)
LEGACY_LANDER = "lander_tuned_legacy"
CAMPAIGN_SCENARIOS = CAMPAIGN_SCENARIOS + ISSUE11_ROWS + tuple(f"{n}@{LEGACY_LANDER}" for n in ISSUE11_ROWS)

#: Issue 12: any airframe and the mismatch between what the user configured and what flies.  Each
#: airframe in the thesis world and in strong wind, flown with its user's lander config (lander_tuned's
#: gains + that airframe's mass, drag figure and hover thrust: config/lander_<airframe>.yaml); the
#: Pelican with each mismatch (the scenario's true airframe / sensors, or a lander config with a wrong
#: hover-thrust guess); the fast racer on a car at 15 and 20 m/s; the single-tag pads, flown from a
#: cruise height their one tag is detectable from (config/lander_single0*.yaml).
ISSUE12_ROWS = (
    "light500_thesis@lander_light500", "light500_strong_wind@lander_light500",
    "racer_fast_thesis@lander_racer_fast", "racer_fast_strong_wind@lander_racer_fast",
    "mismatch_mass_heavy", "mismatch_mass_light", "mismatch_drag_half", "mismatch_drag_double",
    "thesis@mismatch/lander_hover_high", "thesis@mismatch/lander_hover_low",
    "mismatch_accel_bias", "mismatch_tilt_2deg", "mismatch_mount_2deg", "mismatch_att_slow", "mismatch_att_fast",
    "fast_car_15@lander_racer_fast", "fast_car_20@lander_racer_fast",
    "thesis_single020@lander_single020", "thesis_single030@lander_single030",
    "ship@lander_ship",  # the heaving deck with the pad's vertical velocity in the height filter
)
CAMPAIGN_SCENARIOS = CAMPAIGN_SCENARIOS + ISSUE12_ROWS


def split_grid_name(name: str) -> tuple[str, str | None]:
    """A grid row "scenario" or "scenario@lander" -> (scenario name or path, lander or None)."""
    sc, _, lander = str(name).partition("@")
    return sc, (lander or None)

#: The lander config campaigns fly unless told otherwise (what the daemon's sitl presets use).
DEFAULT_LANDER = "lander_tuned"

#: Keys that depend on the machine, not on the seed.
WALL_CLOCK_KEYS = ("wall_time_s", "worker", "plot_path", "code_version")


@dataclass(frozen=True)
class RunSpec:
    scenario: str
    seed: int
    vision: str = "synthetic"
    control_hz: float | str = 50.0
    flavour: str = "px4"
    max_sim_s: float | None = None
    #: The companion's landing-core config (a name under config/ or a path): by default the 50 Hz
    #: gains the daemon presets fly, so a campaign measures what a user would fly.
    lander: str = DEFAULT_LANDER
    #: pilot (precland flies) or an autopilot-led landing: px4_precland / ardupilot_plnd (issue 15).
    mode: str = "pilot"
    #: config (the lander config's vehicle model, what a user writes; issue 12) or exact (the simulated airframe's)
    vehicle_model: str = "config"

    @property
    def scenario_file(self) -> str:
        """The scenario to fly (the grid name without an ``@lander`` suffix)."""
        return split_grid_name(self.scenario)[0]

    @property
    def lander_config(self) -> str:
        """The lander config to fly: the grid row's ``@lander`` if it names one, else ``lander``."""
        return split_grid_name(self.scenario)[1] or self.lander

    @property
    def key(self) -> str:
        cap = "" if self.max_sim_s is None else f"|max{self.max_sim_s:g}"
        mode = "" if self.mode == "pilot" else f"|{self.mode}"  # pilot keys as before: old runs.jsonl resume
        vm = "" if self.vehicle_model == "config" else f"|{self.vehicle_model}"
        return f"{self.scenario}|{self.seed}|{self.vision}|{self.control_hz}|{self.flavour}|{self.lander_config}{cap}{mode}{vm}"


def campaign_scenarios() -> list[str]:
    return list(CAMPAIGN_SCENARIOS)


def resolve_scenarios(arg: str) -> list[str]:
    """``all`` -> the campaign grid; otherwise a comma list of names or paths (checked to exist)."""
    names = campaign_scenarios() if arg.strip() == "all" else [s.strip() for s in arg.split(",") if s.strip()]
    if not names:
        raise ValueError("no scenarios given")
    def known(n: str) -> bool:
        sc, lander = split_grid_name(n)
        ok = Path(sc).exists() or (CONFIG_DIR / "scenarios" / f"{sc}.yaml").exists()
        return ok and (lander is None or Path(lander).exists() or (CONFIG_DIR / f"{lander}.yaml").exists())

    missing = [n for n in names if not known(n)]
    if missing:
        raise ValueError(f"unknown scenario(s): {', '.join(missing)} (look in config/scenarios/; "
                         "'name@lander' also needs config/<lander>.yaml)")
    return names


def parse_seeds(arg: str) -> list[int]:
    """``"1-50"``, ``"7"``, ``"1,3,10-12"`` -> sorted unique ints."""
    out: set[int] = set()
    for part in str(arg).split(","):
        part = part.strip()
        if not part:
            continue
        try:
            if "-" in part:
                a, b = part.split("-", 1)
                lo, hi = int(a), int(b)
                if hi < lo:
                    raise ValueError
                out.update(range(lo, hi + 1))
            else:
                out.add(int(part))
        except ValueError:
            raise ValueError(f"bad seed range {part!r} (expected e.g. 1-50 or 1,3,5-7)") from None
    if not out:
        raise ValueError("no seeds given")
    return sorted(out)


def expand(scenarios: Iterable[str], seeds: Iterable[int], *, seed_major: bool = False, **opts: Any) -> list[RunSpec]:
    """The grid as specs.  ``seed_major`` orders seed 1 of every scenario first, then seed 2, ...
    so a campaign stopped early still covers every scenario evenly."""
    scs, sds = list(scenarios), [int(s) for s in seeds]
    if seed_major:
        return [RunSpec(sc, s, **opts) for s in sds for sc in scs]
    return [RunSpec(sc, s, **opts) for sc in scs for s in sds]


# --------------------------------------------------------------------------- one run


@lru_cache(maxsize=1)
def code_version() -> str:
    """The git commit of the code this process flies (``+dirty`` with uncommitted edits), or ''.

    Edits under docs/ do not count: a campaign regenerated into docs/campaign rewrites its own
    tracked runs.jsonl while it flies, which is not a change to the code being flown.
    """
    import subprocess

    root = Path(__file__).resolve().parents[1]
    try:
        rev = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no", "--",
                                ".", ":(exclude)docs"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""
    return f"{rev}+dirty" if rev and dirty else rev


@lru_cache(maxsize=8)
def _lander_config(name_or_path: str) -> Any:
    """The LanderConfig for a spec (parsed once per process; frozen, so sharing it is safe)."""
    from guidance.params import load_lander_config

    return load_lander_config(name_or_path)


#: Generation-0 threshold of Python's cyclic garbage collector in processes that fly landings back to
#: back.  A landing allocates millions of small short-lived objects (numpy scalars and arrays) and
#: almost no reference cycles; the default threshold (700) ran a collection every few control
#: steps, ~5 % of a rendered landing's CPU.  Results are unaffected (nothing depends on collection).
BATCH_GC_THRESHOLD = 50_000


def tune_gc_for_batch() -> None:
    """Raise the collector's generation-0 threshold (idempotent; see BATCH_GC_THRESHOLD)."""
    import gc

    t0, t1, t2 = gc.get_threshold()
    if t0 < BATCH_GC_THRESHOLD:
        gc.set_threshold(BATCH_GC_THRESHOLD, t1, t2)


def run_one(spec: RunSpec, plot_dir: str | None = None, plot_seeds: tuple[int, ...] = ()) -> dict[str, Any]:
    """Fly one landing; a JSON-able row.  Never raises (an exception becomes an error row).

    With ``plot_dir`` and the spec's seed in ``plot_seeds`` the harness also
    draws the flight (3-D approach, relative errors) into ``plot_dir``.
    """
    tune_gc_for_batch()
    t0 = time.perf_counter()
    base = {"key": spec.key, **asdict(spec), "worker": f"{os.uname().nodename}:{os.getpid()}",
            "code_version": code_version()}
    if spec.mode == "pilot":
        base.pop("mode")  # pilot rows stay as they were before modes existed
    pd = plot_dir if (plot_dir is not None and spec.seed in plot_seeds) else None
    lander_tag = (split_grid_name(spec.scenario)[1] or "").replace("/", "_")
    aside = None
    if pd is not None and lander_tag:
        # fly() names a plot by scenario file and seed: a "scenario@lander" row would overwrite
        # the plain row's plot (another worker may be drawing it): draw aside, then name it
        aside = Path(pd) / f".{lander_tag}.{os.getpid()}"  # this process's alone: removed after
        pd = str(aside)
    try:
        from harness.fly import fly

        res = fly(spec.scenario_file, spec.seed, control_hz=spec.control_hz, vision=spec.vision,  # type: ignore[arg-type]
                  flavour=spec.flavour, max_sim_s=spec.max_sim_s, plot_dir=pd,  # type: ignore[arg-type]
                  lander_cfg=_lander_config(spec.lander_config), mode=spec.mode,  # type: ignore[arg-type]
                  vehicle_model=spec.vehicle_model)  # type: ignore[arg-type]
        row = res.to_dict()
        if aside is not None and row.get("plot_path"):
            drawn = Path(row["plot_path"])
            named = aside.parent / f"{drawn.stem}@{lander_tag}{drawn.suffix}"
            drawn.replace(named)
            row["plot_path"] = str(named)
            try:
                aside.rmdir()
            except OSError:
                pass
        row.update(base)
        row["scenario"] = spec.scenario  # the grid name, even if the file names itself differently
        return row
    except Exception as err:  # noqa: BLE001 - one broken run must not end a 700-run campaign
        if aside is not None:  # a plot drawn aside and never renamed (the flight or the plot failed)
            import shutil

            shutil.rmtree(aside, ignore_errors=True)
        return {
            **base, "success": False, "outcome": "error", "reason": f"{type(err).__name__}: {err}",
            "traceback": traceback.format_exc(limit=5), "wall_time_s": time.perf_counter() - t0,
        }


def comparable(row: dict[str, Any]) -> dict[str, Any]:
    """The row without machine-dependent fields (determinism: same seed -> same comparable row)."""
    return {k: v for k, v in row.items() if k not in WALL_CLOCK_KEYS}


# --------------------------------------------------------------------------- store


class ResultStore:
    """Append-only JSON-lines file of finished rows, keyed by ``RunSpec.key``."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.rows: dict[str, dict[str, Any]] = {}
        if self.path.exists():
            with self.path.open(encoding="utf-8") as f:
                for line in f:
                    line = line.strip()
                    if not line:
                        continue
                    try:
                        row = json.loads(line)
                    except json.JSONDecodeError:
                        continue  # a line cut by a kill: that run is simply redone
                    if isinstance(row, dict) and "key" in row:
                        self.rows[row["key"]] = row

    def __contains__(self, key: str) -> bool:
        return key in self.rows

    def finished(self, key: str) -> bool:
        """A run that produced a result; an ``error`` row (a crash, a config edited mid-run) is retried."""
        row = self.rows.get(key)
        return row is not None and row.get("outcome") != "error"

    def add(self, row: dict[str, Any]) -> None:
        self.rows[row["key"]] = row
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # A run killed mid-write leaves a line without its newline: start a fresh line.
        cut = False
        if self.path.exists() and self.path.stat().st_size > 0:
            with self.path.open("rb") as fb:
                fb.seek(-1, os.SEEK_END)
                cut = fb.read(1) != b"\n"
        with self.path.open("a", encoding="utf-8") as f:
            f.write(("\n" if cut else "") + json.dumps(row, sort_keys=True) + "\n")
            f.flush()


# --------------------------------------------------------------------------- running


class _Progress:
    def __init__(self, total: int, done: int, enabled: bool) -> None:
        self.total, self.done, self.enabled = total, done, enabled
        self.t0 = time.perf_counter()
        self.fails = 0
        self._draw()

    def tick(self, row: dict[str, Any]) -> None:
        self.done += 1
        self.fails += 0 if row.get("success") else 1
        self._draw()

    def _draw(self) -> None:
        if not self.enabled or self.total == 0:
            return
        frac = self.done / self.total
        bar = "#" * int(30 * frac)
        el = time.perf_counter() - self.t0
        sys.stderr.write(f"\r[{bar:<30}] {self.done}/{self.total} runs, {self.fails} not landed, {el:6.0f} s")
        if self.done >= self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _run_local(todo: Sequence[RunSpec], workers: int | None, on_row: Callable[[dict[str, Any]], None],
               runner: Callable[[RunSpec], dict[str, Any]]) -> None:
    workers = workers or os.cpu_count() or 1
    if workers == 1:
        for spec in todo:
            on_row(runner(spec))
        return
    with cf.ProcessPoolExecutor(max_workers=workers) as ex:
        futs = [ex.submit(runner, spec) for spec in todo]
        for fut in cf.as_completed(futs):
            on_row(fut.result())


def _run_dask(todo: Sequence[RunSpec], scheduler: Any, on_row: Callable[[dict[str, Any]], None],
              runner: Callable[[RunSpec], dict[str, Any]]) -> None:
    from distributed import Client, as_completed

    own = not isinstance(scheduler, Client)
    client = Client(scheduler) if own else scheduler
    try:
        # pure=False: never let Dask dedupe or cache a flight; keys are ours for traceability.
        futs = client.map(runner, list(todo), pure=False, key=[f"precland-run-{s.key}" for s in todo])
        for fut in as_completed(futs):
            on_row(fut.result())
    finally:
        if own:
            client.close()


def run_campaign(
    specs: Sequence[RunSpec],
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler: Any = None,
    progress: bool = True,
    runner: Callable[[RunSpec], dict[str, Any]] = run_one,
) -> list[dict[str, Any]]:
    """Fly every spec not already in ``out_dir/runs.jsonl``; return all rows in spec order."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    store = ResultStore(out / "runs.jsonl")
    seen: set[str] = set()
    todo = []
    for s in specs:
        if not store.finished(s.key) and s.key not in seen:
            todo.append(s)
            seen.add(s.key)
    bar = _Progress(len(specs), len(specs) - len(todo), progress)

    def on_row(row: dict[str, Any]) -> None:
        store.add(row)
        bar.tick(row)

    if todo:
        if scheduler is not None:
            _run_dask(todo, scheduler, on_row, runner)
        else:
            _run_local(todo, workers, on_row, runner)
    return [store.rows[s.key] for s in specs]


# --------------------------------------------------------------------------- summary


def _f(x: Any) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return float("nan")
    return v if math.isfinite(v) else float("nan")


def _pct(values: list[float], q: float) -> float | None:
    v = [x for x in values if math.isfinite(x)]
    return float(np.percentile(v, q)) if v else None


def _rms_pool(values: list[float]) -> float | None:
    v = [x for x in values if math.isfinite(x)]
    return float(np.sqrt(np.mean(np.square(v)))) if v else None


_NUM = re.compile(r"[-+]?\d+(\.\d+)?")


def reason_class(reason: str) -> str:
    """A failure reason with its numbers replaced by '#', so like failures are counted together."""
    return _NUM.sub("#", str(reason)).strip()


#: feet clearance after the first contact that counts as lifting off again (a bounce of the gear is less)
LIFT_OFF_M = 0.05


def summarise(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per scenario (in first-seen order).

    Touchdown statistics are over the runs that touched down; tracking RMS is
    the root of the mean square over runs of each run's tracking RMS (so a
    run counts once, whatever its length).
    """
    order: list[str] = []
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        sc = r.get("scenario", "?")
        if sc not in groups:
            groups[sc] = []
            order.append(sc)
        groups[sc].append(r)
    out = []
    for sc in order:
        g = groups[sc]
        td = [_f(r.get("touchdown_error_m")) for r in g]
        land_t = []
        for r in g:
            t = (r.get("touchdown") or {}).get("t_s") if isinstance(r.get("touchdown"), dict) else None
            land_t.append(_f(t))
        rms = [r.get("rms") or {} for r in g]
        reasons: dict[str, int] = {}
        outcomes: dict[str, int] = {}
        for r in g:
            outcomes[r.get("outcome", "?")] = outcomes.get(r.get("outcome", "?"), 0) + 1
            if not r.get("success"):
                why = reason_class(r.get("reason", "?"))
                ph = r.get("phases") or []
                if r.get("outcome") == "timeout" and ph and isinstance(ph[-1], (list, tuple)) and len(ph[-1]) >= 4:
                    # Where it was stuck and why it went there (e.g. "no intercept: v_m <= target speed").
                    why += f" — last: {ph[-1][1]} -> {ph[-1][2]}: {reason_class(ph[-1][3])}"
                reasons[why] = reasons.get(why, 0) + 1
        lag = [_f(r.get("velocity_lag_s")) for r in g]
        blind_t = [_f(r.get("blind_time_s")) for r in g]
        blind_d = [_f(r.get("blind_drift_m")) for r in g]
        tilt = [_f(r.get("tilt_cmd_band_rms_deg")) for r in g]
        out.append({
            "scenario": sc,
            "runs": len(g),
            "success_rate": sum(1 for r in g if r.get("success")) / len(g),
            "touchdown_error_p50_m": _pct(td, 50),
            "touchdown_error_p95_m": _pct(td, 95),
            "touchdown_error_max_m": max([x for x in td if math.isfinite(x)], default=None),
            "touchdown_vh_rel_p50_mps": _pct([_f(r.get("touchdown_vh_rel_mps")) for r in g], 50),
            "touchdown_vz_p50_mps": _pct([_f(r.get("touchdown_vz_mps")) for r in g], 50),
            "time_to_land_p50_s": _pct(land_t, 50),
            "rms_tracking_x_m": _rms_pool([_f(m.get("tracking_x_m")) for m in rms]),
            "rms_tracking_y_m": _rms_pool([_f(m.get("tracking_y_m")) for m in rms]),
            "rms_tracking_est_err_x_m": _rms_pool([_f(m.get("tracking_est_err_x_m")) for m in rms]),
            "rms_tracking_est_err_y_m": _rms_pool([_f(m.get("tracking_est_err_y_m")) for m in rms]),
            "rms_acquisition_x_m": _rms_pool([_f(m.get("acquisition_x_m")) for m in rms]),
            "rms_acquisition_y_m": _rms_pool([_f(m.get("acquisition_y_m")) for m in rms]),
            "rms_rendezvous_along_track_mps": _rms_pool([_f(m.get("rendezvous_along_track_mps")) for m in rms]),
            "rms_rendezvous_cross_track_m": _rms_pool([_f(m.get("rendezvous_cross_track_m")) for m in rms]),
            "rms_gps_x_m": _rms_pool([_f(m.get("gps_x_m")) for m in rms]),
            "rms_gps_y_m": _rms_pool([_f(m.get("gps_y_m")) for m in rms]),
            "rms_mag_yaw_deg": _rms_pool([_f(m.get("mag_yaw_deg")) for m in rms]),
            "velocity_lag_p50_s": _pct(lag, 50),
            # the last metre (issue 12): descent speed at contact (negative = down), contacts off the
            # pad faster than 1 m/s down, the blind stretch before touchdown, the DESCENT tilt chatter
            "touchdown_descent_speed_p95_mps": _pct([max(0.0, -x) for x in (_f(r.get("touchdown_vz_mps")) for r in g)
                                                     if math.isfinite(x)], 95),
            # lifted off again after the first contact (> LIFT_OFF_M of clearance within POST_CONTACT_S),
            # of the runs that measured it (older runs.jsonl rows lack the field)
            "lifted_after_contact": sum(1 for r in g if _f(r.get("lift_after_contact_m")) > LIFT_OFF_M),
            "lift_measured": sum(1 for r in g if math.isfinite(_f(r.get("lift_after_contact_m")))),
            "hard_off_pad_contacts": sum(1 for r in g if r.get("outcome") == "landed_off_pad"
                                         and _f(r.get("touchdown_vz_mps")) < -1.0),
            "blind_time_p50_s": _pct(blind_t, 50),
            "blind_time_max_s": _pct(blind_t, 100),
            "blind_drift_p50_m": _pct(blind_d, 50),
            "blind_drift_max_m": _pct(blind_d, 100),
            "tilt_cmd_band_rms_p50_deg": _pct(tilt, 50),
            "tilt_cmd_band_rms_p95_deg": _pct(tilt, 95),
            "outcomes": outcomes,
            "failure_reasons": reasons,
            "wall_time_total_s": float(sum(_f(r.get("wall_time_s")) for r in g if math.isfinite(_f(r.get("wall_time_s"))))),
        })
    return out


RUN_CSV_COLUMNS = (
    "scenario", "seed", "vision", "control_hz", "flavour", "success", "outcome", "reason",
    "touchdown_error_m", "touchdown_vh_rel_mps", "touchdown_vz_mps", "velocity_lag_s",
    "rms.tracking_x_m", "rms.tracking_y_m", "rms.tracking_est_err_x_m", "rms.tracking_est_err_y_m",
    "rms.acquisition_x_m", "rms.acquisition_y_m", "touchdown.pad_x_m", "touchdown.pad_y_m", "touchdown.t_s",
    "sim_time_s", "wall_time_s",
)


def _get(row: dict[str, Any], dotted: str) -> Any:
    cur: Any = row
    for part in dotted.split("."):
        if not isinstance(cur, dict):
            return None
        cur = cur.get(part)
    return cur


def write_tables(rows: Sequence[dict[str, Any]], summary: Sequence[dict[str, Any]], out_dir: str | Path) -> None:
    """runs.json, runs.csv, summary.json, summary.csv (sorted, stable: diffs show real changes)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ordered = sorted(rows, key=lambda r: (str(r.get("scenario")), int(r.get("seed", 0)), str(r.get("key"))))
    (out / "runs.json").write_text(json.dumps([comparable(r) for r in ordered], indent=1, sort_keys=True) + "\n")
    with (out / "runs.csv").open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(RUN_CSV_COLUMNS)
        for r in ordered:
            w.writerow([_get(r, c) for c in RUN_CSV_COLUMNS])
    (out / "summary.json").write_text(json.dumps(list(summary), indent=1) + "\n")
    flat_cols = [k for k in summary[0] if not isinstance(summary[0][k], dict)] if summary else []
    with (out / "summary.csv").open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(flat_cols)
        for s in summary:
            w.writerow([s.get(c) for c in flat_cols])


# --------------------------------------------------------------------------- modes (issue 15)

#: Keys of each row of ``<out>/summary.json`` in a ``--modes`` campaign (scripted against: keep).
MODE_SUMMARY_KEYS = ("scenario", "mode", "runs", "success_rate", "touchdown_error_p50_m", "touchdown_error_p95_m")


def summarise_modes(rows: Sequence[dict[str, Any]], scenarios: Sequence[str], modes: Sequence[str]) -> list[dict[str, Any]]:
    """One row per (scenario, mode), scenario-major in the given orders: MODE_SUMMARY_KEYS first, then
    the touchdown maximum, time to land, outcomes and failure reasons of :func:`summarise`."""
    out = []
    for sc in scenarios:
        for mode in modes:
            g = [r for r in rows if r.get("scenario") == sc and r.get("mode", "pilot") == mode]
            if not g:
                continue
            s = summarise(g)[0]
            out.append({"scenario": sc, "mode": mode, "runs": s["runs"], "success_rate": s["success_rate"],
                        "touchdown_error_p50_m": s["touchdown_error_p50_m"],
                        "touchdown_error_p95_m": s["touchdown_error_p95_m"],
                        "touchdown_error_max_m": s["touchdown_error_max_m"],
                        "time_to_land_p50_s": s["time_to_land_p50_s"],
                        "outcomes": s["outcomes"], "failure_reasons": s["failure_reasons"]})
    return out


def modes_table_md(summary: Sequence[dict[str, Any]], scenarios: Sequence[str], modes: Sequence[str]) -> str:
    """Markdown: rows scenarios, columns modes, cells 'success % of runs (p50 / p95 m)'."""
    by = {(s["scenario"], s["mode"]): s for s in summary}

    def cell(s: dict[str, Any] | None) -> str:
        if s is None:
            return "-"
        f = lambda x: "-" if x is None else f"{x:.2f}"  # noqa: E731
        return (f"{100 * s['success_rate']:.0f}% of {s['runs']} ({f(s['touchdown_error_p50_m'])} / "
                f"{f(s['touchdown_error_p95_m'])} m)")

    lines = ["| scenario | " + " | ".join(modes) + " |", "|---|" + "---|" * len(modes)]
    for sc in scenarios:
        lines.append(f"| {sc} | " + " | ".join(cell(by.get((sc, m))) for m in modes) + " |")
    return "\n".join(lines)


def write_modes_tables(rows: Sequence[dict[str, Any]], summary: Sequence[dict[str, Any]], out_dir: str | Path,
                       table_md: str) -> None:
    """runs.json (comparable rows, sorted), summary.json (list of MODE rows), summary.md (the table)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ordered = sorted(rows, key=lambda r: (str(r.get("scenario")), str(r.get("mode", "pilot")), int(r.get("seed", 0))))
    (out / "runs.json").write_text(json.dumps([comparable(r) for r in ordered], indent=1, sort_keys=True) + "\n")
    (out / "summary.json").write_text(json.dumps(list(summary), indent=1) + "\n")
    (out / "summary.md").write_text(table_md + "\n")
