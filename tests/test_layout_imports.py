"""The layers of DESIGN.md, read off the source with ``ast`` (no module is imported).

- ``companion/`` is what runs on the vehicle: it never imports the simulator (``sitl``) or
  the lockstep driver (``harness``);
- the sans-IO core (``vision``, ``estimation``, ``guidance``) imports none of the drivers
  (``companion``, ``harness``) nor the simulator;
- ``sitl`` may use exactly two modules of ``companion``: the MAVLink codec and the NED/ENU
  frames (the flying program owns the wire format), and never ``harness``.

Every import counts, also one inside a function (a late import is still an arrow).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("companion", "vision", "estimation", "guidance", "config", "sitl", "harness")


def _module_name(path: Path, root: Path) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path, root: Path = ROOT) -> set[str]:
    """Absolute names of every module ``path`` imports (relative imports resolved)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    mod = _module_name(path, root)
    package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)] if node.level > 1 else base
                prefix = ".".join(base)
                target = f"{prefix}.{node.module}" if node.module else prefix
            else:
                target = node.module or ""
            found.add(target)
            # "from companion import frames" imports companion.frames
            found.update(f"{target}.{alias.name}" for alias in node.names if alias.name != "*")
    return found


def project_imports(package: str, root: Path = ROOT) -> dict[str, set[str]]:
    """module path -> the project modules it imports, for every .py under ``package``."""
    out: dict[str, set[str]] = {}
    for path in sorted((root / package).rglob("*.py")):
        names = {n for n in imports_of(path, root) if n.split(".")[0] in PACKAGES}
        out[str(path.relative_to(root))] = names
    return out


def _offending(package: str, forbidden_tops: tuple[str, ...], root: Path = ROOT) -> list[str]:
    bad = []
    for path, names in project_imports(package, root).items():
        for name in sorted(names):
            if name.split(".")[0] in forbidden_tops:
                bad.append(f"{path} imports {name}")
    return bad


def test_companion_never_imports_the_simulator_or_the_harness():
    assert list((ROOT / "companion").rglob("*.py")), "companion/ has no modules: the walk would prove nothing"
    assert _offending("companion", ("sitl", "harness")) == []


@pytest.mark.parametrize("core", ["vision", "estimation", "guidance"])
def test_core_imports_no_driver_and_no_simulator(core):
    assert list((ROOT / core).rglob("*.py"))
    assert _offending(core, ("companion", "harness", "sitl")) == []


def test_sitl_uses_only_the_codec_and_the_frames_from_companion():
    allowed = {"companion", "companion.mavlink_codec", "companion.frames"}
    seen: set[str] = set()
    bad = []
    for path, names in project_imports("sitl").items():
        for name in sorted(names):
            top = name.split(".")[0]
            if top == "harness":
                bad.append(f"{path} imports {name}")
            elif top == "companion":
                seen.add(name)
                # "from companion.mavlink_codec import MavCodec" also yields companion.mavlink_codec.MavCodec
                if name not in allowed and name.rsplit(".", 1)[0] not in allowed - {"companion"}:
                    bad.append(f"{path} imports {name}")
    assert bad == []
    # The arrow exists (sitl speaks the companion's wire format); if it vanished, update DESIGN.md.
    assert {"companion.mavlink_codec", "companion.frames"} <= seen


def test_the_walk_sees_late_and_relative_imports(tmp_path):
    """The checker itself, on a made-up package: an import inside a function, a relative one and
    a "from package import module" are all found."""
    pkg = tmp_path / "companion"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "probe.py").write_text("def f():\n    from sitl.world import World\n    return World\nfrom .frames import GeoRef\n")
    (pkg / "sub" / "deep.py").write_text("from ..frames import wrap_pi\nfrom harness import fly\n")
    assert {"sitl.world", "companion.frames"} <= imports_of(pkg / "probe.py", tmp_path)
    assert {"companion.frames", "harness.fly"} <= imports_of(pkg / "sub" / "deep.py", tmp_path)
    assert _offending("companion", ("sitl", "harness"), tmp_path) == [
        "companion/probe.py imports sitl.world", "companion/probe.py imports sitl.world.World",
        "companion/sub/deep.py imports harness", "companion/sub/deep.py imports harness.fly"]


def test_harness_is_a_package_of_its_own():
    """The lockstep driver and its campaign tools live in harness/, not in the vehicle package."""
    for name in ("fly.py", "camera.py", "campaign.py", "report.py", "demo_plot.py"):
        assert (ROOT / "harness" / name).is_file(), name
    for gone in ("harness.py", "harness_vision.py", "campaign.py", "campaign_report.py", "demo_plot.py"):
        assert not (ROOT / "companion" / gone).exists(), gone


@pytest.mark.parametrize("core,forbidden", [
    ("estimation", ("vision", "guidance")),   # the filters know only measurements and config
    ("vision", ("guidance",)),                # vision hands measurements to the core, never asks it
    ("guidance", ("vision",)),                # guidance flies on estimates, not on pixels
])
def test_core_layers_point_one_way(core, forbidden):
    """DESIGN.md's table inside the core: vision -> estimation.measurements, guidance -> estimation."""
    assert _offending(core, forbidden) == []
