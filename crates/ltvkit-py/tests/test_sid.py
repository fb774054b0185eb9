"""Converters to and from the sid toolbox's layout."""

import numpy as np

import ltvkit
from conftest import random_system, trajectories


def test_data_and_models_round_trip_through_sids_layout(rng):
    a, b = random_system(rng, 30, 2, 1)
    x, u = trajectories(rng, a, b, 4)
    sx, su = ltvkit.sid.to_sid_data(x, u)
    assert sx.shape == (31, 2, 4) and su.shape == (30, 1, 4)
    assert np.array_equal(sx[:, :, 3], x[3]) and np.array_equal(su[:, :, 1], u[1])
    bx, bu = ltvkit.sid.from_sid_data(sx, su)
    assert np.array_equal(bx, x) and np.array_equal(bu, u)
    assert ltvkit.cosmic(*ltvkit.sid.from_sid_data(sx, su)).model == ltvkit.cosmic(x, u).model
    model = ltvkit.Model(a, b, dt=0.1)
    sa, sb = ltvkit.sid.to_sid_model(model)
    assert sa.shape == (2, 2, 30) and np.array_equal(sa[:, :, 7], a[7]) and np.array_equal(sb[:, :, 7], b[7])
    assert ltvkit.sid.from_sid_model(sa, sb, dt=0.1) == model
    one_x, one_u = ltvkit.sid.from_sid_data(x[0], u[0])
    assert np.array_equal(one_x, x[0]) and np.array_equal(one_u, u[0])
