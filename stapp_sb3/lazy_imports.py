"""A package's names that load their module on first use (PEP 562), so that importing the package stays light
(``stapp --help`` loads no torch). Each package keeps its static imports under ``TYPE_CHECKING`` for type checkers."""

from __future__ import annotations

from collections.abc import Callable
from importlib import import_module
from typing import Any


def lazy_getattr(package: str, modules: dict[str, str]) -> Callable[[str], Any]:
    """A module ``__getattr__`` for ``package``: ``name`` is looked up in ``modules[name]``, or is that module
    itself where the module's last component is ``name``."""

    def __getattr__(name: str) -> Any:
        if name not in modules:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        module = import_module(modules[name])
        return module if module.__name__.rsplit(".", 1)[-1] == name else getattr(module, name)

    return __getattr__
