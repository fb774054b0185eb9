"""Bad input raises LtvkitError naming the argument; random input never crashes the interpreter."""

import subprocess
import sys
import textwrap

import numpy as np
import pytest

import ltvkit
from conftest import random_system, trajectories

X = np.zeros((3, 11, 2))
U = np.zeros((3, 10, 1))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(x=np.full((3, 11, 2), np.nan), u=U), "non-finite value in trajectory 0, step 0, x1"),
        (dict(x=X, u=np.where(np.arange(10)[None, :, None] == 4, np.inf, U)), "trajectory 0, step 4, u1"),
        (dict(x=X[0, :, 0], u=U), "x: expected (L, N+1, p)"),
        (dict(x=X[None], u=U), "x: expected (L, N+1, p)"),
        (dict(x=X, u=U[:2]), "x holds 3 trajectories but u holds 2"),
        (dict(x=X[:, :10], u=U), "trajectory 0 states: expected 11 samples"),
        (dict(x=X.astype(object), u=U), "x: expected floating-point values, got dtype object"),
        (dict(x=X.astype(int), u=U), "x: expected floating-point values, got dtype int64"),
        (dict(x=X.astype(complex), u=U), "x: expected floating-point values"),
        (dict(x=X, u=U.astype(bool)), "u: expected floating-point values"),
        (dict(x=[], u=[]), "x: an empty list"),
        (dict(x=X[:0], u=U[:0]), "x: no trajectories"),
        (dict(x=X[:, :, :0], u=U), "expected at least one state"),
        (dict(x=[X[0], X[1][:, :1]], u=[U[0], U[1]]), "trajectory 1 states: expected 2 states"),
        (dict(x=[X[0], X[1, :, 0]], u=[U[0], U[1]]), "x[1]: expected a 2-D"),
        (dict(x="abc", u=U), "x: expected floating-point values"),
        (dict(x=X, u=None), "u: missing"),
        (dict(x=X, u=U, lambda_=-1.0), "lambda"),
        (dict(x=X, u=U, lambda_=np.nan), "lambda_: must be finite"),
        (dict(x=X, u=U, lambda_=np.ones(3)), "per-step lambda: expected 9 values"),
        (dict(x=X, u=U, lambda_="big"), "lambda"),
        (dict(x=X, u=U, dt=0.0), "dt"),
    ],
)
def test_cosmic_refuses_bad_input_naming_it(kwargs, message):
    with pytest.raises(ltvkit.LtvkitError) as err:
        ltvkit.cosmic(**kwargs)
    assert message in str(err.value)
    assert isinstance(err.value, ValueError)


def test_other_entry_points_name_their_arguments(rng):
    a, b = random_system(rng, 10, 2, 1)
    x, u = trajectories(rng, a, b, 3)
    model = ltvkit.Model(a, b)
    cases = [
        (lambda: ltvkit.Model(a[:, :1], b), "a: expected (N, p, p)"),
        (lambda: ltvkit.Model(a, b[:5]), "b: expected (10, 2, q)"),
        (lambda: ltvkit.Model(a * np.nan, b), "non-finite value in model A(0)"),
        (lambda: model.predict(np.zeros(3), u[0]), "x0, u: 3 states and 1 inputs, the model has 2 and 1"),
        (lambda: model.predict(np.zeros((2, 2)), u), "2 initial states but 3 input sequences"),
        (lambda: model.predict(np.zeros(2), np.zeros((11, 1))), "at most 10 steps"),
        (lambda: ltvkit.lqr(model, q=-np.eye(2), r=1.0), "positive semi-definite"),
        (lambda: ltvkit.lqr(model, q=np.ones((3, 3)), r=1.0), "q: expected a scalar, a vector of 2"),
        (lambda: ltvkit.lqr(model, q=1.0, r=1.0, reference=np.zeros((5, 2))), "reference: expected (11, 2)"),
        (lambda: ltvkit.tv(x, u, max_iter=0), "max_iter"),
        (lambda: ltvkit.tv(x, u, no_such_setting=1), "no_such_setting"),
        (lambda: ltvkit.tvera(x, u, [True]), "free: 1 flags for 3 trajectories"),
        (lambda: ltvkit.tvera(x, u, future_steps=-1), "future_steps"),
        (lambda: ltvkit.tune("nope", (x, u), (x, u)), "unknown method `nope`"),
        (lambda: ltvkit.tune("cosmic", x, (x, u)), "train: expected a Dataset or an (x, u)"),
        (lambda: ltvkit.tune("cosmic", (x, u), (x, u), grid={"lambda": {"start": 0, "stop": 1, "points": 0}}), "points"),
        (lambda: ltvkit.Dataset(x, u, free="yes"), "free"),
        (lambda: ltvkit.paper.simulate("nope", "train"), "unknown scenario `nope`"),
        (lambda: ltvkit.paper.simulate("ltv", "train", config={"plant": {"dt": -1.0}}), "dt"),
        (lambda: ltvkit.paper.simulate("ltv", "train", config={"plantt": {}}), "plantt"),
        (lambda: ltvkit.paper.track(ltvkit.Model(a, b, dt=0.01), "ltv", config={"plant": {"horizon": 0.05}}), "the model covers 10 steps"),
        (lambda: ltvkit.sid.from_sid_model(a[0], b), "a: expected sid's (rows, cols, N)"),
    ]
    for call, message in cases:
        with pytest.raises(ltvkit.LtvkitError) as err:
            call()
        assert message in str(err.value), (message, str(err.value))


