from __future__ import annotations

import numpy as np
import pytest

from rdw_core.errors import InvalidParamsError
from rdw_core.params import ControllerParams


def test_defaults_follow_the_paper() -> None:
    p = ControllerParams()
    assert (p.k, p.delta, p.orientations, p.min_radius) == (10, 0.5, 30, 7.5)
    assert (p.gain_t_min, p.gain_t_max, p.buffer) == (0.86, 1.26, 0.4)


def test_candidate_curvatures_follow_equation_two() -> None:
    p = ControllerParams()
    curv = p.curvatures
    assert curv.shape == (21,)
    assert curv[-1] == 0.0
    # i = 1, 2: radius R to the left then the right.
    assert curv[0] == pytest.approx(1 / 7.5)
    assert curv[1] == pytest.approx(-1 / 7.5)
    # The largest radius is R / cos(pi/2 (k-1)/k), about 48 m for k = 10.
    radii = 1 / np.abs(curv[:-1])
    assert radii.max() == pytest.approx(7.5 / np.cos(np.pi / 2 * 9 / 10))
    assert np.all(radii >= 7.5 - 1e-12)
    assert np.all(np.sign(curv[:-1]) == np.tile([1, -1], 10))


def test_headings_are_lambda_even_steps() -> None:
    h = ControllerParams(orientations=4).headings
    np.testing.assert_allclose(np.sort(h), [0, np.pi / 2, np.pi, 3 * np.pi / 2], atol=1e-12)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"k": 0},
        {"delta": 0.0},
        {"gain_t_max": 0.5},
        {"buffer": float("nan")},
        {"buffer": 0.0},  # the rule would fire only once a user is already outside
        {"min_radius": -1},
    ],
)
def test_bad_parameters_name_themselves(kwargs: dict[str, float]) -> None:
    with pytest.raises(InvalidParamsError, match=next(iter(kwargs))):
        ControllerParams(**kwargs)  # type: ignore[arg-type]


def test_params_are_frozen_and_keyword_only() -> None:
    p = ControllerParams()
    with pytest.raises(AttributeError):
        p.k = 3  # type: ignore[misc]
    with pytest.raises(TypeError):
        ControllerParams(10)  # type: ignore[call-arg]
