"""The guided search measures a place only as well as the points pin it (``plateau_spread``): along
an axis where the box could slide and hold about as many points, the blend keeps the prediction
(``TrackingParams.search_spread``, off by default: see its docstring for the measured trade-off)."""

from __future__ import annotations

import numpy as np

from sane.tracking import TrackingParams, track_next_frame
from sane.tracking.guided import blend
from sane.tracking.search import PLATEAU_LOSS, greedy_search, plateau_spread

OFFSETS = np.linspace(-0.5, 0.5, 11)


def test_a_ridge_of_equal_counts_is_wide_along_it_and_narrow_across():
    counts = np.zeros((11, 11))
    counts[:, 5] = 100.0  # every place along the first axis holds all points, one column across
    counts[:, 4] = counts[:, 6] = 100.0 - PLATEAU_LOSS - 1  # a step across loses more than the noise
    along, across = plateau_spread(counts, OFFSETS)
    assert along == np.std(OFFSETS) and across == 0.0
    counts[:, 4] = 100.0 - PLATEAU_LOSS  # a loss within the noise is as good
    assert plateau_spread(counts, OFFSETS)[1] > 0.0


def test_a_sharp_peak_has_no_spread_and_an_empty_grid_is_all_uncertain():
    counts = np.zeros((11, 11))
    counts[5, 5] = 50.0
    assert np.all(plateau_spread(counts, OFFSETS) == 0.0)
    assert np.allclose(plateau_spread(np.zeros((11, 11)), OFFSETS), np.std(OFFSETS))


def test_the_blend_keeps_the_prediction_along_the_axis_the_points_leave_open():
    pred = np.array([[20.0, 0.0, -1.0, 4.0, 1.8, 1.5, 0.0]])
    searched = pred.copy()
    searched[0, :2] += [0.4, 0.2]  # 0.4 m along the box, 0.2 m across
    plain = blend(pred, searched, [0.1], 0.08)
    wide_along = blend(pred, searched, [0.1], 0.08, spread=[[1.0, 0.0]])
    assert np.allclose(wide_along[0, 1] - pred[0, 1], plain[0, 1] - pred[0, 1])  # across: as before
    assert abs(wide_along[0, 0] - pred[0, 0]) < 0.1 * abs(plain[0, 0] - pred[0, 0])  # along: the prediction


def _face(x0: float, n_rows: int = 8, n_cols: int = 35) -> np.ndarray:
    """The rear face of a car driving away (x0: the face's distance), a grid of returns, on a road
    (the rings before it, at z = -1.7)."""
    y, z = np.meshgrid(np.linspace(-0.85, 0.85, n_cols), np.linspace(-1.3, -0.4, n_rows))
    face = np.column_stack([np.full(y.size, x0), y.ravel(), z.ravel()])
    gx, gy = np.meshgrid(np.arange(x0 - 8.0, x0 - 0.5, 1.5), np.linspace(-4.0, 4.0, 40))
    road = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, -1.7)])
    pts = np.vstack([face, road])
    return np.column_stack([pts, np.zeros(len(pts))])


def test_an_end_on_car_slides_along_its_length_on_its_face_alone():
    """Only its rear face is seen: along its length the search's place is as good anywhere the face
    stays inside the box, across it the face pins it."""
    box = np.array([42.0, 0.0, -0.95, 4.2, 1.8, 1.5, 0.0])
    res = greedy_search(_face(40.0), box, TrackingParams(), padding=0.5)
    assert res.spread[0] > 2 * res.spread[1]


def test_guided_follows_the_prediction_of_an_end_on_car():
    """A car driving away at 10 m/s, seen end-on: its history says where it is; the face alone
    does not say where along its length the box sits, so the carried box keeps to the motion."""
    from sane.tracking import Observation

    box0 = np.array([40.0, 0.0, -0.95, 4.2, 1.8, 1.5, 0.0])
    hist = [Observation(box0 - np.array([k, 0, 0, 0, 0, 0, 0.0]), -0.1 * k, None) for k in (3, 2, 1)]
    truth = box0 + np.array([1.0, 0, 0, 0, 0, 0, 0])
    face = _face(truth[0] - 2.1 + 0.6)  # the face 0.6 m inside the (looser) reference box
    off = TrackingParams()  # off by default: a worker's history is less sure than the filter assumes
    on = TrackingParams(search_spread=True)
    kw = dict(time_prev=0.0, time_next=0.1)
    err_on = abs(track_next_frame(box0[None], [hist], face, params=on, **kw)[0, 0] - truth[0])
    err_off = abs(track_next_frame(box0[None], [hist], face, params=off, **kw)[0, 0] - truth[0])
    assert err_on < err_off
