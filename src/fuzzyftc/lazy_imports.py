"""Packages whose public names are imported on first use (PEP 562).

``fuzzyftc run`` must start quickly, yet the command line registers every subcommand, and a
package such as :mod:`fuzzyftc.campaigns` reaches Dask, pandas and matplotlib. A package's
``__init__`` lists its entries and where each lives; the module is imported when a name is first
read. Static readers (type checkers, the API reference) see the same names through an
``if TYPE_CHECKING:`` block of ordinary imports beside the list.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable


def lazy_entries(package: str, entries: dict[str, str]) -> Callable[[str], object]:
    """The module ``__getattr__`` of ``package``: name ``n`` is ``package.<entries[n]>.n``.

    The value is then kept in the package, so later reads are plain attribute reads. An entry must
    not share its name with a submodule (importing the submodule would bind the name to it).

    Examples
    --------
    >>> __getattr__ = lazy_entries(__name__, {"run_campaign": "run"})  # doctest: +SKIP
    """

    def __getattr__(name: str) -> object:
        module = entries.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f".{module}", package), name)
        setattr(sys.modules[package], name, value)
        return value

    return __getattr__
