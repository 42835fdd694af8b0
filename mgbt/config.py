"""Typed configuration: every threshold of the paper, the gripper, the detector.

The YAML files in ``configs/`` (``mgbt/resources/configs``) are validated against the
pydantic models below: an unknown key, a wrong type or an out-of-range value fails with
the file and the key path (``configs/x.yaml: rigid.collision_threshold: ...``).
Overrides come from the command line as ``--set rigid.collision_threshold=80``; their
values are parsed as YAML scalars (``safe_load``), so ``80``, ``0.03``, ``true``,
``[10, 30]`` and ``paper`` all work.

Every section is its own model, so that each part of the code reads only its section.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any, Iterable, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from mgbt.errors import ConfigError

RESOURCES = Path(__file__).resolve().parent / "resources"
CONFIG_DIR = RESOURCES / "configs"
TREE_DIR = RESOURCES / "trees"
DEFAULT_CONFIG = CONFIG_DIR / "default.yaml"


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


class ClassSpec(_Section):
    """One detection class. ``covered`` marks the paper's "specific objects" (sob)."""

    name: str = Field(min_length=1)
    covered: bool = False
    shape: Literal["box", "cylinder"] = "box"


def _default_classes() -> list[ClassSpec]:
    return [
        ClassSpec(name="toothpaste", covered=False, shape="box"),
        ClassSpec(name="box", covered=False, shape="box"),
        ClassSpec(name="can", covered=False, shape="cylinder"),
        ClassSpec(name="covered_rectangle", covered=True, shape="box"),
        ClassSpec(name="covered_cylinder", covered=True, shape="cylinder"),
    ]


class TableConfig(_Section):
    """Table plane by RANSAC (DESIGN §2: found in the data, never assumed)."""

    ransac_distance_m: float = Field(0.004, gt=0, le=0.1)
    ransac_iterations: int = Field(200, ge=10, le=100000)
    sample_points: int = Field(20000, ge=100)
    above_table_m: float = Field(0.006, ge=0, le=0.2)  # points higher than this are "above the table"
    seed: int = 0


class LiftConfig(_Section):
    """Mapping a 2D rotated box to its 3D points and 3D rotated box (paper §III-C)."""

    trim_quantile: float = Field(0.02, ge=0, lt=0.5)  # drop stray points of neighbours
    min_points: int = Field(30, ge=1)
    box_shrink: float = Field(1.0, gt=0, le=2.0)  # scale the 2D box before selecting points


class GripperConfig(_Section):
    """Two-finger parallel gripper (Robotiq 2F-85-like defaults)."""

    max_opening_m: float = Field(0.085, gt=0, le=1.0)
    finger_thickness_m: float = Field(0.010, gt=0, le=0.1)  # along the closing axis
    finger_width_m: float = Field(0.022, gt=0, le=0.2)  # across the closing axis
    finger_depth_m: float = Field(0.040, gt=0, le=0.3)  # how far fingers reach below the palm


class RigidConfig(_Section):
    """Rigid grasps by PCA with finger-box collision counting (paper §III-C, §IV-C)."""

    collision_threshold: int = Field(60, ge=0)  # C_T: a finger box with <= C_T points is free
    opening_factor: float = Field(1.5, gt=0)  # opening = 1.5 w_r
    sample_offset: float = Field(0.3, ge=0, le=0.5)  # samples at P_c and P_c +- 0.3 h_r
    rotated_opening_factor: float = Field(1.2, gt=0)  # rotate-90: opening = 1.2 h_r
    depth_fraction: float = Field(0.5, ge=0, le=1)  # grasp this fraction of the height below the top
    table_clearance_m: float = Field(0.005, ge=0, le=0.1)  # fingertips stay this far above the table
    fixed_opening_m: float | None = Field(None, gt=0)  # ablation: a fixed opening instead of 1.5 w_r
    collision_test: bool = True  # ablation: off = the first sample is always taken


class WrinkleConfig(_Section):
    """Wrinkle (ridge) detection on the towel surface (paper §III-C, ref. [wang2019picking])."""

    grid_m: float = Field(0.004, gt=0, le=0.05)  # height-map cell size
    smooth_m: float = Field(0.025, gt=0, le=0.5)  # scale of the local surface a ridge stands above
    min_prominence_m: float = Field(0.003, ge=0, le=0.1)
    min_points: int = Field(40, ge=1)
    max_wrinkles: int = Field(10, ge=1)


