"""What the plots draw besides the signals (app/ui/views/plots.py): each joint's predicted bound."""
import math

import numpy as np

from app.ui.views.series import Overlay, with_overlay

LABELS = ["bound 1 +", "bound 1 −", "bound 2 +", "bound 2 −"]


def test_each_joint_gets_its_own_bound_from_where_it_stays_inside():
    """Joint 1 (bound 0.05) enters for good at t = 0.5; joint 2 (bound 0.0006, the PUMA's joint 2
    was drawn at the largest joint's level) never does: no line for it. Before, one line at the
    largest bound ran across every joint's plot and the whole transient."""
    t = np.linspace(0.0, 1.0, 11)
    e1 = np.where(t < 0.45, 0.2, 0.01)
    e2 = np.full(11, 0.002)
    data = with_overlay(t, [e1, e2], LABELS, Overlay([], [], 0.01, [0.05, 0.0006]), False)
    b1p, b1m, b2p, b2m = data[3:]
    assert np.all(np.isnan(b1p[t < 0.45])) and np.all(b1p[t >= 0.5] == 0.05) and np.all(b1m[t >= 0.5] == -0.05)
    assert np.all(np.isnan(b2p)) and np.all(np.isnan(b2m))


def test_no_bound_no_line_and_the_log_view_draws_log10():
    t = np.linspace(0.0, 1.0, 11)
    logged = [np.log10(np.full(11, 1e-4)), np.log10(np.full(11, 1e-4))]
    data = with_overlay(t, logged, ["bound 1", "bound 2"], Overlay([], [], 0.01, [1e-3, math.nan]), True)
    assert np.allclose(data[3], -3.0) and np.all(np.isnan(data[4]))  # joint 2: sampled control, no bound


def test_in_compare_mode_the_bound_follows_case_a():
    t = np.linspace(0.0, 1.0, 11)
    a1, b1 = np.full(11, 0.001), np.full(11, 0.5)  # A inside its bound from the start, B never
    a2, b2 = np.full(11, 0.5), np.full(11, 0.001)
    data = with_overlay(t, [a1, b1, a2, b2], LABELS, Overlay([], [], 0.01, [0.01, 0.01]), False, per_joint=2)
    assert np.all(data[5] == 0.01) and np.all(np.isnan(data[7]))


def test_the_curves_per_joint_are_told_not_guessed_from_their_count():
    """Four joints, bounds known for the first two: joint 2's line follows joint 2's curve (the
    count of curves, 4 = 2 × 2 bounds, read as compare mode took joint 3's)."""
    t = np.linspace(0.0, 1.0, 11)
    inside, outside = np.full(11, 0.001), np.full(11, 0.5)
    data = with_overlay(t, [outside, inside, outside, outside], ["bound 1", "bound 2"], Overlay([], [], 0.01, [0.01, 0.01]), False)
    assert np.all(np.isnan(data[5])) and np.all(data[6] == 0.01)


def test_markers_close_together_are_drawn_apart_not_joined():
    """Issue 31: two joints' predicted times 1 ms apart were drawn as a zigzag (lo, hi, lo, hi in a
    row, joined by uPlot). Each marker's samples are followed by a NaN in its series."""
    t = np.linspace(0.0, 1.0, 11)
    curves = [np.linspace(0.2, 0.0, 11), np.linspace(-0.2, 0.0, 11)]
    data = with_overlay(t, curves, ["t_e measured", "t_e predicted"], Overlay([0.9, 0.9], [0.301, 0.302], None, []), False)
    x, predicted = data[0], data[4]
    finite = np.flatnonzero(np.isfinite(predicted))
    assert len(finite) == 4 and np.all(np.diff(x) >= 0)  # two markers, x still sorted
    first, second = finite[:2], finite[2:]
    assert second[0] - first[1] >= 2 and np.isnan(predicted[first[1] + 1])  # a gap between them
    assert predicted[first[0]] < predicted[first[1]] and np.allclose(x[first], 0.301)
