"""The contract of issue 35's world options: with them off, frames stay byte for byte what
they were. The hashes were computed on the code before the options existed (commit db7e4b6)."""

from __future__ import annotations

import hashlib
import json

import numpy as np

from mgbt.sim.dataset import SynthOptions, data_yaml, make_frame
from mgbt.sim.scene import KINDS
from mgbt.sim.synth import DEFAULT_CLASS_NAMES
from tests.sim.simframes import SMALL


def frame_digest(sf) -> str:
    """sha256 of a frame's arrays (depth, rgb, instance ids, boxes, classes) and scene JSON."""
    h = hashlib.sha256()
    for a in (sf.render.depth, sf.render.rgb, sf.render.instance_ids, sf.gt_rboxes, sf.gt_classes):
        a = np.ascontiguousarray(a)
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
    h.update(json.dumps(sf.scene_json, sort_keys=False).encode())
    return h.hexdigest()


def options(sensor: str = "structured", **kw) -> SynthOptions:
    return SynthOptions(
        out="/tmp/unused", seed=35, params=SMALL, kinds=KINDS, val_fraction=0.1, noise=True,
        class_names=DEFAULT_CLASS_NAMES, covered_visible_fraction=1.0, depth_range_m=0.15, sensor=sensor, **kw,
    )


#: (sensor, frame index) -> digest, from the unchanged code
EXPECTED: dict[tuple[str, int], str] = {
    ("structured", 0): "5961d943e9bb31f411db88f84403895aa01c74c4238f06180dff86877c413bb6",  # crowded_rigid
    ("structured", 1): "e4191bc1068e68bc75dc4acfbff746224ee62a8aa9d519b2c451e837e4dd2f9e",  # towel_only
    ("structured", 2): "460a185e6414a98643c3d44587605278b32c63451bea2e54558317fbd501577d",  # clear_rigid
    ("structured", 5): "aa002cc00051ade18495f94646e00509a6b1346a1af3b3f6fcd597534fb20def",  # covered, hard case
    ("structured", 6): "16ca8f7baa49e2cfcca4e83aae6289ae99bcd09fbc48e2213f4752847a16cba1",  # covered
    ("stereo", 4): "e5c0ac565b67d7700eda5b554d6bd87ec0f1d7f149876f262fb5932f632ac1dd",  # crowded_rigid
}


def test_frames_with_the_world_options_off_are_byte_identical() -> None:
    got = {(s, i): frame_digest(make_frame(i, options(s))) for s, i in EXPECTED}
    assert got == EXPECTED


def test_data_yaml_with_the_world_options_off_is_unchanged() -> None:
    from pathlib import Path

    doc = data_yaml(Path("/tmp/unused"), options())
    assert hashlib.sha256(json.dumps(doc).encode()).hexdigest() == EXPECTED_YAML


EXPECTED_YAML = "9abbde94fc05fd08d24b12dbf64efc87ff6a253151c0854e51c43489b19df68c"
