"""The py_trees range the package pins is the one the tree loader works with (issue 15).

The loader calls the experimental XML parser's building blocks and its ports API. Checked
by hand against the registry's releases (each installed with ``pip install --no-deps
--target`` and put first on ``PYTHONPATH``): 2.2.3, 2.3.0 and 2.4.0 have no
``py_trees.parsers`` at all; with 2.5.0 ``tests/executive/test_tree_loader.py`` fails
(``PortsMixin.input_ports`` raises ``NotImplementedError`` for ports declared as
``INPUT_PORTS``, and ``build_subtree_remapping`` has no ``bt_index`` parameter); 2.6.0
passes. So ``pyproject.toml`` pins ``py_trees>=2.6,<2.7``. These tests keep the pin, the
loader's own check and the API the loader calls in step, and show that an out-of-range
py_trees is one line, not a traceback from inside the parser.
"""

from __future__ import annotations

import inspect
import re
from pathlib import Path

import pytest

from mgbt.errors import MgbtError
from mgbt.executive import loader

PYPROJECT = Path(__file__).resolve().parents[2] / "pyproject.toml"


def test_the_pin_in_pyproject_is_the_loaders_range() -> None:
    pins = re.findall(r'"py_trees([^"]*)"', PYPROJECT.read_text(encoding="utf-8"))
    assert pins == [loader.py_trees_range()[len("py_trees"):]], pins


def test_the_installed_py_trees_is_in_the_range() -> None:
    import py_trees

    loader.check_py_trees()  # no error
    major, minor = (int(x) for x in py_trees.version.__version__.split(".")[:2])
    assert loader.PY_TREES_MIN <= (major, minor) < loader.PY_TREES_BELOW


def test_the_parser_api_the_loader_calls_is_there() -> None:
    """What ``loader._build`` passes, by name and position, and the ports API the
    behaviours rely on (the two things 2.5.0 lacks)."""
    from py_trees.parsers import behaviour_tree_xml as bx
    from py_trees.ports import PortInformation, PortsMixin

    params = list(inspect.signature(bx.build_subtree_remapping).parameters)
    assert params[:4] == ["elem", "bt_index", "remapping_table", "parent_namespace"], params
    params = set(inspect.signature(bx.build_tree_from_xml).parameters)
    assert {"remapping_table", "node_registry", "bt_index", "subtree_namespace", "parent_names_str"} <= params

    class Leaf(PortsMixin):
        INPUT_PORTS = {"a": PortInformation(data_type=int, required=True)}
        OUTPUT_PORTS = {"b": PortInformation(data_type=int, required=True)}

    assert set(Leaf.input_ports()) == {"a"} and set(Leaf.output_ports()) == {"b"}


@pytest.mark.parametrize("version", ["2.5.0", "2.2.3", "2.7.0", "3.0.1", "unknown"])
def test_a_py_trees_out_of_range_is_one_line(version) -> None:
    with pytest.raises(MgbtError) as exc:
        loader.check_py_trees(version)
    msg = str(exc.value)
    assert msg.startswith(f"py_trees {version} is installed") and "py_trees>=2.6,<2.7" in msg and "\n" not in msg


def test_load_tree_checks_the_version_first(monkeypatch) -> None:
    import py_trees

    from mgbt.config import load_config, resolve_tree_path

    monkeypatch.setattr(py_trees.version, "__version__", "2.5.0")
    with pytest.raises(MgbtError, match=r"py_trees 2\.5\.0 is installed"):
        loader.load_tree(resolve_tree_path(load_config()))
