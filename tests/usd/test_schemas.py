"""The codeless schemas are registered on import and behave as applied API schemas."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from pxr import Sdf, Usd, UsdGeom

import usdhair
from usdhair.usd.schemas import SCHEMA_DIR


def test_registry_knows_the_schemas_and_their_properties():
    reg = Usd.SchemaRegistry()
    sculpt = reg.FindAppliedAPIPrimDefinition("HairSculptAPI")
    guides = reg.FindAppliedAPIPrimDefinition("HairGuidesAPI")
    assert sculpt is not None and guides is not None
    assert set(sculpt.GetPropertyNames()) == {"usdhair:head", "usdhair:flow", "usdhair:partingInfluence"}
    assert set(guides.GetPropertyNames()) == {"usdhair:head", "usdhair:sculpt", "usdhair:version"}
    flow = sculpt.GetSchemaAttributeSpec("usdhair:flow")
    assert flow.default == "falling" and list(flow.allowedTokens) == ["falling", "rising"]
    assert sculpt.GetSchemaAttributeSpec("usdhair:partingInfluence").default == pytest.approx(110.0)


def test_apply_gives_fallbacks_and_respects_can_only_apply_to():
    stage = Usd.Stage.CreateInMemory()
    mesh = UsdGeom.Mesh.Define(stage, "/Hair").GetPrim()
    assert mesh.CanApplyAPI("HairSculptAPI")
    mesh.ApplyAPI("HairSculptAPI")
    assert mesh.HasAPI("HairSculptAPI")
    assert mesh.GetAttribute("usdhair:flow").Get() == "falling"
    assert mesh.GetAttribute("usdhair:partingInfluence").Get() == pytest.approx(110.0)
    curves = UsdGeom.BasisCurves.Define(stage, "/Guides").GetPrim()
    assert not curves.CanApplyAPI("HairSculptAPI")
    assert curves.CanApplyAPI("HairGuidesAPI")


def test_generated_schema_matches_schema_source():
    """Every class and property of schema.usda is in generatedSchema.usda and plugInfo.json."""
    src = Sdf.Layer.FindOrOpen(str(SCHEMA_DIR / "schema.usda"))
    gen = Sdf.Layer.FindOrOpen(str(SCHEMA_DIR / "generatedSchema.usda"))
    text = (SCHEMA_DIR / "plugInfo.json").read_text()
    info = json.loads("\n".join(line for line in text.splitlines() if not line.lstrip().startswith("#")))
    types = info["Plugins"][0]["Info"]["Types"]
    for prim in src.rootPrims:
        if prim.name == "GLOBAL":
            continue
        g = gen.GetPrimAtPath(prim.path)
        assert g is not None, prim.name
        assert {p.name for p in prim.properties} == {p.name for p in g.properties}
        assert any(t["alias"]["UsdSchemaBase"] == prim.name for t in types.values())


def test_top_level_schemas_folder_is_the_package_one():
    root = Path(usdhair.__file__).resolve().parent.parent
    assert (root / "schemas").resolve() == SCHEMA_DIR
