"""The one data-set reader of the detector: ``mgbt train``, ``mgbt eval``, ``mgbt data check``
and the tests read every data set through it. A torch Dataset and augmentation follow.

This module gathers the reader's public names; each job is a module of its own:

=====================================  ===========================================================
:mod:`mgbt.perception.datasets`        the folder: layouts (YOLO-OBB, DOTA, frame folders),
                                       data.yaml -- :class:`DataSet`, :func:`open_dataset`,
                                       :func:`label_files`, ``DATASET_INPUTS``, ``LABEL_FORMATS``
:mod:`mgbt.perception.samples`         a split's samples and their input source --
                                       :class:`Sample`, :func:`read_split`
:mod:`mgbt.perception.label_formats`   label lines -- :func:`parse_yolo_obb`, :func:`parse_dota`
:mod:`mgbt.perception.image_files`     image and depth files -- :func:`read_image`,
                                       :func:`read_depth`, ``IMAGE_EXTS``, ``DEPTH_EXTS``
:mod:`mgbt.perception.sample_input`    a sample's model input and the checks of stored GBD --
                                       :func:`sample_frame`, :func:`load_input`,
                                       :func:`has_geometry`, :func:`check_depth_range`,
                                       :func:`check_channel_order`
:mod:`mgbt.perception.scales`          the network size of training frames --
                                       :class:`ObjectsScale`, :func:`network_long_sides`,
                                       :func:`network_scales`, :class:`TableScaleCache`
:mod:`mgbt.perception.augment`         the box-exact affine augmentation --
                                       :func:`augment_affine`, :func:`warp_boxes`
:mod:`mgbt.perception.torch_dataset`   the torch Dataset -- :class:`ObbDataset`, :func:`collate`
=====================================  ===========================================================

Every problem is one :class:`~mgbt.errors.MgbtError` line naming the file (``mgbt data
check`` lists them all: ``read_split(..., problems=[])``). Callers import from here (and a
test replaces :func:`open_dataset` here to see that no data set is read).
"""

from __future__ import annotations

# Re-exports: the names beyond __all__ (as before the split) are imported by name where needed.
from .augment import augment_affine, warp_boxes  # noqa: F401
from .datasets import DATASET_INPUTS, LABEL_FORMATS, MAX_YAML_NODES, DataSet, label_files, open_dataset  # noqa: F401
from .image_files import DEPTH_EXTS, IMAGE_EXTS, read_depth, read_image  # noqa: F401
from .label_formats import parse_dota, parse_yolo_obb
from .sample_input import check_channel_order, check_depth_range, has_geometry, load_input, sample_frame  # noqa: F401
from .samples import Sample, read_split
from .scales import ObjectsScale, TableScaleCache, network_long_sides, network_scales  # noqa: F401
from .torch_dataset import ObbDataset, collate

__all__ = [
    "Sample",
    "DataSet",
    "open_dataset",
    "read_split",
    "label_files",
    "parse_yolo_obb",
    "parse_dota",
    "read_image",
    "read_depth",
    "sample_frame",
    "load_input",
    "check_channel_order",
    "check_depth_range",
    "augment_affine",
    "ObbDataset",
    "collate",
]
