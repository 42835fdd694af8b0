"""Reading a configuration: the YAML file (duplicate keys refused), ``--set key.path=value``
overrides, one-line errors naming the file and the key path, the tree file a config names,
and the resolved config written back as YAML.
"""

from __future__ import annotations

import copy
import reprlib
from pathlib import Path
from typing import Any, Iterable

import yaml
from pydantic import ValidationError

from mgbt.errors import ConfigError
from mgbt.config.schema import Config

RESOURCES = Path(__file__).resolve().parents[1] / "resources"  # mgbt/resources


CONFIG_DIR = RESOURCES / "configs"


TREE_DIR = RESOURCES / "trees"


DEFAULT_CONFIG = CONFIG_DIR / "default.yaml"


_SHORT_REPR = reprlib.Repr()
_SHORT_REPR.maxlevel, _SHORT_REPR.maxlist, _SHORT_REPR.maxdict, _SHORT_REPR.maxstring = 3, 8, 8, 70


def _format_error(source: str, err: ValidationError) -> str:
    first = err.errors()[0]
    loc = ".".join(str(p) for p in first["loc"]) or "(top level)"
    msg = first["msg"]
    if first["type"] == "extra_forbidden":
        msg = "unknown key"
    value = first.get("input")
    # reprlib: bounded, so a YAML alias bomb (a billion shared elements) cannot hang the message
    shown = "" if first["type"] in ("extra_forbidden", "missing") else f" (got {_SHORT_REPR.repr(value)})"
    if len(shown) > 80:
        shown = shown[:77] + "...)"
    more = f" [+{len(err.errors()) - 1} more]" if len(err.errors()) > 1 else ""
    return f"{source}: {loc}: {msg}{shown}{more}"


class DuplicateKeyError(yaml.constructor.ConstructorError):
    """A mapping names one key twice: YAML keeps the last copy without a word."""


class _UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a key given twice in one mapping (merge keys ``<<``
    may still be overridden, as YAML means them to be)."""

    def construct_mapping(self, node, deep=False):  # type: ignore[override]
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                line = key_node.start_mark.line + 1
                try:
                    first = seen.get(key)
                except TypeError:  # an unhashable key: the base class reports it
                    continue
                if first is not None:
                    where = f"line {line}" if first == line else f"lines {first} and {line}"
                    raise DuplicateKeyError(None, None, f"key {_SHORT_REPR.repr(key)} given twice ({where})", key_node.start_mark)
                seen[key] = line
        return super().construct_mapping(node, deep=deep)


def safe_load_unique(text: str) -> Any:
    """``yaml.safe_load`` that raises :class:`DuplicateKeyError` on a key given twice in a mapping."""
    return yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass


def yaml_problem(exc: yaml.YAMLError) -> str:
    """A one-line reason for a YAML error: ``not valid YAML at line N`` or the duplicate key."""
    if isinstance(exc, DuplicateKeyError):
        return str(exc.problem)
    mark = getattr(exc, "problem_mark", None)
    return "not valid YAML" + (f" at line {mark.line + 1}" if mark is not None else "")


def _read_yaml(path: Path) -> dict[str, Any]:
    if not path.exists():
        raise ConfigError(f"{path}: no such config file")
    if not path.is_file():
        raise ConfigError(f"{path}: not a file")
    try:
        data = safe_load_unique(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: {yaml_problem(exc)}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read ({exc.__class__.__name__})") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of sections")
    return data


def parse_override(text: str) -> tuple[list[str], Any]:
    """``"rigid.collision_threshold=80"`` -> (["rigid", "collision_threshold"], 80)."""
    if "=" not in text:
        raise ConfigError(f"--set {text}: expected key.path=value")
    key, _, raw = text.partition("=")
    parts = [p for p in key.strip().split(".")]
    if not key.strip() or any(not p for p in parts):
        raise ConfigError(f"--set {text}: empty key")
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError:
        raise ConfigError(f"--set {text}: value is not a YAML scalar or list") from None
    return parts, value


def apply_overrides(data: dict[str, Any], overrides: Iterable[str]) -> dict[str, Any]:
    """Return a copy of ``data`` with each ``key.path=value`` set; keys are checked later."""
    out = copy.deepcopy(data)
    for text in overrides:
        parts, value = parse_override(text)
        node = out
        for p in parts[:-1]:
            nxt = node.get(p)
            if nxt is None:
                nxt = {}
                node[p] = nxt
            if not isinstance(nxt, dict):
                raise ConfigError(f"--set {text}: {p} is not a section")
            node = nxt
        node[parts[-1]] = value
    return out


def with_detector(overrides: Iterable[str], detector: str | None) -> list[str]:
    """``overrides`` plus ``detector.kind=<detector>`` when a ``--detector`` was given (it wins:
    it comes last)."""
    out = list(overrides)
    if detector is not None:
        out.append(f"detector.kind={detector}")
    return out


def workspace_polygon_override(text: str) -> str:
    """The ``workspace.polygon_px`` override of a pixel polygon written ``x0,y0,x1,y1,...``
    (``;`` may separate points; at least three, finite): ``mgbt plan --workspace`` and
    ``mgbt serve``'s ``?workspace=``.

    Raises:
        ValueError: why the text is no such polygon (one clause, without the text).
    """
    import math

    try:
        vals = [float(t) for t in text.replace(";", ",").split(",") if t.strip()]
    except ValueError:
        raise ValueError("expected pixel coordinates x0,y0,x1,y1,... (numbers)") from None
    if len(vals) < 6 or len(vals) % 2 or not all(math.isfinite(v) for v in vals):
        raise ValueError("expected at least three points x0,y0,x1,y1,x2,y2 (finite pixels)")
    pts = ",".join(f"[{x!r},{y!r}]" for x, y in zip(vals[0::2], vals[1::2]))
    return f"workspace.polygon_px=[{pts}]"


def load_config(path: str | Path | None = None, overrides: Iterable[str] = ()) -> Config:
    """Load and validate a config file (default: the packaged ``default.yaml``).

    Raises:
        ConfigError: one line naming the file (or ``--set``) and the key path.
    """
    cfg_path = Path(path) if path is not None else DEFAULT_CONFIG
    data = _read_yaml(cfg_path)
    overrides = list(overrides)
    merged = apply_overrides(data, overrides)
    try:
        cfg = Config.model_validate(merged)
    except ValidationError as err:
        # Blame --set when the file alone is valid.
        source = str(cfg_path)
        if overrides:
            try:
                Config.model_validate(data)
                source = "--set"
            except ValidationError:
                pass
        raise ConfigError(_format_error(source, err)) from None
    return cfg.model_copy(update={})


def config_source_dir(path: str | Path | None) -> Path:
    return (Path(path).resolve().parent) if path is not None else CONFIG_DIR


def resolve_tree_path(cfg: Config, config_path: str | Path | None = None, tree: str | None = None) -> Path:
    """Find the tree file: as given, else beside the config, else in the package's trees/."""
    name = tree if tree is not None else cfg.planner.tree
    candidate = Path(name)
    if candidate.is_absolute() or candidate.exists():
        return candidate
    for base in (config_source_dir(config_path), TREE_DIR):
        p = base / name
        if p.exists():
            return p
    return candidate  # the tree loader reports it missing, with this name


def dump_config(cfg: Config) -> str:
    """The resolved config as YAML (what ``mgbt config show`` prints)."""
    return yaml.safe_dump(cfg.model_dump(mode="json"), sort_keys=False, default_flow_style=None)
