"""How a leaf of the tree declares what it takes: its parameters (XML attributes, constants
parsed once: :class:`Param`) and its ports (blackboard keys it reads and writes)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from py_trees.ports import PortInformation

__all__ = ["Param", "in_port", "out_port"]

_REQUIRED = object()


@dataclass(frozen=True)
class Param:
    """A parameter given as an XML attribute (a constant, not a blackboard key)."""

    kind: type
    default: Any = _REQUIRED
    help: str = ""

    @property
    def required(self) -> bool:
        return self.default is _REQUIRED

    def parse(self, text: Any) -> Any:
        """``text`` (an XML attribute) -> value; ValueError with a readable message."""
        if not isinstance(text, str):
            if isinstance(text, self.kind):
                return text
            raise ValueError(f"expected {self.kind.__name__}, got {type(text).__name__}")
        t = text.strip()
        if self.kind is bool:
            low = t.lower()
            if low in ("true", "1"):
                return True
            if low in ("false", "0"):
                return False
            raise ValueError(f"{text!r} is not a boolean (true or false)")
        if self.kind is int:
            try:
                return int(t)
            except ValueError:
                raise ValueError(f"{text!r} is not an integer") from None
        if self.kind is float:
            try:
                return float(t)
            except ValueError:
                raise ValueError(f"{text!r} is not a number") from None
        if self.kind is str:
            if not t:
                raise ValueError("is empty")
            return t
        raise ValueError(f"unsupported parameter type {self.kind.__name__}")


def in_port(description: str, required: bool = True) -> PortInformation:
    """An input port of a leaf: a blackboard key it reads."""
    return PortInformation(data_type=object, required=required, description=description)


def out_port(description: str) -> PortInformation:
    """An output port of a leaf: a blackboard key it writes."""
    return PortInformation(data_type=object, required=True, description=description)
