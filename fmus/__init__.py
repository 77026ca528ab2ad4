"""The quadcopter FMU (FMI 2.0 Co-Simulation) built from ``fmus/src`` at install time.

``fmu_path()`` finds the installed ``Quadcopter.fmu``; see ``fmus/README.md`` for the model.
"""

from __future__ import annotations

import pathlib
from importlib import resources

FMU_NAME = "Quadcopter.fmu"

__all__ = ["FMU_NAME", "fmu_path"]


def fmu_path() -> pathlib.Path:
    """Return the path of the built ``Quadcopter.fmu``.

    The FMU is compiled and installed into this package by ``pip install .`` or
    ``pip install -e .`` (CMake via scikit-build-core).

    Returns
    -------
    pathlib.Path
        Path to the FMU file (a zip archive).

    Raises
    ------
    FileNotFoundError
        If the FMU has not been built.
    """
    # In an editable install the package spans the checkout (sources) and site-packages
    # (the built FMU); importlib.resources searches both.
    candidate = resources.files(__name__) / FMU_NAME
    if candidate.is_file():
        return pathlib.Path(str(candidate))
    raise FileNotFoundError(
        f"{FMU_NAME} has not been built: run `pip install -e .` in the project root "
        "(it compiles fmus/src with CMake and needs a C compiler)."
    )
