"""Parameters: the paper's defaults, TOML, --set, validation, the layer record."""

from __future__ import annotations

import pytest

from usdhair.errors import ParamError
from usdhair.params import PipelineParams, load_params, parse_set_options


def test_defaults_are_the_papers():
    p = PipelineParams()
    assert p.curvature.threshold == 0.001 and p.curvature.measure == "gaussian"
    assert p.groups.min_obb_diagonal == 15.0 and p.groups.max_boundary_distance == 20.0
    assert p.guides.spline_order == 6
    assert p.plausibility.segment_length == 2.0 and p.plausibility.min_extrema_distance == 10.0
    assert p.direction.parting_influence == 110.0 and p.direction.flow == "falling"
    assert (p.connection.max_end_distance, p.connection.end_points, p.connection.max_rms) == (30.0, 10, 1.0)
    assert p.repulsion.voxel_size == 1.0 and p.repulsion.push_offset == 0.2
    assert (p.flowfield.voxel_size, p.flowfield.shepard_power, p.flowfield.median_radius,
            p.flowfield.median_angle) == (3.0, 4.0, 30.0, 18.0)
    assert (p.scalp.max_triangle_area, p.scalp.rate, p.scalp.step) == (8.0, 0.15, 2.0)


def test_set_options_are_typed_and_frozen():
    p, sets = load_params(None, ["curvature.threshold=2e-3", "connection.end_points=8", "direction.flow=rising",
                                 "curvature.measure=mean"])
    assert p.curvature.threshold == 0.002 and p.connection.end_points == 8 and p.direction.flow == "rising"
    assert sets == {"curvature.threshold": "2e-3", "connection.end_points": "8", "direction.flow": "rising",
                    "curvature.measure": "mean"}
    with pytest.raises(Exception):
        p.curvature.threshold = 1.0  # type: ignore[misc]


@pytest.mark.parametrize("item,match", [
    ("curvature.nope=1", "unknown parameter 'curvature.nope'; valid keys: .*curvature.threshold"),
    ("nope=1", "unknown parameter"),
    ("curvature.threshold", "expected stage.key=value"),
    ("curvature.threshold=abc", "expected a float"),
    ("connection.end_points=2.5", "expected a int"),
    ("curvature.measure=median", "must be one of gaussian, mean, min_principal"),
    ("groups.min_obb_diagonal=-1", "must be a finite number > 0"),
    ("scalp.rate=1.5", r"must be in \]0, 1\]"),
])
def test_bad_set_options(item, match):
    with pytest.raises(ParamError, match=match):
        load_params(None, [item])


def test_toml_then_set(tmp_path):
    cfg = tmp_path / "show.toml"
    cfg.write_text("[curvature]\nthreshold = 0.003\n[direction]\nparting_influence = 150\n")
    p, _ = load_params(cfg, ["direction.parting_influence=120"])
    assert p.curvature.threshold == 0.003 and p.direction.parting_influence == 120.0


@pytest.mark.parametrize("text,match", [
    ("[curvature]\nthreshold = 'x'\n", "expected a float"),
    ("[curvature]\nfoo = 1\n", "unknown parameter 'curvature.foo'"),
    ("threshold = 1\n", "must be a table"),
    ("[curvature\n", "not valid TOML"),
])
def test_bad_toml(tmp_path, text, match):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    with pytest.raises(ParamError, match=match):
        PipelineParams.from_toml(cfg)
    with pytest.raises(ParamError, match="does not exist"):
        PipelineParams.from_toml(tmp_path / "missing.toml")


def test_to_dict_round_trips_through_replace():
    p, _ = load_params(None, ["curvature.threshold=0.004", "guides.smoothing=0.25"])
    flat = {f"{s}.{k}": v for s, kv in p.to_dict().items() for k, v in kv.items()}
    assert PipelineParams().replace(flat) == p
    assert sorted(flat) == PipelineParams.valid_keys()


def test_parse_set_options_keeps_strings():
    assert parse_set_options(["output.width = 0.3"]) == {"output.width": "0.3"}
