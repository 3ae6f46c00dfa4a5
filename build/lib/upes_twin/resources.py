"""Files shipped inside the installed package: the MJCF models and the bundled scenarios.

Found with ``importlib.resources``, so they are where the install put them (site-packages for a
wheel, the checkout's ``models/`` and ``scenarios/`` for an editable install), never by a path
relative to the source tree. pip installs packages as directories, which MuJoCo can open.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def model_dir() -> Path:
    """The folder of the UPES model's MJCF files (``models/upes`` in the repository)."""
    return Path(str(files("upes_twin_models"))) / "upes"


def scenario_dir() -> Path:
    """The folder of the bundled scenario files (``scenarios`` in the repository)."""
    return Path(str(files("upes_twin_scenarios")))
