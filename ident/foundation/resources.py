"""The project's shipped data files, found the same way from a checkout and from a wheel.

The repository's top-level ``data/`` folder is the one source of the shipped data (the paper's
tables, the default design cases, the paper's beam, the example recording). A wheel carries it
as the package-data folder ``ident/foundation/_data`` (``setup.py`` maps ``data/`` there when
the wheel is built; nothing is copied in the repository). :func:`data_path` looks there first,
then in the checkout the imported code belongs to, so an editable install and a plain
``PYTHONPATH`` checkout read the checkout's ``data/``.

Examples
--------
>>> from ident.foundation.resources import data_path
>>> data_path("paper", "table2_A.csv").name
'table2_A.csv'
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["data_path"]

_PACKAGE = "ident.foundation"
_INSTALLED = "_data"  # the data/ folder inside an installed wheel, next to this module


def _roots() -> tuple[Path, ...]:
    """Where the data/ folder may be: in the installed package, then in the source checkout."""
    here = resources.files(_PACKAGE)
    if not isinstance(here, Path):  # a zipped package: its data cannot be handed out as paths
        raise FileNotFoundError(
            f"the package {_PACKAGE} is not on the file system ({here}); install it with pip"
        )
    return here / _INSTALLED, here.resolve().parents[1] / "data"


def data_path(*parts: str) -> Path:
    """Path of a shipped data file or folder.

    Parameters
    ----------
    *parts : str
        Path inside ``data/``, one component per argument: ``data_path("paper")``,
        ``data_path("recording", "paper_beam_test.mcap")``. No arguments: ``data/`` itself.

    Returns
    -------
    Path
        Absolute path of an existing file or folder.

    Raises
    ------
    FileNotFoundError
        The data folder or the file in it is missing (an incomplete installation); the
        message names the path.
    """
    for root in _roots():
        if root.is_dir():  # the first data folder found is the one: never mix two
            path = root.joinpath(*parts)
            if not path.exists():
                raise FileNotFoundError(f"shipped data file {path} is missing")
            return path
    raise FileNotFoundError(
        f"no shipped data folder (looked in: {', '.join(map(str, _roots()))})"
    )
