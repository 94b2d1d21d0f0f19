"""YAML -> validated frozen dataclasses.

Every layer declares its own configuration as frozen dataclasses whose fields
carry their valid range and unit through :func:`param`; this module turns a
YAML mapping into such a dataclass and refuses anything it does not
understand.  The error always names the file, the dotted key and what was
expected, so a user reading one line knows what to fix.

Supported field types: ``bool``, ``int``, ``float``, ``str``, ``Literal[...]``,
``tuple[float, ...]`` / ``tuple[float, float, float]`` (any element type
above), ``Optional[X]``, nested dataclasses and ``tuple[Dataclass, ...]``.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import types
import typing
from pathlib import Path
from typing import Any, Literal, TypeVar, Union, get_args, get_origin, get_type_hints

import yaml

T = TypeVar("T")

CONFIG_DIR = Path(__file__).resolve().parent


class ConfigError(ValueError):
    """A configuration file is unusable. ``str(err)`` is the one-line message."""

    def __init__(self, source: str, key: str, expected: str) -> None:
        self.source = source
        self.key = key
        self.expected = expected
        where = f"{source}: {key}" if key else source
        super().__init__(f"{where}: {expected}")

    def __reduce__(self) -> tuple[type, tuple[str, str, str]]:
        # Rebuild from the three parts, so the error crosses process pools (campaigns).
        return (type(self), (self.source, self.key, self.expected))


def param(
    default: Any = dataclasses.MISSING,
    *,
    min: float | None = None,  # noqa: A002 - reads naturally at the call site
    max: float | None = None,  # noqa: A002
    unit: str = "",
    doc: str = "",
    default_factory: Any = dataclasses.MISSING,
) -> Any:
    """A dataclass field with a valid range and a unit (checked on load)."""
    meta = {"min": min, "max": max, "unit": unit, "doc": doc}
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _type_name(tp: Any) -> str:
    origin = get_origin(tp)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(tp))
    if origin in (Union, types.UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        return " or ".join(_type_name(a) for a in args) + " or null"
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_type_name(args[0])}"
        return f"a list of {len(args)} values ({', '.join(_type_name(a) for a in args)})"
    if dataclasses.is_dataclass(tp):
        return f"a mapping ({tp.__name__})"
    return {bool: "true/false", int: "an integer", float: "a number", str: "a string"}.get(
        tp, getattr(tp, "__name__", str(tp))
    )


def _convert(tp: Any, value: Any, source: str, key: str, meta: dict[str, Any]) -> Any:
    origin = get_origin(tp)
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        non_none = [a for a in args if a is not type(None)]
        errors = []
        for a in non_none:
            try:
                return _convert(a, value, source, key, meta)
            except ConfigError as err:
                errors.append(err)
        if len(errors) == 1:
            # "x or null" and x was meant: its own error says why (e.g. out of range, or which element
            # of a list), plus "or null" when it is about the value itself
            err = errors[0]
            if err.key == key and ", got " in err.expected:
                want, got = err.expected.split(", got ", 1)
                raise ConfigError(source, key, f"{want} or null, got {got}")
            raise err
        raise ConfigError(source, key, f"expected {_type_name(tp)}, got {value!r}")
    if origin is Literal:
        if value not in get_args(tp):
            raise ConfigError(source, key, f"expected {_type_name(tp)}, got {value!r}")
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(source, key, f"expected {_type_name(tp)}, got {value!r}")
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            elem_types = [args[0]] * len(value)
        else:
            if len(value) != len(args):
                raise ConfigError(
                    source, key, f"expected {_type_name(tp)}, got {len(value)} values"
                )
            elem_types = list(args)
        return tuple(
            _convert(et, v, source, f"{key}[{i}]", meta) for i, (et, v) in enumerate(zip(elem_types, value))
        )
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(source, key, f"expected {_type_name(tp)}, got {value!r}")
        return from_dict(tp, value, source=source, prefix=key)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(source, key, f"expected true/false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(source, key, f"expected an integer{_range_text(meta)}, got {value!r}")
        _check_range(value, source, key, meta)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(source, key, f"expected a number{_range_text(meta)}, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(source, key, f"expected a finite number, got {value!r}")
        _check_range(value, source, key, meta)
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(source, key, f"expected a string, got {value!r}")
        return value
    raise TypeError(f"config.loader: unsupported field type {tp!r} at {key}")


def _range_text(meta: dict[str, Any]) -> str:
    lo, hi, unit = meta.get("min"), meta.get("max"), meta.get("unit") or ""
    unit = f" {unit}" if unit else ""
    if lo is not None and hi is not None:
        return f" in [{lo}, {hi}]{unit}"
    if lo is not None:
        return f" >= {lo}{unit}"
    if hi is not None:
        return f" <= {hi}{unit}"
    return unit and f" ({unit.strip()})"


def _check_range(value: float, source: str, key: str, meta: dict[str, Any]) -> None:
    lo, hi = meta.get("min"), meta.get("max")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise ConfigError(source, key, f"expected a number{_range_text(meta)}, got {value!r}")


def from_dict(cls: type[T], data: dict[str, Any], *, source: str = "<dict>", prefix: str = "") -> T:
    """Build dataclass ``cls`` from a mapping, validating every key."""
    if not isinstance(data, dict):
        raise ConfigError(source, prefix, f"expected a mapping ({cls.__name__}), got {data!r}")
    hints = get_type_hints(cls, globalns=vars(sys.modules[cls.__module__]))
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    for k in data:
        if k not in fields:
            known = ", ".join(sorted(fields))
            raise ConfigError(source, _join(prefix, str(k)), f"unknown key (known keys: {known})")
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        key = _join(prefix, name)
        if name in data:
            kwargs[name] = _convert(hints[name], data[name], source, key, dict(f.metadata))
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(source, key, f"missing required key ({_type_name(hints[name])})")
    try:
        obj = cls(**kwargs)
    except ConfigError:
        raise
    except (ValueError, TypeError) as err:  # __post_init__ cross-field checks
        raise ConfigError(source, prefix or cls.__name__, str(err)) from None
    return obj


def _join(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


_MERGE_TAG = "tag:yaml.org,2002:merge"


def parse_yaml(text: str, source: str) -> Any:
    """``yaml.safe_load`` that refuses a key given twice in one mapping.

    PyYAML keeps the last of two equal keys without a word, so a file with
    ``control_hz`` written twice flies with whichever came second.  Here that
    is a :class:`ConfigError` naming the file, the dotted key and both lines.
    Keys merged in with ``<<:`` may still be overridden (that is what a merge
    is for).  Syntax errors propagate as ``yaml.YAMLError`` for the caller to
    word.
    """
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_unique_keys(node, source, "", set())
        return loader.construct_document(node)
    finally:
        loader.dispose()


def _check_unique_keys(node: yaml.Node, source: str, path: str, seen_nodes: set[int]) -> None:
    if id(node) in seen_nodes:  # an alias to a node already walked (also ends recursive aliases)
        return
    seen_nodes.add(id(node))
    if isinstance(node, yaml.MappingNode):
        first_line: dict[tuple[str, str], int] = {}
        for k, v in node.value:
            if k.tag == _MERGE_TAG:
                continue
            if isinstance(k, yaml.ScalarNode):
                ident = (k.tag, k.value)  # resolved tag: "1" (a string) and 1 (an integer) are different keys
                key = _join(path, k.value)
                line = k.start_mark.line + 1
                if ident in first_line:
                    raise ConfigError(source, key, f"duplicate key at line {line} (first at line {first_line[ident]}); "
                                                   "give each key once")
                first_line[ident] = line
                _check_unique_keys(v, source, key, seen_nodes)
            else:
                _check_unique_keys(v, source, path, seen_nodes)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _check_unique_keys(item, source, f"{path}[{i}]", seen_nodes)


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping; any problem is a ConfigError naming the file."""
    p = Path(path)
    src = str(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(src, "", "file not found") from None
    except OSError as err:
        raise ConfigError(src, "", f"cannot read file ({err.strerror})") from None
    except UnicodeDecodeError:
        raise ConfigError(src, "", "not UTF-8 text") from None
    try:
        data = parse_yaml(text, src)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(src, where, f"invalid YAML ({getattr(err, 'problem', err)})") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(src, "", f"expected a YAML mapping at top level, got {type(data).__name__}")
    return data


def merge_config(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` on top of ``base``: mappings merge key by key, anything else replaces."""
    out = dict(base)
    for k, v in over.items():
        out[k] = merge_config(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def load_yaml_extending(path: str | Path, subdir: str = "", _chain: tuple[str, ...] = ()) -> dict[str, Any]:
    """:func:`load_yaml`, with a top-level ``extends: <name or path>`` resolved (:func:`apply_extends`,
    the base looked up next to this file first).  So a user's file says only what differs from, e.g.,
    ``lander_tuned``."""
    p = Path(path)
    return apply_extends(load_yaml(p), p.parent, str(path), subdir, _chain=_chain + (str(p.resolve()),))


def apply_extends(data: dict[str, Any], base_dir: Path, src: str, subdir: str = "", key_prefix: str = "",
                  _chain: tuple[str, ...] = ()) -> dict[str, Any]:
    """``data`` with its ``extends: <name or path>`` key resolved: the named file (in ``base_dir``, else
    under ``config/<subdir>``) is loaded first (its own ``extends`` too) and ``data``'s keys merge over
    it, section by section.  A missing base or a cycle is a ConfigError naming ``src`` and the
    ``<key_prefix>extends`` key.  ``data`` without the key is returned as it is."""
    data = dict(data)
    base_name = data.pop("extends", None)
    if base_name is None:
        return data
    key = f"{key_prefix}extends"
    if not isinstance(base_name, str) or not base_name.strip():
        raise ConfigError(src, key, f"expected the name or path of a config file, got {base_name!r}")
    cand = Path(base_dir) / base_name
    base = next((c for c in (cand, cand.with_name(cand.name + ".yaml")) if c.is_file()), None)
    if base is None:
        base = resolve(base_name, subdir)
    if not base.is_file():
        where = CONFIG_DIR / subdir if subdir else CONFIG_DIR
        raise ConfigError(src, key, f"no such config file {base_name!r} (looked in {base_dir} and in {where})")
    if str(base.resolve()) in _chain:
        raise ConfigError(src, key, f"{base_name!r} extends itself (a cycle through {base})")
    return merge_config(load_yaml_extending(base, subdir, _chain), data)


def load_config(path: str | Path, cls: type[T]) -> T:
    """Load YAML file ``path`` into the frozen dataclass ``cls``."""
    return from_dict(cls, load_yaml(path), source=str(path))


def to_dict(obj: Any) -> Any:
    """Dataclass -> plain YAML/JSON-able structures (tuples become lists)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    return obj


def resolve(name_or_path: str | Path, subdir: str = "") -> Path:
    """A path as given if it exists, else a file shipped in ``config/<subdir>``.

    Lets users say ``--scenario thesis`` or ``--scenario ./my.yaml``.
    """
    p = Path(name_or_path)
    if p.exists():
        return p
    base = CONFIG_DIR / subdir if subdir else CONFIG_DIR
    for cand in (base / p, base / f"{p}.yaml"):
        if cand.exists():
            return cand
    return p


def exit_on_config_error(err: ConfigError) -> typing.NoReturn:
    """The CLI contract: one line on stderr, exit status 2."""
    print(f"config error: {err}", file=sys.stderr)
    raise SystemExit(2)
