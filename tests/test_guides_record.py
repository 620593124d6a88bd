"""The one record of guides every stage takes and returns (usdhair/guides.py): construction,
replace/select/concat keeping the attributes aligned with their guides, validation, and
immutability."""

from __future__ import annotations

import numpy as np
import pytest

from usdhair.guides import ATTRIBUTES, Guides


def curve(i: int, n: int = 3) -> np.ndarray:
    """A guide whose first coordinate names it."""
    return np.column_stack([np.full(n, float(i)), np.arange(n, dtype=float), np.zeros(n)])


def names(g: Guides) -> list[int]:
    return [int(c[0, 0]) for c in g.curves]


@pytest.fixture
def three() -> Guides:
    return Guides.make([curve(0), curve(1, 4), curve(2, 5)], ["shortest", "groove", "field"],
                       group=[10, 11, 12], rootDistance=[0.5, 1.5, 2.5],
                       skinprimuv=[[0.0, 0.1], [1.0, 1.1], [2.0, 2.1]])


def test_make_and_views(three):
    assert len(three) == 3
    assert three.kind.tolist() == ["shortest", "groove", "field"]
    assert three.counts.tolist() == [3, 4, 5]
    np.testing.assert_array_equal(three.roots, [[0, 0, 0], [1, 0, 0], [2, 0, 0]])
    assert three.points.shape == (12, 3)
    assert three.get("group").dtype == np.int64 and three.get("rootDistance").dtype == np.float64
    assert three.get("skinprimuv").shape == (3, 2)
    # one kind for all
    g = Guides.make([curve(0), curve(1)], "groove")
    assert g.kind.tolist() == ["groove", "groove"] and g.attrs == {}
    # curves are stored as float64 whatever they came as
    g = Guides.make([np.zeros((2, 3), dtype=np.float32)], "field")
    assert g.curves[0].dtype == np.float64


def test_unset_attributes_read_as_their_declared_defaults(three):
    for name, (dtype, default, _) in ATTRIBUTES.items():
        if name in three.attrs:
            continue
        v = three.get(name)
        assert len(v) == 3
        if dtype == "float64x2":
            assert v.shape == (3, 2) and np.all(v == default)
        elif isinstance(default, float) and np.isnan(default):
            assert np.all(np.isnan(v))
        else:
            assert v.dtype == np.dtype(dtype) and np.all(v == default)
    assert three.get("connected").tolist() == [0, 0, 0]
    assert three.get("skinprim").tolist() == [-1, -1, -1]


def test_empty_record():
    g = Guides()
    assert len(g) == 0 and g.roots.shape == (0, 3) and g.points.shape == (0, 3) and g.counts.shape == (0,)
    assert g.get("rootDistance").shape == (0,) and g.kind.shape == (0,)
    assert len(Guides.concat([])) == 0
    assert len(Guides.make([], "groove")) == 0


def test_unknown_attribute_raises():
    with pytest.raises(ValueError, match="unknown guide attribute 'colour'"):
        Guides.make([curve(0)], "groove", colour=[1])
    with pytest.raises(ValueError, match="unknown guide attribute"):
        Guides.make([curve(0)], "groove").replace(colour=[1])
    with pytest.raises(KeyError):
        Guides.make([curve(0)], "groove").get("colour")


def test_wrong_lengths_raise(three):
    with pytest.raises(ValueError, match="attribute group has 2 values for 3 guides"):
        Guides.make([curve(0), curve(1), curve(2)], "groove", group=[1, 2])
    with pytest.raises(ValueError, match="kind has shape"):
        Guides.make([curve(0), curve(1)], ["groove"])
    with pytest.raises(ValueError):
        three.replace(connected=[1, 0])
    # new curves must keep the count: the attributes would no longer be aligned
    with pytest.raises(ValueError):
        three.replace(curves=[curve(5), curve(6)])


def test_arrays_are_read_only(three):
    for name, values in three.attrs.items():
        assert not values.flags.writeable, name
        with pytest.raises(ValueError):
            values[0] = values[1]
    with pytest.raises(Exception):
        three.kind = np.array(["x", "y", "z"])  # frozen dataclass
    # the record does not share its attribute arrays with the caller
    group = np.array([1, 2, 3])
    g = Guides.make([curve(0), curve(1), curve(2)], "groove", group=group)
    group[0] = 99
    assert g.get("group").tolist() == [1, 2, 3]
    assert group.flags.writeable  # nor does it freeze the caller's array


def test_replace_keeps_the_others(three):
    new = three.replace(connected=[1, 0, 1])
    assert new.get("connected").tolist() == [1, 0, 1]
    assert new.get("group").tolist() == [10, 11, 12] and new.kind.tolist() == three.kind.tolist()
    assert "connected" not in three.attrs  # the original is untouched
    moved = three.replace(curves=[c + 1.0 for c in three.curves])
    np.testing.assert_array_equal(moved.roots, three.roots + 1.0)
    np.testing.assert_array_equal(moved.get("rootDistance"), three.get("rootDistance"))
    np.testing.assert_array_equal(three.roots[:, 0], [0, 1, 2])


