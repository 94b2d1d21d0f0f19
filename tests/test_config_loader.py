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