def test_a_file_the_system_refuses_is_an_os_error_naming_it():
    with pytest.raises(FileNotFoundError) as err:
        ltvkit.load_model("/nonexistent/model.npz")
    assert err.value.filename == "/nonexistent/model.npz"
    assert "cannot open" in str(err.value)
    with pytest.raises(FileNotFoundError):
        ltvkit.load_dataset("/nonexistent/data.npz")
    with pytest.raises(OSError):
        ltvkit.Model(np.zeros((1, 1, 1)), np.zeros((1, 1, 1))).save("/nonexistent/dir/m.npz")


FUZZ = textwrap.dedent(
    """
    import warnings
    import numpy as np, ltvkit
    warnings.simplefilter("ignore")
    rng = np.random.default_rng(7)
    dtypes = [np.float64, np.float32, np.float16, np.int64, np.int8, np.uint16, bool, complex, object, "U3"]
    raised = 0
    def array():
        shape = tuple(int(s) for s in rng.integers(0, 5, size=rng.integers(0, 5)))
        values = rng.standard_normal(shape) * 10.0 ** rng.integers(-300, 300)
        if rng.random() < 0.2:
            values.flat[:1] = rng.choice([np.nan, np.inf, -np.inf])
        a = values.astype(dtypes[rng.integers(len(dtypes))])
        return np.asfortranarray(a) if rng.random() < 0.3 else a
    def arg():
        r = rng.random()
        return [array() for _ in range(rng.integers(0, 3))] if r < 0.2 else (None if r < 0.25 else array())
    def pair():
        # Mostly well-formed (x, u), sometimes with one size, dtype or value spoiled.
        if rng.random() < 0.15:
            return arg(), arg()
        l, n, p, q = (int(v) for v in rng.integers(1, 5, size=4))
        q = q - 1
        shape_x, shape_u = [l, n + 1, p], [l, n, q]
        if rng.random() < 0.2:
            (shape_x if rng.random() < 0.5 else shape_u)[rng.integers(3)] += int(rng.integers(-1, 2))
        x = rng.standard_normal([max(v, 0) for v in shape_x])
        u = rng.standard_normal([max(v, 0) for v in shape_u])
        if rng.random() < 0.1 and x.size:
            x.flat[rng.integers(x.size)] = np.nan
        dtype = [np.float64, np.float32, np.int32][rng.integers(3)] if rng.random() < 0.2 else np.float64
        return x.astype(dtype), (list(u) if rng.random() < 0.2 else u)
    def value(depth=0):
        # Any Python value a setting, grid or configuration entry might be given.
        r = rng.integers(12 if depth < 3 else 8)
        return [
            lambda: float(rng.choice([0.0, 1.0, -1.0, 1e300, np.nan, np.inf, 0.5])),
            lambda: int(rng.choice([0, 1, -1, 7, 2**40])) * int(rng.choice([1, 10**15])),
            lambda: bool(rng.integers(2)),
            lambda: None,
            lambda: "x" * int(rng.integers(0, 3)),
            lambda: np.longdouble(rng.standard_normal()),
            lambda: np.float32(rng.standard_normal()),
            lambda: array(),
            lambda: [value(depth + 1) for _ in range(rng.integers(0, 3))],
            lambda: {k: value(depth + 1) for k in rng.choice(["start", "stop", "points", "dt", "lambda", "a"], size=rng.integers(0, 3))},
            lambda: tuple(value(depth + 1) for _ in range(rng.integers(0, 3))),
            lambda: {"threshold": value(depth + 1), "window": value(depth + 1)},
        ][r]()
    keys = {
        "tv": ["order", "alpha", "eps_abs", "max_iter", "rho", "adaptive_rho", "anderson", "refit", "bogus"],
        "tvera": ["future_steps", "past_steps", "order", "window", "p", "q"],
        "tvokid": ["observer_order", "future_steps", "past_steps", "order", "o"],
        "lti": ["ridge"],
        "cosmic": ["lambda_"],
    }
    def settings(method):
        names = keys[method]
        return {k: value() for k in rng.choice(names, size=rng.integers(0, min(3, len(names) + 1)), replace=False)}
    good = ltvkit.Dataset(np.cumsum(rng.standard_normal((6, 31, 2)), axis=1), rng.standard_normal((6, 30, 1)))
    calls = [
        lambda: ltvkit.cosmic(*pair(), lambda_=rng.choice([0.1, 1e-12, 1e12, -1.0, np.nan])),
        lambda: (lambda m: ltvkit._native.fit(m, good, **settings(m)))(str(rng.choice(list(keys)))),
        lambda: ltvkit.tune(str(rng.choice(list(keys))), good, good, grid=value()),
        lambda: ltvkit.paper.simulate("ltv", "ensemble", trajectories=2, free=2, config={"plant": value(), "excitation": value()}),
        lambda: ltvkit.paper.simulate("ltv", "train", seed=value(), trajectories=value()),
        lambda: ltvkit.lti(*pair()),
        lambda: ltvkit.tv(*pair(), max_iter=20),
        lambda: ltvkit.tvera(*pair(), [bool(b) for b in rng.integers(0, 2, size=rng.integers(1, 5))], future_steps=1, past_steps=1),
        lambda: ltvkit.tvokid(*pair(), [True, False, True, False][: rng.integers(1, 5)], future_steps=1, past_steps=1, observer_order=1),
        lambda: ltvkit.Model(arg(), arg(), float(rng.choice([0.1, 0.0, np.nan]))),
        lambda: ltvkit.Model(np.ones((3, 2, 2)) * 0.5, np.ones((3, 2, 1))).predict(arg(), arg()),
        lambda: ltvkit.Model(np.ones((3, 2, 2)) * 0.5, np.ones((3, 2, 1))).loss(arg(), arg()),
        lambda: ltvkit.lqr(ltvkit.Model(np.ones((3, 2, 2)), np.ones((3, 2, 1))), q=arg(), r=arg(), reference=arg()),
        lambda: ltvkit.CosmicStats.from_data(*pair()),
        lambda: ltvkit.tune("cosmic", pair(), pair(), grid={"lambda": {"start": -2, "stop": 2, "points": 3}}),
        lambda: ltvkit.CosmicStats.from_bytes(bytes(rng.integers(0, 256, size=rng.integers(0, 200)).astype(np.uint8))),
        lambda: ltvkit.Dataset(*pair(), dt=0.1, free=arg()),
    ]
    for i in range(1000):
        try:
            calls[i % len(calls)]()
        except ltvkit.LtvkitError:
            raised += 1
        except TypeError as e:
            # Python's own argument checks (a str where a float goes) name the argument.
            assert "argument" in str(e) or "must be" in str(e), e
            raised += 1
    print(raised)
    """
)