@pytest.mark.parametrize("index", [[2, 0], np.array([False, True, True]), np.array([1])])
def test_select_keeps_attributes_with_their_guides(three, index):
    sub = three.select(index)
    picked = np.flatnonzero(index) if np.asarray(index).dtype == bool else np.asarray(index)
    assert names(sub) == picked.tolist()
    assert sub.kind.tolist() == three.kind[picked].tolist()
    assert sub.get("group").tolist() == [10 + i for i in picked]
    np.testing.assert_array_equal(sub.get("rootDistance"), [0.5 + i for i in picked])
    np.testing.assert_array_equal(sub.get("skinprimuv")[:, 0], picked.astype(float))
    assert set(sub.attrs) == set(three.attrs)
    for v in sub.attrs.values():
        assert not v.flags.writeable


def test_select_nothing_and_repeats(three):
    none = three.select(np.zeros(3, dtype=bool))
    assert len(none) == 0 and set(none.attrs) == set(three.attrs)
    twice = three.select([1, 1])
    assert names(twice) == [1, 1] and twice.get("group").tolist() == [11, 11]


def test_put_replaces_rows_in_place_with_their_attributes(three):
    other = Guides.make([curve(7), curve(8)], ["groove", "groove"], group=[70, 80], rootDistance=[7.5, 8.5])
    put = three.put([2, 0], other)
    assert names(put) == [8, 1, 7]
    assert put.kind.tolist() == ["groove", "groove", "groove"]
    assert put.get("group").tolist() == [80, 11, 70]
    np.testing.assert_array_equal(put.get("rootDistance"), [8.5, 1.5, 7.5])
    # an attribute the new rows lack takes its default there, the others keep theirs
    np.testing.assert_array_equal(put.get("skinprimuv")[1], [1.0, 1.1])
    np.testing.assert_array_equal(put.get("skinprimuv")[[0, 2]], Guides.make([curve(0)] * 2, "groove").get("skinprimuv"))
    assert names(three) == [0, 1, 2]  # the original is untouched
    assert names(three.put([], three.select([]))) == [0, 1, 2]
    with pytest.raises(ValueError, match="2 rows to replace but 1"):
        three.put([0, 1], other.select([0]))


def test_concat_fills_defaults_from_attributes(three):
    other = Guides.make([curve(7), curve(8)], "field", connected=[1, 1], rootDistance=[9.0, 8.0])
    both = Guides.concat([three, other])
    assert names(both) == [0, 1, 2, 7, 8]
    assert both.kind.tolist() == ["shortest", "groove", "field", "field", "field"]
    assert set(both.attrs) == {"group", "rootDistance", "skinprimuv", "connected"}
    # each record's values where it had them, the declared default where it had not
    assert both.get("group").tolist() == [10, 11, 12, ATTRIBUTES["group"][1], ATTRIBUTES["group"][1]]
    assert both.get("connected").tolist() == [0, 0, 0, 1, 1]
    np.testing.assert_array_equal(both.get("rootDistance"), [0.5, 1.5, 2.5, 9.0, 8.0])
    np.testing.assert_array_equal(both.get("skinprimuv"), [[0.0, 0.1], [1.0, 1.1], [2.0, 2.1], [0, 0], [0, 0]])
    assert both.get("group").dtype == np.int64 and both.get("skinprimuv").shape == (5, 2)
    # a record with no attribute at all fills NaN for a float attribute
    bare = Guides.make([curve(4)], "groove")
    mixed = Guides.concat([bare, three])
    assert np.isnan(mixed.get("rootDistance")[0]) and mixed.get("group").tolist() == [-1, 10, 11, 12]
    # the parts are untouched
    assert "connected" not in three.attrs and len(three) == 3


def test_primvars_name_what_is_written(three):
    g = three.replace(connected=[1, 0, 1])
    pv = g.primvars()
    assert pv["usdhair:guideId"].tolist() == [0, 1, 2]
    assert pv["usdhair:strategy"].tolist() == ["shortest", "groove", "field"]
    assert pv["usdhair:connected"].tolist() == [1, 0, 1]
    np.testing.assert_array_equal(pv["skinprimuv"], g.get("skinprimuv"))
    # provenance-only attributes (no primvar name) are not written
    written = {ATTRIBUTES[k][2] for k in g.attrs if ATTRIBUTES[k][2]}
    assert set(pv) == written | {"usdhair:guideId", "usdhair:strategy"}
    assert "group" not in pv and "rootDistance" not in pv
