"""Config files: a bad file stops start-up with one line naming file, key and expectation."""

from dataclasses import dataclass, field
from typing import Literal, Optional

import pytest

from config.loader import ConfigError, load_config, param


@dataclass(frozen=True)
class Inner:
    rate_hz: float = param(50.0, min=1.0, max=1000.0, unit="Hz")
    mode: Literal["a", "b"] = "a"


@dataclass(frozen=True)
class Outer:
    name: str = "x"
    count: int = param(3, min=0)
    vec: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inner: Inner = field(default_factory=Inner)
    opt: Optional[float] = None


def _write(tmp_path, text):
    p = tmp_path / "c.yaml"
    p.write_text(text)
    return p


def test_good_file(tmp_path):
    cfg = load_config(_write(tmp_path, "count: 5\nvec: [1, 2, 3]\ninner: {rate_hz: 20}\n"), Outer)
    assert cfg.count == 5 and cfg.vec == (1.0, 2.0, 3.0) and cfg.inner.rate_hz == 20.0


@pytest.mark.parametrize(
    "text, key, words",
    [
        ("bogus: 1\n", "bogus", "unknown key"),
        ("count: 1.5\n", "count", "integer"),
        ("count: -1\n", "count", ">= 0"),
        ("inner: {rate_hz: 5000}\n", "inner.rate_hz", "[1.0, 1000.0] Hz"),
        ("inner: {mode: c}\n", "inner.mode", "one of"),
        ("vec: [1, 2]\n", "vec", "3 values"),
        ("name: [1]\n", "name", "string"),
        ("count: [\n", "line", "invalid YAML"),
    ],
)
def test_bad_files_name_file_key_expectation(tmp_path, text, key, words):
    p = _write(tmp_path, text)
    with pytest.raises(ConfigError) as ei:
        load_config(p, Outer)
    msg = str(ei.value)
    assert str(p) in msg and key in msg and words in msg
    assert "\n" not in msg


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="file not found"):
        load_config(tmp_path / "nope.yaml", Outer)


def test_config_error_survives_pickling():
    import pickle

    err = ConfigError("f.yaml", "a.b", "expected a number")
    back = pickle.loads(pickle.dumps(err))
    assert isinstance(back, ConfigError) and str(back) == str(err) and back.key == "a.b"


@pytest.mark.parametrize(
    "text, key, lines",
    [
        ("count: 1\nname: a\ncount: 2\n", "count", (3, 1)),
        ("inner:\n  rate_hz: 10\n  mode: a\n  rate_hz: 20\n", "inner.rate_hz", (4, 2)),
        ("inner: {rate_hz: 10, rate_hz: 20}\n", "inner.rate_hz", (1, 1)),
    ],
)
def test_duplicate_keys_are_refused_with_file_line_and_key(tmp_path, text, key, lines):
    """PyYAML keeps the last of two equal keys silently; a config must not fly with whichever came second."""
    p = _write(tmp_path, text)
    with pytest.raises(ConfigError) as ei:
        load_config(p, Outer)
    msg = str(ei.value)
    assert msg.startswith(f"{p}: {key}: duplicate key at line {lines[0]} (first at line {lines[1]})"), msg
    assert ei.value.key == key


def test_duplicate_keys_in_lists_and_merges(tmp_path):
    from config.loader import load_yaml

    p = _write(tmp_path, "tags:\n  - {id: 1, size_m: 0.2}\n  - {id: 2, id: 3}\n")
    with pytest.raises(ConfigError, match=r"tags\[1\]\.id: duplicate key at line 3"):
        load_yaml(p)
    # a key merged in with << may be overridden: that is what a merge is for
    p = _write(tmp_path, "base: &b {count: 1, name: x}\nmerged:\n  <<: *b\n  count: 2\n")
    assert load_yaml(p)["merged"] == {"count": 2, "name": "x"}


def test_every_shipped_yaml_loads_with_unique_keys():
    """Configs, scenarios, vehicles, cameras, pads, examples: all go through load_yaml."""
    from config.loader import CONFIG_DIR, load_yaml

    files = sorted(CONFIG_DIR.rglob("*.yaml"))
    assert len(files) > 30
    for f in files:
        assert isinstance(load_yaml(f), dict)
