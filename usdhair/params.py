"""Parameters of every pipeline stage, with the paper's defaults, in millimetres.

One frozen dataclass per stage; :class:`PipelineParams` holds them all. Parameters come from,
in increasing precedence: the defaults below, a TOML file (``--config``), the per-sculpt
attributes on the hair prim (``usdhair:flow``, ``usdhair:partingInfluence``) and
``--set stage.key=value`` on the command line. :meth:`PipelineParams.to_dict` is what the
output layer records in its ``customLayerData``.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Iterable, Mapping

from .errors import ParamError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised only on Python 3.10
    import tomli as tomllib


def _require(cond: bool, stage: str, key: str, what: str, value: Any) -> None:
    if not cond:
        raise ParamError(f"{stage}.{key} = {value!r}: {what}")


def _choice(stage: str, key: str, value: str, allowed: Iterable[str]) -> None:
    allowed = tuple(allowed)
    _require(value in allowed, stage, key, f"must be one of {', '.join(allowed)}", value)


def _positive(stage: str, obj: Any, *keys: str) -> None:
    for key in keys:
        value = getattr(obj, key)
        _require(math.isfinite(value) and value > 0, stage, key, "must be a finite number > 0", value)


@dataclass(frozen=True)
class CurvatureParams:
    """§3.1 curvature analysis.

    measure : which curvature decides that a triangle follows a strand groove: ``gaussian``
        (the paper's, mm⁻²), ``mean`` or ``min_principal`` (mm⁻¹).
    threshold : a triangle is kept when the measure at all three of its vertices is below it.
    """

    measure: str = "gaussian"
    threshold: float = 0.001

    def __post_init__(self) -> None:
        _choice("curvature", "measure", self.measure, ("gaussian", "mean", "min_principal"))
        _require(math.isfinite(self.threshold), "curvature", "threshold", "must be finite", self.threshold)


@dataclass(frozen=True)
class GroupsParams:
    """§3.1 connectivity groups: size and width filters (mm)."""

    min_obb_diagonal: float = 15.0
    max_boundary_distance: float = 20.0

    def __post_init__(self) -> None:
        _positive("groups", self, "min_obb_diagonal", "max_boundary_distance")


@dataclass(frozen=True)
class GuidesParams:
    """§3.2 guide generation.

    strategy : ``shortest`` (shortest path between group extremities), ``skeleton`` (bones of
        each group's curve skeleton by mesh contraction) or ``auto`` (both; the one with more
        guides wins, the paper's rule).
    spline_order : order of the fitted NURBS (paper: 6, i.e. degree 5).
    smoothing : RMS distance (mm) the fitted spline may keep from the noisy path vertices.
    centring : mm; > 0 makes the path between the extremities follow the middle of its group
        (beyond the paper, see :mod:`usdhair.stages.guides`); 0 is the paper's shortest path.
    complete : add guides traced from the scalp through the flow field where no root lies
        within ``complete_radius`` mm (beyond the paper: it mends uneven coverage and works when
        curvature analysis finds nothing).
    field_spacing : blue-noise spacing of the scalp seeds for traced guides (mm).
    field_max_length, field_min_length : traced guides stop at the first, are dropped under the
        second (mm).
    """

    strategy: str = "shortest"
    spline_order: int = 6
    smoothing: float = 0.5
    centring: float = 1.0
    complete: bool = True
    complete_radius: float = 10.0
    field_spacing: float = 6.0
    field_max_length: float = 400.0
    field_min_length: float = 20.0

    def __post_init__(self) -> None:
        _choice("guides", "strategy", self.strategy, ("shortest", "skeleton", "auto"))
        _require(2 <= self.spline_order <= 6, "guides", "spline_order", "must be 2..6", self.spline_order)
        _require(math.isfinite(self.smoothing) and self.smoothing >= 0, "guides", "smoothing",
                 "must be >= 0 (mm)", self.smoothing)
        _require(math.isfinite(self.centring) and self.centring >= 0, "guides", "centring",
                 "must be >= 0 (mm)", self.centring)
        _positive("guides", self, "complete_radius", "field_spacing", "field_max_length", "field_min_length")


@dataclass(frozen=True)
class PlausibilityParams:
    """§3.3 resampling and U-shape splitting (mm)."""

    segment_length: float = 2.0
    min_extrema_distance: float = 10.0
    min_guide_length: float = 10.0

    def __post_init__(self) -> None:
        _positive("plausibility", self, "segment_length", "min_extrema_distance", "min_guide_length")


@dataclass(frozen=True)
class DirectionParams:
    """§3.4 root/tip choice. ``flow`` and ``parting_influence`` (mm) may come from the hair prim."""

    flow: str = "falling"
    parting_influence: float = 110.0

    def __post_init__(self) -> None:
        _choice("direction", "flow", self.flow, ("falling", "rising"))
        _positive("direction", self, "parting_influence")


@dataclass(frozen=True)
class ConnectionParams:
    """§3.5 connection of guides: end distance (mm), points per end, circle-fit RMS (mm)."""

    max_end_distance: float = 30.0
    end_points: int = 10
    max_rms: float = 1.0

    def __post_init__(self) -> None:
        _positive("connection", self, "max_end_distance", "max_rms")
        _require(self.end_points >= 3, "connection", "end_points", "must be >= 3", self.end_points)


@dataclass(frozen=True)
class RepulsionParams:
    """§3.6 head SDF and repulsion: voxel (mm), narrow band half-width (voxels), push (mm)."""

    voxel_size: float = 1.0
    half_width: float = 3.0
    push_offset: float = 0.2

    def __post_init__(self) -> None:
        _positive("repulsion", self, "voxel_size", "half_width", "push_offset")


@dataclass(frozen=True)
class FlowfieldParams:
    """§3.7 hair-flow field: voxel size (mm), Shepard power and neighbours (0 = all), median
    radius (mm) and angle (degrees)."""

    voxel_size: float = 3.0
    shepard_power: float = 4.0
    shepard_neighbours: int = 0
    median_radius: float = 30.0
    median_angle: float = 18.0

    def __post_init__(self) -> None:
        _positive("flowfield", self, "voxel_size", "shepard_power", "median_radius", "median_angle")
        _require(self.shepard_neighbours >= 0, "flowfield", "shepard_neighbours",
                 "must be >= 0 (0 = exact Shepard over all known voxels)", self.shepard_neighbours)


@dataclass(frozen=True)
class ScalpParams:
    """§3.8 scalp connection: subdivision area (mm²), blend rate t, step δ (mm), longest growth
    before steering to the scalp (mm)."""

    max_triangle_area: float = 8.0
    rate: float = 0.15
    step: float = 2.0
    max_growth: float = 200.0

    def __post_init__(self) -> None:
        _positive("scalp", self, "max_triangle_area", "rate", "step", "max_growth")
        _require(self.rate <= 1.0, "scalp", "rate", "must be in ]0, 1]", self.rate)


@dataclass(frozen=True)
class OutputParams:
    """How the guides are written.

    width : curve width at the root (mm).
    tip_width : width at the tip as a share of ``width`` (1 = constant).
    curve_type : ``linear`` polylines, cubic ``bspline`` or ``catmullRom`` BasisCurves with
        pinned ends, or ``nurbs`` (order-6 NurbsCurves, knots and all).
    point_count : 0 keeps the spacing of ``plausibility.segment_length``; N > 1 resamples every
        guide to N points (groom tools often want a fixed count of CVs).
    purpose : ``default`` or ``guide`` (hidden from renders, shown in viewports as guides).
    """

    width: float = 0.5
    tip_width: float = 0.2
    curve_type: str = "linear"
    point_count: int = 0
    purpose: str = "default"

    def __post_init__(self) -> None:
        _positive("output", self, "width")
        _require(0 < self.tip_width <= 1, "output", "tip_width", "must be in ]0, 1]", self.tip_width)
        _choice("output", "curve_type", self.curve_type, ("linear", "bspline", "catmullRom", "nurbs"))
        _require(self.point_count == 0 or self.point_count >= 4, "output", "point_count",
                 "must be 0 (keep the spacing) or at least 4", self.point_count)
        _choice("output", "purpose", self.purpose, ("default", "guide"))


@dataclass(frozen=True)
class PipelineParams:
    """Every stage's parameters; see the stage dataclasses for meanings and units."""

    curvature: CurvatureParams = field(default_factory=CurvatureParams)
    groups: GroupsParams = field(default_factory=GroupsParams)
    guides: GuidesParams = field(default_factory=GuidesParams)
    plausibility: PlausibilityParams = field(default_factory=PlausibilityParams)
    direction: DirectionParams = field(default_factory=DirectionParams)
    connection: ConnectionParams = field(default_factory=ConnectionParams)
    repulsion: RepulsionParams = field(default_factory=RepulsionParams)
    flowfield: FlowfieldParams = field(default_factory=FlowfieldParams)
    scalp: ScalpParams = field(default_factory=ScalpParams)
    output: OutputParams = field(default_factory=OutputParams)

    # ------------------------------------------------------------------ introspection
    @classmethod
    def valid_keys(cls) -> list[str]:
        """All ``stage.key`` names, sorted."""
        keys = []
        for stage in fields(cls):
            for f in fields(stage.default_factory()):  # type: ignore[misc]
                keys.append(f"{stage.name}.{f.name}")
        return sorted(keys)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Nested plain dict ``{stage: {key: value}}`` (TOML- and customLayerData-friendly)."""
        return {s.name: dataclasses.asdict(getattr(self, s.name)) for s in fields(self)}

    # ------------------------------------------------------------------ construction
    def replace(self, values: Mapping[str, Any]) -> "PipelineParams":
        """Return a copy with ``{"stage.key": value}`` applied (values already typed or strings)."""
        per_stage: dict[str, dict[str, Any]] = {}
        for dotted, raw in values.items():
            stage, key, ftype = _lookup(dotted)
            per_stage.setdefault(stage, {})[key] = _coerce(dotted, raw, ftype)
        changes = {s: dataclasses.replace(getattr(self, s), **kv) for s, kv in per_stage.items()}
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_toml(cls, path: str | Path) -> "PipelineParams":
        """Read ``[stage]`` tables of ``key = value`` from a TOML file."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ParamError(f"config file {path} does not exist") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ParamError(f"config file {path} cannot be read: {exc}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ParamError(f"config file {path} is not valid TOML: {exc}") from None
        flat: dict[str, Any] = {}
        for stage, table in data.items():
            if not isinstance(table, dict):
                raise ParamError(f"config file {path}: '{stage}' must be a table like [{stage}]; "
                                 f"valid keys: {', '.join(cls.valid_keys())}")
            for key, value in table.items():
                flat[f"{stage}.{key}"] = value
        return cls().replace(flat)


def parse_set_options(items: Iterable[str]) -> dict[str, str]:
    """Parse ``--set stage.key=value`` strings into ``{"stage.key": "value"}``."""
    out: dict[str, str] = {}
    for item in items:
        dotted, sep, value = item.partition("=")
        dotted = dotted.strip()
        if not sep or not dotted:
            raise ParamError(f"--set {item!r}: expected stage.key=value, e.g. curvature.threshold=0.002")
        _lookup(dotted)
        out[dotted] = value.strip()
    return out


def load_params(config: str | Path | None, sets: Iterable[str] = ()) -> tuple[PipelineParams, dict[str, str]]:
    """Defaults, then the TOML file, then ``--set`` items. Returns the params and the set items."""
    params = PipelineParams.from_toml(config) if config else PipelineParams()
    overrides = parse_set_options(sets)
    return params.replace(overrides), overrides


def _lookup(dotted: str) -> tuple[str, str, type]:
    stage, _, key = dotted.partition(".")
    stage_fields = {f.name: f for f in fields(PipelineParams)}
    if stage in stage_fields and key:
        for f in fields(stage_fields[stage].default_factory()):  # type: ignore[misc]
            if f.name == key:
                return stage, key, _field_type(f)
    raise ParamError(f"unknown parameter '{dotted}'; valid keys: {', '.join(PipelineParams.valid_keys())}")


def _field_type(f: dataclasses.Field) -> type:
    names = {"float": float, "int": int, "str": str, "bool": bool}
    return names[f.type] if isinstance(f.type, str) else f.type


def _coerce(dotted: str, raw: Any, ftype: type) -> Any:
    if isinstance(raw, str) and ftype is not str:
        text = raw.strip()
        try:
            if ftype is bool:
                lowered = text.lower()
                if lowered not in ("true", "false", "1", "0", "yes", "no", "on", "off"):
                    raise ValueError(text)
                return lowered in ("true", "1", "yes", "on")
            if ftype is int:
                return int(text)
            return float(text)
        except ValueError:
            raise ParamError(f"{dotted} = {raw!r}: expected a {ftype.__name__}") from None
    if ftype is float and isinstance(raw, (int, float)) and not isinstance(raw, bool):
        return float(raw)
    if ftype is int and isinstance(raw, int) and not isinstance(raw, bool):
        return raw
    if isinstance(raw, ftype) and not (ftype is not bool and isinstance(raw, bool)):
        return raw
    raise ParamError(f"{dotted} = {raw!r}: expected a {ftype.__name__}")
