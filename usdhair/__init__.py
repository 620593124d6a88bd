"""usdhair: hair guide curves from sculpted hair meshes in USD stages.

Implements Pellegrin, Beauchamp & Paquette, "Curvature Analysis of Sculpted Hair Meshes for
Hair Guides Generation" (CGI 2021). Importing the package registers its USD schemas.
"""

from __future__ import annotations

__version__ = "0.1.0"

from .errors import (  # noqa: E402
    DependencyError,
    InputError,
    MeshError,
    OutputError,
    ParamError,
    ProcessingError,
    StageError,
    UsdhairError,
)
from .params import PipelineParams  # noqa: E402
from .usd.schemas import register_schemas  # noqa: E402

register_schemas()

__all__ = [
    "__version__",
    "DependencyError",
    "InputError",
    "MeshError",
    "OutputError",
    "ParamError",
    "PipelineParams",
    "ProcessingError",
    "StageError",
    "UsdhairError",
    "register_schemas",
]
