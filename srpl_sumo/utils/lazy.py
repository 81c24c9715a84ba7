"""Lazy package exports, so that importing a stage's package (e.g. for its command-line parser) does not
import torch, scipy or libsumo until a name that needs them is used."""

from __future__ import annotations

import importlib
import sys
import types
from collections.abc import Mapping
from typing import Any


class _LazyPackage(types.ModuleType):
    """A package whose exports in `_lazy_exports` (name -> relative module) load on first use."""

    def __getattr__(self, name: str) -> Any:  # called only for names not yet bound
        exports = self.__dict__["_lazy_exports"]
        if name not in exports:
            raise AttributeError(f"module {self.__name__!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(exports[name], self.__name__), name)
        self.__dict__[name] = value
        return value

    def __setattr__(self, name: str, value: Any) -> None:
        # importing submodule `pkg.convert` binds it as `pkg.convert`; where an export of that name comes from
        # it (the function `convert`), the export wins, as it did when the package imported it eagerly
        exports = self.__dict__.get("_lazy_exports", {})
        if isinstance(value, types.ModuleType) and exports.get(name) == "." + name:
            value = getattr(value, name)
        super().__setattr__(name, value)

    def __dir__(self) -> list[str]:
        return sorted(set(self.__dict__) | set(self.__dict__["_lazy_exports"]))


def lazy_exports(package: str, exports: Mapping[str, str]) -> None:
    """Make `exports` (public name -> relative module) of `package` load on first use.

    Call at the end of the package's `__init__.py`: `lazy_exports(__name__, {"convert": ".convert"})`.
    """
    module = sys.modules[package]
    module.__dict__["_lazy_exports"] = dict(exports)
    module.__class__ = _LazyPackage
