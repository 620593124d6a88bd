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


def process(stage_or_path, params: "PipelineParams | None" = None, output=None, **options):
    """Process one shot from a pipeline script: read it, extract guides, fit them to the head,
    write the layer (and VDB) and return the result.

    Parameters
    ----------
    stage_or_path : a USD file path, or a ``Usd.Stage`` opened on a saved file.
    params : :class:`PipelineParams` (default: the paper's).
    output : the layer to write (default: ``<shot>.hair.usda`` beside it).
    options : ``config`` (a TOML file), ``sets`` ({"stage.key": value}), ``hair``, ``head``,
        ``frame``, ``guides_path``, ``overlay_only``, ``memory_limit_mib``, as the CLI flags.

    Returns
    -------
    :class:`usdhair.pipeline.ProcessResult`: ``.result.guides`` (the :class:`usdhair.guides.Guides`
    record: ``.curves`` as (K, 3) arrays in mm, root first, ``.kind``, ``.get(name)``),
    ``.result.summary``, ``.result.timings``, ``.output``, ``.vdb``, and ``.result.sdf`` /
    ``.result.flow`` for sampling.
    """
    from .pipeline import process as _process

    path = stage_or_path
    if hasattr(stage_or_path, "GetRootLayer"):
        path = stage_or_path.GetRootLayer().realPath
        if not path:
            raise InputError("the stage has no file (an in-memory stage): save it, e.g. "
                             "stage.GetRootLayer().Export('shot.usda'), and pass that path")
        if stage_or_path.GetRootLayer().dirty:
            raise InputError(f"the stage's root layer {path} has unsaved edits; save it first "
                             "(usdhair reads the file, never the session)")
    return _process(path, output=output, params=params, **options)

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
    "process",
    "register_schemas",
]