def test_a_thousand_random_shapes_and_dtypes_never_crash_the_interpreter():
    done = subprocess.run([sys.executable, "-c", FUZZ], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    raised = int(done.stdout)
    assert 100 < raised < 900, f"{raised} of 1000 calls raised: the draws should mix good and bad input"


def test_what_review_found_raises_cleanly(rng):
    a, b = random_system(rng, 10, 2, 1)
    x, u = trajectories(rng, a, b, 3)
    data = ltvkit.Dataset(x, u)
    deep = 0.1
    for _ in range(100_000):
        deep = [deep]
    cycle = []
    cycle.append(cycle)
    cases = [
        (lambda: ltvkit.cosmic(x, u, lambda_=deep), "nested more than 32 levels"),
        (lambda: ltvkit.tv(x, u, refit=cycle), "nested more than 32 levels"),
        (lambda: ltvkit.cosmic(x, u, lambda_=np.longdouble(np.inf)), "lambda_: must be finite"),
        (lambda: ltvkit.tune("cosmic", data, data, grid={"lambda": {"start": -6, "stop": 6, "points": 10**12}}), "lambda.points"),
        (lambda: ltvkit.tune("tvokid", data, data, grid={"observer_order": list(range(1, 201)), "sizes": list(range(1, 101))}), "more than the limit"),
        (lambda: ltvkit.cosmic(np.ones((1, 2, 40_000)), np.ones((1, 1, 0))), "would need about"),
        (lambda: ltvkit.CosmicStats.from_data(np.ones((1, 2, 40_000)), np.ones((1, 1, 1))), "data size"),
        (lambda: ltvkit.paper.simulate("ltv", "train", seed=-1), "seed: expected an integer"),
        (lambda: ltvkit.paper.simulate("ltv", "train", trajectories=-1), "trajectories: expected a non-negative integer"),
        (lambda: ltvkit.CosmicStats(0, 1), "n_states: expected an integer >= 1"),
        (lambda: ltvkit.CosmicStats(2, -1), "n_inputs: expected an integer >= 0"),
        (lambda: ltvkit.cosmic(data, dt=0.5), "dt: x is a Dataset sampled at dt = 1"),
        (lambda: ltvkit.Model(a, b).predict(np.zeros((0, 7)), np.zeros((0, 3, 9))), "7 states and 9 inputs"),
        (lambda: ltvkit.sid.to_sid_data(np.zeros(3), np.zeros((2, 2))), "x: expected ltvkit's"),
        (lambda: ltvkit.CosmicStats.from_data(x, u).fit("cosmic", lambda_="big"), "`lambda`: a number > 0"),
        (lambda: ltvkit._native.fit("cosmic", x, u, **{"lambda": 1.0, "lambda_": 2.0}), "given twice"),
    ]
    for call, message in cases:
        with pytest.raises(ltvkit.LtvkitError) as err:
            call()
        assert message in str(err.value), (message, str(err.value))
    assert ltvkit.cosmic(x, u, lambda_=np.longdouble(0.5)).model == ltvkit.cosmic(x, u, lambda_=0.5).model
    assert ltvkit.cosmic(data, dt=1.0).model == ltvkit.cosmic(data).model


def test_a_fit_beyond_the_memory_limit_is_refused_before_it_starts(monkeypatch):
    data = ltvkit.paper.simulate("ltv", "validation")
    monkeypatch.setenv("LTVKIT_MEMORY_LIMIT", "64K")
    with pytest.raises(ltvkit.LtvkitError, match="LTVKIT_MEMORY_LIMIT"):
        ltvkit.tv(data.x, data.u, lambda_=1e-3, dt=data.dt)
    with pytest.raises(ltvkit.LtvkitError, match="limit of 64.0 KiB"):
        ltvkit.tune("cosmic", data, data)
    monkeypatch.setenv("LTVKIT_MEMORY_LIMIT", "1G")
    assert ltvkit.cosmic(data.x, data.u, lambda_=1.0, dt=data.dt).model.horizon == 1000


def test_a_compressed_archive_that_expands_beyond_the_limit_is_refused_unread(tmp_path, cli):
    # 80 MB of zeros compress to well under 1 MB; the declared size is what counts.
    bomb = tmp_path / "bomb.npz"
    np.savez_compressed(bomb, x=np.zeros((1, 5_000_001, 2)), u=np.zeros((1, 5_000_000, 1)), dt=0.01)
    assert bomb.stat().st_size < 1_000_000
    from conftest import cli_binary
    done = subprocess.run([cli_binary(), "convert", str(bomb), "out.csv"],
                          capture_output=True, text=True, cwd=tmp_path,
                          env={"LTVKIT_MEMORY_LIMIT": "100M", "PATH": "/usr/bin:/bin"})
    assert done.returncode == 1
    assert "bomb.npz: reading array `x` (76.3 MiB uncompressed)" in done.stderr, done.stderr
    assert "limit of 100.0 MiB" in done.stderr
    assert not (tmp_path / "out.csv").exists()
