"""§3.5 connection: circles connect, crossings do not, direction is respected."""

from __future__ import annotations

import numpy as np
import pytest

from usdhair.curves import resample
from usdhair.stages.connection import circle_fit_rms, connect_guides


def arc(a0, a1, r=80.0, centre=(0.0, 0.0, 0.0)):
    a = np.linspace(a0, a1, 200)
    return resample(np.stack([r * np.cos(a), r * np.sin(a), np.zeros_like(a)], 1) + centre, 2.0)


def test_circle_fit_is_exact_on_a_circle_and_a_line():
    a = np.linspace(0, 1, 20)
    pts = np.stack([30 * np.cos(a), 30 * np.sin(a), np.zeros(20)], 1)
    assert circle_fit_rms(pts) < 1e-9
    assert circle_fit_rms(np.stack([a * 40, 2 * a, 3 * a], 1)) < 1e-9


def test_two_arcs_of_one_circle_connect():
    first, second = arc(np.pi / 2, np.pi / 4), arc(np.pi / 4 - 0.15, 0.0)  # a 12 mm gap
    res = connect_guides([first, second])
    assert res.links == 1 and res.members == [[0, 1]]
    (joined,) = res.guides
    np.testing.assert_allclose(joined[0], first[0], atol=0.5)
    np.testing.assert_allclose(joined[-1], second[-1], atol=0.5)
    r = np.linalg.norm(joined[:, :2], axis=1)
    assert np.max(np.abs(r - 80.0)) < 0.5  # the refitted guide follows the circle over the gap
    seg = np.linalg.norm(np.diff(joined, axis=0), axis=1)
    assert seg.max() <= 2.0 + 1e-9
    assert res.connected.tolist() == [True]


def test_crossing_lines_do_not_connect():
    a = resample(np.array([[0, 0, 0], [40, 0, 0]], dtype=float), 2.0)
    b = resample(np.array([[45, -20, 0], [45, 20, 0]], dtype=float), 2.0)
    res = connect_guides([a, b])
    assert res.links == 0 and len(res.guides) == 2


def test_tip_joins_root_only():
    first, second = arc(np.pi / 2, np.pi / 4), arc(np.pi / 4 - 0.15, 0.0)
    # second reversed: its root is now far away, its tip meets first's tip
    res = connect_guides([first, second[::-1]])
    assert res.links == 0


def test_greedy_order_and_no_double_use():
    first = arc(np.pi / 2, np.pi / 4)
    good = arc(np.pi / 4 - 0.1, 0.0)
    worse = arc(np.pi / 4 - 0.1, 0.0, r=81.0)
    res = connect_guides([first, good, worse])
    assert res.links == 1
    assert [0, 1] in res.members and [2] in res.members


@pytest.mark.parametrize("n", [0, 1])
def test_trivial_inputs(n):
    res = connect_guides([arc(0, 1)] * n)
    assert res.links == 0 and len(res.guides) == n
