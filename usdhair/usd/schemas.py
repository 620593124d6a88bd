"""Registration of usdhair's codeless USD schemas (``HairSculptAPI``, ``HairGuidesAPI``)."""

from __future__ import annotations

import logging
from pathlib import Path

from pxr import Plug

log = logging.getLogger(__name__)

SCHEMA_DIR = Path(__file__).resolve().parent.parent / "schemas"
HAIR_SCULPT_API = "HairSculptAPI"
HAIR_GUIDES_API = "HairGuidesAPI"
PLUGIN_NAME = "usdHair"

_registered = False


def register_schemas() -> None:
    """Register the schemas' plugInfo.json with USD's plugin registry (idempotent).

    Done on ``import usdhair``, so ``prim.ApplyAPI("HairSculptAPI")`` and
    ``Usd.SchemaRegistry`` know the schemas without setting ``PXR_PLUGINPATH_NAME``.
    """
    global _registered
    if _registered:
        return
    # Ask the plugin registry, not the schema registry: touching UsdSchemaRegistry first would
    # build it before our plugin is known.
    if Plug.Registry().GetPluginWithName(PLUGIN_NAME) is None:
        Plug.Registry().RegisterPlugins(str(SCHEMA_DIR))
        log.debug("registered usdhair schemas from %s", SCHEMA_DIR)
    _registered = True
