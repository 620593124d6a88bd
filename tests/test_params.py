"""Parameters: TOML, --set, per-sculpt settings and their precedence, validation, renamed
keys, and the record of the parameters in the written layer."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from usdhair.errors import ParamError
from usdhair.guides import Guides
from usdhair.params import RENAMED, PipelineParams, load_params, parse_set_options
from usdhair.usd.reader import read_shot
from usdhair.usd.writer import read_guides, write_output

from .stagekit import make_shot


def _flat(nested):
    return {f"{s}.{k}": v for s, kv in nested.items() for k, v in kv.items()}


def _toml(nested) -> str:
    """A TOML file of ``{stage: {key: value}}`` (what a TD would write)."""
    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        return repr(v)
    return "".join(f"[{stage}]\n" + "".join(f"{k} = {value(v)}\n" for k, v in table.items()) + "\n"
                   for stage, table in nested.items())


#: a run far from the defaults, one key of every type in several stages
CUSTOM = {"curvature.threshold": -0.05, "curvature.measure": "mean", "curvature.outer_only": False,
          "connection.end_points": 7, "guides.strategy": "skeleton", "completion.enabled": False,
          "completion.spacing": 4.5, "output.curve_type": "nurbs", "output.point_count": 16,
          "direction.parting_influence": 95.0, "scalp.rate": 0.5, "strands.count": 2000, "strands.clump": 0.3,
          "strands.point_count": 24, "output.purpose": "guide"}


def test_defaults_are_valid_and_are_what_load_params_gives():
    p, explicit = load_params()
    assert p == PipelineParams() and explicit == {}
    # every key of the defaults is settable from its own printed value (the --set form)
    # and gives the defaults back: each key's type is parsed from text
    items = [f"{k}={str(v).lower() if isinstance(v, bool) else v}" for k, v in _flat(p.to_dict()).items()]
    again, explicit = load_params(None, items)
    assert again == p and sorted(explicit) == PipelineParams.valid_keys()


def test_set_options_are_typed_and_frozen():
    p, sets = load_params(None, ["curvature.threshold=2e-3", "connection.end_points=8", "direction.flow=rising",
                                 "curvature.measure=mean", "curvature.outer_only=off", "guides.branches=YES"])
    assert p.curvature.threshold == 0.002 and isinstance(p.curvature.threshold, float)
    assert p.connection.end_points == 8 and isinstance(p.connection.end_points, int)
    assert p.direction.flow == "rising" and p.curvature.measure == "mean"
    assert p.curvature.outer_only is False and p.guides.branches is True
    assert sets == {"curvature.threshold": "2e-3", "connection.end_points": "8", "direction.flow": "rising",
                    "curvature.measure": "mean", "curvature.outer_only": "off", "guides.branches": "YES"}
    # only what was set changed
    changed = {k for k, v in _flat(p.to_dict()).items() if _flat(PipelineParams().to_dict())[k] != v}
    assert changed <= set(sets)
    with pytest.raises(Exception):
        p.curvature.threshold = 1.0  # type: ignore[misc]


@pytest.mark.parametrize("item,match", [
    ("curvature.nope=1", "unknown parameter 'curvature.nope'; valid keys: .*curvature.threshold"),
    ("nope=1", "unknown parameter 'nope'"),
    ("nope.threshold=1", "unknown parameter 'nope.threshold'"),
    ("curvature.=1", r"unknown parameter 'curvature\.'"),
    ("curvature.threshold", "expected stage.key=value"),
    ("=1", "expected stage.key=value"),
    ("", "expected stage.key=value"),
    ("curvature.threshold=abc", r"curvature\.threshold = 'abc': expected a float"),
    ("curvature.threshold=", "expected a float"),
    ("curvature.threshold=inf", "must be finite"),
    ("scalp.rate=nan", "must be a finite number > 0"),
    ("connection.end_points=2.5", "expected a int"),
    ("connection.end_points=2", "must be >= 3"),
    ("curvature.outer_only=maybe", "expected a bool"),
    ("curvature.measure=median", "must be one of gaussian, mean, min_principal"),
    ("guides.strategy=Shortest", "must be one of shortest, skeleton, auto, groove"),
    ("groups.min_obb_diagonal=-1", "must be a finite number > 0"),
    ("scalp.rate=1.5", r"must be in \]0, 1\]"),
    ("output.point_count=3", "must be 0 .* or at least 4"),
    ("flowfield.voxel_size=0", r"flowfield\.voxel_size = 0.0: must be a finite number > 0"),
    ("flowfield.written=vdb", "must be one of guides, sculpt, blend, source"),
    ("connection.trace=-1", r"connection\.trace = -1.0: must be >= 0 \(0: off\)"),
    ("containment.sheet_depth=-1", r"containment\.sheet_depth = -1.0: must be >= 0 \(times the sculpt's median"),
    ("containment.sheet_depth=inf", r"containment\.sheet_depth = inf: must be >= 0"),
    # a renamed key is checked under its new name
    ("guides.complete=maybe", r"completion\.enabled = 'maybe': expected a bool"),
])
def test_bad_set_options(item, match):
    with pytest.raises(ParamError, match=match):
        load_params(None, [item])


def test_set_parsing_strips_and_keeps_strings():
    assert parse_set_options(["output.width = 0.3", " output.purpose=guide "]) == {"output.width": "0.3",
                                                                                 "output.purpose": "guide"}
    # the value may contain '=': only the first one separates
    with pytest.raises(ParamError, match=r"output\.purpose = '=guide': must be one of default, guide"):
        load_params(None, ["output.purpose==guide"])
    # the last of repeated --set wins
    assert load_params(None, ["output.width=0.3", "output.width=0.7"])[0].output.width == 0.7


def test_mapping_sets_are_checked_like_strings():
    p, explicit = load_params(None, {"output.width": 0.3, "connection.end_points": "9"})
    assert p.output.width == 0.3 and p.connection.end_points == 9 and explicit == {"output.width": 0.3,
                                                                                  "connection.end_points": "9"}
    with pytest.raises(ParamError, match="unknown parameter 'output.nope'"):
        load_params(None, {"output.nope": 1})
    with pytest.raises(ParamError, match="expected a int"):
        load_params(None, {"connection.end_points": 9.0})
    with pytest.raises(ParamError, match="expected a float"):
        load_params(None, {"output.width": True})


def test_precedence_defaults_toml_sculpt_set(tmp_path):
    cfg = tmp_path / "show.toml"
    cfg.write_text("[curvature]\nthreshold = -0.02\n[direction]\nparting_influence = 150\nflow = 'rising'\n")
    sculpt = {"direction.parting_influence": 130.0, "direction.flow": None}  # None: not authored
    p, _ = load_params(cfg)
    assert p.curvature.threshold == -0.02 and p.direction.parting_influence == 150.0 and p.direction.flow == "rising"
    assert isinstance(p.direction.parting_influence, float)  # a TOML integer for a float key
    p, _ = load_params(cfg, (), sculpt)
    assert p.direction.parting_influence == 130.0 and p.direction.flow == "rising"  # the sculpt beats the file
    p, explicit = load_params(cfg, ["direction.parting_influence=120"], sculpt)
    assert p.direction.parting_influence == 120.0 and explicit == {"direction.parting_influence": "120"}
    assert p.curvature.threshold == -0.02  # untouched by the later layers
    with pytest.raises(ParamError, match="must be one of falling, rising"):
        load_params(None, (), {"direction.flow": "sideways"})


@pytest.mark.parametrize("text,match", [
    ("[curvature]\nthreshold = 'x'\n", "expected a float"),
    ("[curvature]\nthreshold = true\n", "expected a float"),
    ("[connection]\nend_points = 2.5\n", "expected a int"),
    ("[curvature]\nouter_only = 1\n", "expected a bool"),
    ("[curvature]\nfoo = 1\n", "unknown parameter 'curvature.foo'"),
    ("[nope]\nfoo = 1\n", "unknown parameter 'nope.foo'"),
    ("threshold = 1\n", "must be a table"),
    ("[curvature\n", "not valid TOML"),
    ("[scalp]\nrate = 2.0\n", r"must be in \]0, 1\]"),
])
def test_bad_toml(tmp_path, text, match):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    with pytest.raises(ParamError, match=match):
        PipelineParams.from_toml(cfg)
    with pytest.raises(ParamError, match=match):
        load_params(cfg)


def test_missing_or_unreadable_toml(tmp_path):
    with pytest.raises(ParamError, match="does not exist"):
        PipelineParams.from_toml(tmp_path / "missing.toml")
    with pytest.raises(ParamError, match="does not exist"):
        load_params(tmp_path / "missing.toml")
    (tmp_path / "latin1.toml").write_bytes(b"# caf\xe9\n")
    with pytest.raises(ParamError, match="cannot be read"):
        PipelineParams.from_toml(tmp_path / "latin1.toml")


@pytest.mark.parametrize("which", ["defaults", "custom"])
def test_toml_round_trip(tmp_path, which):
    p = PipelineParams() if which == "defaults" else PipelineParams().replace(CUSTOM)
    cfg = tmp_path / "p.toml"
    cfg.write_text(_toml(p.to_dict()))
    assert PipelineParams.from_toml(cfg) == p
    assert load_params(cfg)[0] == p
    # a file with only some keys changes only those
    cfg.write_text(_toml({"output": {"width": 0.25}}))
    assert PipelineParams.from_toml(cfg) == PipelineParams().replace({"output.width": 0.25})


def test_to_dict_round_trips_through_replace():
    p, _ = load_params(None, ["curvature.threshold=0.004", "guides.smoothing=0.25"])
    flat = _flat(p.to_dict())
    assert PipelineParams().replace(flat) == p
    assert sorted(flat) == PipelineParams.valid_keys()


# ---------------------------------------------------------------------------- renamed keys
@pytest.fixture
def warnings_of(caplog):
    def get():
        return [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    caplog.set_level(logging.WARNING, logger="usdhair")
    return get


def test_renamed_keys_point_to_real_keys():
    keys = set(PipelineParams.valid_keys())
    assert set(RENAMED.values()) <= keys and not set(RENAMED) & keys


@pytest.mark.parametrize("old,new,text,value", [
    ("guides.complete", "completion.enabled", "false", False),
    ("guides.complete_radius", "completion.radius", "7.5", 7.5),
    ("guides.field_spacing", "completion.spacing", "4", 4.0),
    ("guides.field_max_length", "completion.max_length", "250", 250.0),
    ("guides.field_min_length", "completion.min_length", "12.5", 12.5),
])
def test_renamed_keys_warn_and_map(tmp_path, warnings_of, old, new, text, value):
    stage, key = new.split(".")
    want = PipelineParams().replace({new: value})
    assert want != PipelineParams()
    # --set
    p, explicit = load_params(None, [f"{old}={text}"])
    assert p == want and explicit == {new: text}
    # a mapping (the Python API's sets=)
    p, explicit = load_params(None, {old: text})
    assert p == want and list(explicit) == [new]
    # a TOML file, under the old table
    old_stage, old_key = old.split(".")
    cfg = tmp_path / "old.toml"
    cfg.write_text(f"[{old_stage}]\n{old_key} = {text}\n")
    assert load_params(cfg)[0] == want
    msgs = warnings_of()
    assert len([m for m in msgs if old in m and new in m]) == 3, msgs


def test_new_names_do_not_warn(warnings_of):
    load_params(None, ["completion.enabled=false", "completion.radius=7"])
    assert warnings_of() == []


def test_renamed_and_new_key_given_together_the_later_wins(warnings_of):
    p, _ = load_params(None, ["guides.complete_radius=7", "completion.radius=8"])
    assert p.completion.radius == 8.0
    p, _ = load_params(None, ["completion.radius=8", "guides.complete_radius=7"])
    assert p.completion.radius == 7.0


# ---------------------------------------------------------------------------- the written record
def test_params_written_into_the_layer_are_the_ones_used(tmp_path):
    make_shot(tmp_path / "shot.usda")
    shot = read_shot(tmp_path / "shot.usda")
    cfg = tmp_path / "show.toml"
    cfg.write_text(_toml({"curvature": {"threshold": -0.05, "measure": "mean"}, "guides": {"complete": False}}))
    p, _ = load_params(cfg, ["connection.end_points=7", "output.width=0.3"],
                       {"direction.flow": "rising", "direction.parting_influence": 95.0})
    curve = np.stack([np.zeros(10), np.linspace(100, 60, 10), np.linspace(0, 30, 10)], axis=1)
    out = write_output(shot, Guides.make([curve], "groove"), params=p)
    recorded = read_guides(out.layer)["custom"]["params"]
    back = PipelineParams().replace(_flat(recorded))
    assert back == p
    assert (back.completion.enabled, back.direction.flow, back.connection.end_points) == (False, "rising", 7)
    # the record is itself a valid config: written as TOML and loaded, it gives the same run
    cfg2 = tmp_path / "again.toml"
    cfg2.write_text(_toml(recorded))
    assert load_params(cfg2)[0] == p


def test_strands_from_toml_and_set(tmp_path):
    cfg = tmp_path / "groom.toml"
    cfg.write_text(_toml({"strands": {"count": 50000, "seed": 7, "neighbours": 3, "root_width": 0.12}}))
    p, explicit = load_params(cfg, ["strands.clump=0.25", "strands.count=1000"])
    assert (p.strands.count, p.strands.seed, p.strands.neighbours, p.strands.clump) == (1000, 7, 3, 0.25)
    assert p.strands.root_width == 0.12 and isinstance(p.strands.count, int)
    assert explicit == {"strands.clump": "0.25", "strands.count": "1000"}
    assert PipelineParams().strands.count == 0  # off unless asked for
    with pytest.raises(ParamError, match=r"strands.tip_width = 0.5: must be at most strands.root_width \(0.12 mm\)"):
        load_params(cfg, ["strands.tip_width=0.5"])
    with pytest.raises(ParamError, match="unknown parameter 'strands.density'"):
        load_params(None, ["strands.density=3"])


@pytest.mark.parametrize("purpose,strands,want", [("auto", True, "guide"), ("auto", False, "default"),
                                                   ("default", True, "default"), ("guide", False, "guide")])
def test_the_guides_purpose_beside_strands(purpose, strands, want):
    assert PipelineParams().replace({"output.purpose": purpose}).output.guides_purpose(strands) == want
