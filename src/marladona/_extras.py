"""Optional dependencies: the ONNX export (``marladona[onnx]``) and the ecosystem adapters (``marladona[adapters]``)
are imported only when used, with a message naming the extra to install when they are missing."""

from __future__ import annotations

import importlib
from types import ModuleType


def require(module: str, extra: str, feature: str) -> ModuleType:
    """Import ``module``, or raise an ``ImportError`` saying that ``feature`` needs ``pip install marladona[extra]``."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise ImportError(f"{feature} needs the optional package {module.split('.')[0]!r}, which is not installed; "
                          f"install it with: pip install 'marladona[{extra}]'") from exc
