"""§3.4 root choice: parting first, else the highest end; rising reverses."""

from __future__ import annotations

import numpy as np

from usdhair.stages.direction import orient_guides

G = np.array([0.0, -1.0, 0.0])


def line(a, b, n=20):
    return np.linspace(a, b, n)


def test_gravity_roots_at_the_highest_end():
    guides = [line([0, 0, 0], [0, 50, 0]), line([5, 80, 0], [5, 10, 0])]
    out, by_parting = orient_guides(guides, G)
    assert out[0][0][1] == 50 and out[1][0][1] == 80
    assert not by_parting.any()
    assert guides[0][0][1] == 0  # inputs untouched


def test_parting_roots_at_the_end_nearest_the_line():
    parting = np.array([[0.0, 0.0, z] for z in np.linspace(-50, 50, 21)])
    # A guide rising away from the parting (hair combed up and over): root at its low end.
    near = line([10, 0, 0], [60, 40, 0])
    far = line([400, 300, 0], [400, 100, 0])
    out, by_parting = orient_guides([near, far], G, parting_points=parting, parting_influence=110.0)
    np.testing.assert_allclose(out[0][0], [10, 0, 0])
    assert by_parting.tolist() == [True, False]
    np.testing.assert_allclose(out[1][0], [400, 300, 0])  # out of reach: gravity decides


def test_influence_distance_is_respected():
    parting = np.array([[0.0, 0.0, 0.0]])
    g = line([120, 0, 0], [120, 50, 0])
    _, by = orient_guides([g], G, parting_points=parting, parting_influence=110.0)
    assert not by[0]
    _, by = orient_guides([g], G, parting_points=parting, parting_influence=130.0)
    assert by[0]


def test_rising_reverses_and_ignores_the_parting():
    parting = np.array([[0.0, 50.0, 0.0]])
    out, by = orient_guides([line([0, 50, 0], [0, 0, 0])], G, parting_points=parting, flow="rising")
    assert out[0][0][1] == 0 and not by.any()
