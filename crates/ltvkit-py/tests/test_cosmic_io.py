"""Output-COSMIC from Python: the published sid reference, H = I against COSMIC, the command
line bitwise, and bad input."""

import json

import numpy as np
import pytest

import ltvkit
from conftest import REPO

REFERENCE = REPO / "crates" / "ltvkit" / "tests" / "data" / "output_cosmic_reference.json"


def reference():
    case = json.loads(REFERENCE.read_text())
    y = np.array(case["input"]["Y"])
    u = np.array(case["input"]["U"])[:, None]
    return case, y, u, np.array(case["input"]["H"], float)


def relative(got, want):
    return np.abs(got - want).max() / np.abs(want).max()


def test_reproduces_the_published_reference():
    case, y, u, h = reference()
    fit = ltvkit.cosmic_io(y, u, h, lambda_=case["params"]["Lambda"])
    a, b = ltvkit.sid.to_sid_model(fit.model)
    tol = case["tolerance"]
    assert relative(a, np.array(case["output"]["A"])) < tol["A_rel"]
    assert relative(b, np.array(case["output"]["B"])) < tol["B_rel"]
    assert np.allclose(fit.cost, case["output"]["Cost"], rtol=tol["Cost_rel"], atol=0)
    assert (fit.status, fit.iterations) == ("converged", len(case["output"]["Cost"]))
    assert fit.states.shape == (1, 41, 3)


def test_identity_h_is_cosmic(rng):
    x = rng.standard_normal((3, 61, 2)).cumsum(axis=1) * 0.1
    u = rng.standard_normal((3, 60, 1))
    fit = ltvkit.cosmic_io(x, u, np.eye(2), lambda_=0.5, dt=0.1)
    assert fit.model == ltvkit.cosmic(x, u, lambda_=0.5, dt=0.1).model
    assert fit.status == "states_recovered" and fit.iterations == 0
    assert np.array_equal(fit.states, x)
    ragged = ltvkit.cosmic_io([x[0], x[1, :41]], [u[0], u[1, :40]], np.eye(2), lambda_=0.5)
    assert isinstance(ragged.states, list) and ragged.states[1].shape == (41, 2)


def test_the_command_line_gives_the_same_model(tmp_path, cli):
    case, y, u, h = reference()
    np.savez(tmp_path / "y.npz", y=y[None], u=u[None], dt=np.float64(1.0))
    out = json.loads(cli("cosmic-io", "--data", tmp_path / "y.npz", "--h", "1,0,0;0,1,0",
                         "--lambda", "1e5", "--out", tmp_path / "m.npz", "--json"))
    fit = ltvkit.cosmic_io(y, u, h, lambda_=1e5)
    assert ltvkit.load_model(tmp_path / "m.npz") == fit.model
    assert out["iterations"] == fit.iterations and out["status"] == fit.status
    with np.load(tmp_path / "m.npz") as npz:
        assert np.array_equal(npz["x_hat"], fit.states) and np.array_equal(npz["h"], h)


@pytest.mark.parametrize(
    "change, message",
    [
        (dict(h=np.ones((3, 3))), "H"),
        (dict(h=np.ones(3)), "h: expected (ny, n)"),
        (dict(h=np.full((2, 3), np.nan)), "H"),
        (dict(noise_cov=np.ones((3, 3))), "noise_cov"),
        (dict(noise_cov=-1.0), "noise covariance R"),
        (dict(lambda_=-1.0), "lambda"),
        (dict(tolerance=0.0), "tolerance"),
        (dict(y=np.ones((41, 2, 2, 2))), "y: expected"),
        (dict(u=np.ones((39, 1))), "trajectory 0"),
        (dict(y=[], u=[]), "y: an empty list"),
    ],
)
def test_bad_input_is_named(change, message):
    _, y, u, h = reference()
    args = dict(y=y, u=u, h=h) | change
    y, u, h = args.pop("y"), args.pop("u"), args.pop("h")
    with pytest.raises(ltvkit.LtvkitError, match=message.replace("(", r"\(").replace(")", r"\)")):
        ltvkit.cosmic_io(y, u, h, **args)


def x0_from_outputs(model, y, u, h, samples=20):
    """The initial state that best explains the first outputs under the model (least squares)."""
    n = model.a.shape[1]
    rows, rhs, phi, drive = [], [], np.eye(n), np.zeros(n)
    for k in range(samples):
        rows.append(h @ phi)
        rhs.append(y[k] - h @ drive)
        drive = model.a[k] @ drive + model.b[k] @ u[k]
        phi = model.a[k] @ phi
    return np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]


def test_positions_only_on_the_ltv_plant_as_the_readme_says():
    """README: positions only (h = [1 0], seed 42, lambda = 0.03): 654 iterations, position
    RMSE 0.19 from an initial state fitted to the first 20 outputs, against 0.0076 for COSMIC
    with the full state (positions' RMS 1.6)."""
    train = ltvkit.paper.simulate("ltv", "train", seed=42)
    test = ltvkit.paper.simulate("ltv", "test", seed=42)
    h = np.array([[1.0, 0.0]])
    fit = ltvkit.cosmic_io(train.x[:, :, :1], train.u, h, lambda_=10**-1.5, dt=train.dt, max_iterations=1000)
    assert (fit.status, fit.iterations) == ("converged", 654)

    def position_rmse(model, x0s):
        return np.mean([np.sqrt(np.mean((model.predict(x0, u)[:, 0] - x[:, 0]) ** 2))
                        for x, u, x0 in zip(test.x, test.u, x0s)])

    x0s = [x0_from_outputs(fit.model, x[:, :1], u, h) for x, u in zip(test.x, test.u)]
    assert 0.185 < position_rmse(fit.model, x0s) < 0.195
    full = ltvkit.cosmic(train, lambda_=10**-1.5).model
    x0s = [x0_from_outputs(full, x[:, :1], u, h) for x, u in zip(test.x, test.u)]
    assert 0.0070 < position_rmse(full, x0s) < 0.0080
    assert 1.55 < np.sqrt(np.mean(test.x[:, :, 0] ** 2)) < 1.65
