"""Lazy package namespaces (PEP 562).

A package ``__init__`` lists the public names it re-exports and the module each lives in; the
module is imported the first time one of its names is used. ``import design.solvers`` then
costs nothing beyond numpy, and ``from ident import build_model`` imports the FE model only,
not the recording or modal-extraction stacks.

Examples
--------
In a package ``__init__.py``::

    from ident.foundation.lazy import lazy_exports

    __getattr__, __dir__, __all__ = lazy_exports(__name__, {
        "build_model": "ident.fe.beam",
        "StructuralModel": "ident.fe.model",
    })
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["lazy_exports"]


def lazy_exports(
    package: str, exports: Mapping[str, str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]], list[str]]:
    """``__getattr__``, ``__dir__`` and ``__all__`` for a package that re-exports lazily.

    Parameters
    ----------
    package : str
        The package's ``__name__`` (used in the error message).
    exports : mapping of str to str
        Public name -> fully qualified module that defines it.

    Returns
    -------
    getattr, dir : callables
        Module-level ``__getattr__(name)`` and ``__dir__()`` (PEP 562).
    all : list of str
        The sorted public names, for ``__all__``.
    """
    table = dict(exports)

    def __getattr__(name: str) -> Any:
        try:
            module = table[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        return getattr(importlib.import_module(module), name)

    def __dir__() -> list[str]:
        return sorted(table)

    return __getattr__, __dir__, sorted(table)
