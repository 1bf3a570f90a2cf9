"""Where rounding makes F flicker around its root, the event is the first float with F > 0."""

from __future__ import annotations

import math

import pytest

from etswarm.agents.law import Interval, first_crossing

pytestmark = pytest.mark.pure

# F is 0, > 0, > 0, 0 on four consecutive floats around 0.2149 (found by sampling).
FLICKER = Interval(0.980669602495146, -5.4446423134415864, 7.557753938332722, 0.7792719283109794,
                   3.432067151547703, 0.4186937254314426, 1.2244047988507418, 1.2646646602916634,
                   0.6757119330066801)  # fmt: skip


def test_the_first_of_several_float_boundaries_is_the_event() -> None:
    """Settling that widens its bracket too far lands on a later boundary; the answer is the first."""
    tau = first_crossing(FLICKER, 0.3)
    assert tau == 0.2149089065059828
    floats = [math.nextafter(tau, 0.0), tau, math.nextafter(tau, 1.0)]
    floats.append(math.nextafter(floats[-1], 1.0))
    assert [FLICKER.trigger(x) > 0.0 for x in floats] == [False, True, True, False]
