"""Data that ships inside the package (the knowledge base, the arm models), found without repository paths."""
from __future__ import annotations

from importlib import resources
from pathlib import Path


def data_path(*parts: str) -> Path:
    """A file or folder of the packaged `configs/` data (`data_path("arms", "dofbot.yaml")`) as a filesystem path.

    An editable install resolves to the repository's `configs/`, a wheel to the copy inside site-packages."""
    return Path(str(resources.files("twinframe.configs").joinpath(*parts)))
