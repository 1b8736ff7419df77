"""Lazy public names of a package (PEP 562): a package's `__init__` names what it offers without
importing it, so that importing one light module (say, the symbolic kinematics) does not import
the heavy ones beside it (the MuJoCo model)."""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable


def lazy_exports(package: str, exports: dict[str, str]) -> tuple[Callable, Callable, list[str]]:
    """`__getattr__`, `__dir__` and `__all__` for `package`: each name in `exports` is imported from
    the module it maps to on first use, then cached in the package. A target "module:attribute" exports
    the module's `attribute` under another name."""

    def __getattr__(name: str):
        target = exports.get(name)
        if target is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        module, _, attribute = target.partition(":")
        value = getattr(importlib.import_module(module), attribute or name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(exports))

    return __getattr__, __dir__, sorted(exports)
