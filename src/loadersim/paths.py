"""Where the bundled model and scenarios live, in a source checkout and in an installed wheel."""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def _bundled(name: str) -> Path:
    installed = _PACKAGE / name  # the wheel carries the folder inside the package
    return installed if installed.exists() else _PACKAGE.parents[1] / name


def models_dir() -> Path:
    """Folder of the bundled MJCF models."""
    return _bundled("models")


def scenarios_dir() -> Path:
    """Folder of the bundled scenario files."""
    return _bundled("scenarios")


def default_model_path() -> Path:
    """The reference loader, `models/loader.xml`."""
    return models_dir() / "loader.xml"
