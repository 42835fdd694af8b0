"""The bench's scenes: held-out synthetic scenes drawn in memory, or frames read from a folder.

Frame ``i`` of seed ``S`` is drawn from ``numpy.random.default_rng([S, i])``, as ``mgbt synth``
draws its data sets; scenes are generated one at a time, so memory stays flat for any N.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Sequence

from mgbt.errors import MgbtError

__all__ = ["Scene", "synth_options", "generate_scenes", "read_scenes"]


@dataclass
class Scene:
    """One benchmark scene: a frame with its ground truth; a generated one also keeps the
    drawn :class:`~mgbt.sim.scene.Scene` (``template``: camera, table, looks) and its
    ``(seed, index)``, so that a state of its world can be rendered again (the physics judge
    plans the frame after a push: :mod:`mgbt.sim.physics.after_push`)."""

    name: str
    kind: str
    hard_case: bool
    frame: Any
    template: Any = None
    seed_index: tuple[int, int] | None = None


def _class_names(cfg: Any) -> tuple[str, ...]:
    return tuple(cfg.class_names)


def synth_options(
    seed: int, cfg: Any, kinds: Sequence[str] | None = None, noise: bool = True, camera: str | None = None
) -> Any:
    """What ``mgbt synth`` would draw scenes of ``seed`` with (no files written); ``camera``:
    a preset of :mod:`mgbt.sim.cameras` (its camera and its sensor) in place of the default camera."""
    from mgbt.sim.dataset import SynthOptions, restricted_params
    from mgbt.sim.scene import KINDS, SceneParams

    params = SceneParams()
    if kinds:
        params = restricted_params(params, kinds)
    extra: dict = {}
    if camera is not None:
        from mgbt.sim.cameras import camera_preset, preset_params

        params = preset_params(camera, params)
        extra = {"sensor": camera_preset(camera).sensor, "camera": camera}
    return SynthOptions(
        out="",
        seed=int(seed),
        params=params,
        kinds=tuple(kinds) if kinds else KINDS,
        val_fraction=0.0,
        noise=noise,
        class_names=_class_names(cfg),
        covered_visible_fraction=float(cfg.sim.covered_visible_fraction),
        depth_range_m=float(cfg.detector.depth_range_m),
        write_frames=False,
        **extra,
    )


def generate_scenes(
    n: int, seed: int, cfg: Any, kinds: Sequence[str] | None = None, noise: bool = True, camera: str | None = None,
    average: int = 1,
) -> Iterator[Scene]:
    """Scenes ``0 .. n-1`` of ``seed``, drawn and rendered in memory as ``mgbt synth`` would
    (``mgbt synth --camera`` with ``camera``); with ``average`` > 1 each frame is the mean of
    that many looks by the still camera (:func:`mgbt.sim.dataset.make_looks`), as ``mgbt plan
    --average N`` plans."""
    from mgbt.sim.dataset import looks_frame

    opts = synth_options(seed, cfg, kinds, noise, camera)
    for i in range(int(n)):
        name = f"seed{seed}_{i:06d}.npz"
        sf, frame = looks_frame(i, opts, average, name)
        yield Scene(name, str(sf.scene.kind), bool(sf.scene.hard_case), frame, sf.scene, (int(seed), i))


def read_scenes(data: Path, n: int | None = None, kinds: Sequence[str] | None = None) -> Iterator[Scene]:
    """Frames (``*.npz``, searched recursively, sorted) that carry a ``scene`` JSON."""
    from mgbt.frame import load_frame

    data = Path(data)
    if data.is_file():
        paths = [data]
    elif data.is_dir():
        paths = sorted(p for p in data.rglob("*.npz") if not p.name.startswith("."))
    else:
        raise MgbtError(f"{data}: no such file or folder")
    if not paths:
        raise MgbtError(f"{data}: holds no .npz frames")
    count = 0
    for p in paths:
        if n is not None and count >= n:
            return
        frame = load_frame(p)
        if frame.scene is None:
            raise MgbtError(f"{p}: scene: missing; the benchmark judges plans on a frame's ground truth")
        kind = str(frame.scene.get("kind", "unknown"))
        if kinds and kind not in kinds:
            continue
        count += 1
        yield Scene(p.name, kind, bool(frame.scene.get("hard_case", False)), frame)

