"""Chart dilation: fills padding with the chart's own values, never a neighbour's."""

from __future__ import annotations

import numpy as np

from baker.dilate import dilate_charts


def test_two_charts_do_not_bleed():
    image = np.zeros((1, 12, 12, 1), np.float32)
    chart = np.full((1, 12, 12), -1)
    chart[0, 2:10, 1:4], image[0, 2:10, 1:4, 0] = 0, 1.0   # chart 0, value 1
    chart[0, 2:10, 7:10], image[0, 2:10, 7:10, 0] = 1, 5.0  # chart 1, value 5
    out, out_chart = dilate_charts(image, chart, passes=2)
    # every filled texel holds the value of the chart it was given to
    np.testing.assert_array_equal(out[0, ..., 0][out_chart[0] == 0], 1.0)
    np.testing.assert_array_equal(out[0, ..., 0][out_chart[0] == 1], 5.0)
    # the two-texel ring around each chart is filled
    assert (out_chart[0, 0:12, 0:6] >= 0).sum() == 12 * 6
    assert (out_chart[0, 1:11, 5:6] >= 0).all()
    # the original texels are untouched
    np.testing.assert_array_equal(out[0, 2:10, 1:4, 0], 1.0)


def test_dilated_value_is_mean_of_neighbours():
    image = np.zeros((1, 3, 3, 2), np.float32)
    chart = np.full((1, 3, 3), -1)
    chart[0, 0, 0], image[0, 0, 0] = 4, (2.0, 0.0)
    chart[0, 0, 2], image[0, 0, 2] = 4, (4.0, 2.0)
    out, _ = dilate_charts(image, chart, passes=1)
    np.testing.assert_allclose(out[0, 0, 1], (3.0, 1.0))
    np.testing.assert_allclose(out[0, 1, 1], (3.0, 1.0))
    np.testing.assert_allclose(out[0, 1, 0], (2.0, 0.0))


def test_holes_inside_a_chart_are_refilled_from_valid_neighbours():
    image = np.zeros((1, 10, 10, 1), np.float32)
    chart = np.full((1, 10, 10), -1)
    chart[0, 1:9, 1:9], image[0, 1:9, 1:9, 0] = 3, 2.0
    holes = np.zeros((1, 10, 10), bool)
    holes[0, 2:8, 2:8] = True  # six texels across: needs three passes, more than padding
    image[holes] = 99.0  # meaningless values from inside geometry
    out, out_chart = dilate_charts(image, chart, passes=1, holes=holes)
    np.testing.assert_array_equal(out[0, 1:9, 1:9, 0], 2.0)
    assert (out_chart[0, 1:9, 1:9] == 3).all()
    assert (out_chart[0] >= 0).sum() == 100  # and one texel of padding all round