class TowelConfig(_Section):
    """Towel grasps on wrinkles, covered objects excluded (paper §III-C, §IV-B)."""

    opening_m: float = Field(0.030, gt=0)  # g_w
    rigid_expand: float = Field(1.5, gt=0)  # C'(rob): rigid boxes grown 1.5x in w and h
    covered_expand: float = Field(1.0, gt=0)  # C(sob): covered boxes as detected
    exclusion_margin_m: float = Field(0.02, ge=0)  # never grasp a wrinkle this close to an excluded region
    press_depth_m: float = Field(0.01, ge=0, le=0.1)  # grasp point this far into the cloth
    exclusion: bool = True  # ablation: off = grasp wrinkles anywhere
    wrinkle: WrinkleConfig = WrinkleConfig()


class PushConfig(_Section):
    """Push fallback (paper §IV-C, "the second solution")."""

    start_offset: float = Field(0.5, gt=0)  # P_start = P_c + n 0.5 h_r, P_end = P_c
    direction: Literal["main_axis", "away_from_neighbour"] = "main_axis"


class DetectorConfig(_Section):
    """Rotated-box detector (paper §III-B, §IV-A)."""

    kind: Literal["yolo", "labels"] = "labels"
    weights: str | None = None  # None: the weights shipped with the package
    input: Literal["gbd", "rgb", "rgbd"] = "gbd"  # Green-Blue-Depth, as the paper
    angle_mode: Literal["regress", "paper"] = "regress"
    anchor_angles_deg: list[float] = Field(default_factory=lambda: [10.0 + 20.0 * i for i in range(9)])
    image_size: int = Field(320, ge=32, le=2048)
    score_threshold: float = Field(0.3, ge=0, le=1)
    nms_threshold: float = Field(0.3, ge=0, le=1)  # rotated NMS by ArIOU
    nms_metric: Literal["ariou", "iou"] = "ariou"
    num_threads: int = Field(2, ge=1, le=256)
    depth_range_m: float = Field(0.15, gt=0, le=2.0)  # height above the table mapped to the depth channel

    @field_validator("anchor_angles_deg")
    @classmethod
    def _angles_in_range(cls, v: list[float]) -> list[float]:
        if not v:
            raise ValueError("needs at least one angle")
        for a in v:
            if not 0 <= a < 180:
                raise ValueError(f"angle {a} is outside [0, 180)")
        return v


class PlannerConfig(_Section):
    """The behaviour tree and its bounds."""

    tree: str = "mixed_grasp.xml"  # a path, or a name in the package's trees/
    max_ticks: int = Field(500, ge=1, le=100000)


class SimConfig(_Section):
    """Synthetic scenes (mgbt synth)."""

    covered_visible_fraction: float = Field(0.3, ge=0, le=1)  # below this visible share: covered


class Config(_Section):
    classes: list[ClassSpec] = Field(default_factory=_default_classes)
    table: TableConfig = TableConfig()
    lift: LiftConfig = LiftConfig()
    gripper: GripperConfig = GripperConfig()
    rigid: RigidConfig = RigidConfig()
    towel: TowelConfig = TowelConfig()
    push: PushConfig = PushConfig()
    detector: DetectorConfig = DetectorConfig()
    planner: PlannerConfig = PlannerConfig()
    sim: SimConfig = SimConfig()

    @model_validator(mode="after")
    def _unique_class_names(self) -> "Config":
        names = [c.name for c in self.classes]
        if len(set(names)) != len(names):
            raise ValueError(f"classes: duplicate names in {names}")
        return self

    # ---- convenience -------------------------------------------------------------
    @property
    def class_names(self) -> list[str]:
        return [c.name for c in self.classes]

    def is_covered_class(self, index: int) -> bool:
        return 0 <= index < len(self.classes) and self.classes[index].covered


def _format_error(source: str, err: ValidationError) -> str:
    first = err.errors()[0]
    loc = ".".join(str(p) for p in first["loc"]) or "(top level)"
    msg = first["msg"]
    if first["type"] == "extra_forbidden":
        msg = "unknown key"
    value = first.get("input")
    shown = "" if first["type"] in ("extra_forbidden", "missing") else f" (got {value!r})"
    if len(shown) > 80:
        shown = shown[:77] + "...)"
    more = f" [+{len(err.errors()) - 1} more]" if len(err.errors()) > 1 else ""
    return f"{source}: {loc}: {msg}{shown}{more}"


def _read_yaml(path: Path) -> dict[str, Any]:
    if not path.exists():
        raise ConfigError(f"{path}: no such config file")
    if not path.is_file():
        raise ConfigError(f"{path}: not a file")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{path}: not valid YAML{where}") from None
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
