"""The dashboard's files (`static/`) and where to find them.

In a source checkout (also an editable install) they are the repository's `static/` folder. A
regular install (`pip install .`) ships them as data files under
`<prefix>/share/centrifuge-console/static` (pyproject.toml, `[tool.setuptools.data-files]`); they
are found through the installed distribution's file list, whatever the prefix.
"""

from __future__ import annotations

from importlib import metadata
from pathlib import Path

DISTRIBUTION = "centrifuge-console"
DATA_FOLDER = ("share", "centrifuge-console", "static")
INDEX = "index.html"


def _source_tree() -> Path | None:
    root = Path(__file__).resolve().parent.parent
    folder = root / "static"
    if (root / "pyproject.toml").is_file() and (folder / INDEX).is_file():
        return folder
    return None


def _installed() -> Path | None:
    try:
        files = metadata.distribution(DISTRIBUTION).files or []
    except metadata.PackageNotFoundError:
        return None
    for entry in files:
        if entry.parts[-1] == INDEX and entry.parts[-1 - len(DATA_FOLDER) : -1] == DATA_FOLDER:
            return Path(entry.locate()).resolve().parent
    return None


def static_folder() -> Path | None:
    """The folder of the dashboard files: the source tree's, else the installed copy."""
    return _source_tree() or _installed()
