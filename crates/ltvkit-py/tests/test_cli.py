"""The package and the command line on the same files give bitwise the same results."""

import json

import numpy as np
import pytest

import ltvkit


@pytest.fixture(scope="module")
def files(tmp_path_factory, cli):
    """The ltv plant's train, validation and ensemble splits, written by `ltvkit simulate`."""
    tmp = tmp_path_factory.mktemp("cli")
    paths = {}
    for split, extra in [("train", ["--trajectories", 12]), ("validation", ["--trajectories", 6]),
                         ("ensemble", ["--trajectories", 30, "--free", 30])]:
        paths[split] = tmp / f"{split}.npz"
        cli("simulate", "--scenario", "ltv", "--split", split, "--seed", 7, *extra, "--out", paths[split])
    paths["dir"] = tmp
    return paths


def test_simulate_writes_what_the_package_generates(files):
    for split, kwargs in [("train", dict(trajectories=12)), ("ensemble", dict(trajectories=30, free=30))]:
        data = ltvkit.paper.simulate("ltv", split, seed=7, **kwargs)
        on_disk = ltvkit.load_dataset(files[split])
        assert np.array_equal(data.x, on_disk.x) and np.array_equal(data.u, on_disk.u)
        assert data.free == on_disk.free and data.dt == on_disk.dt
        with np.load(files[split]) as npz:
            assert np.array_equal(npz["x"], data.x)


@pytest.mark.parametrize(
    "method, flags, call",
    [
        ("cosmic", ["--lambda", "0.03"], lambda d: ltvkit.cosmic(d, lambda_=0.03)),
        ("cosmic", [], lambda d: ltvkit.cosmic(d)),
        ("tv", ["--lambda", "1e-5"], lambda d: ltvkit.tv(d, lambda_=1e-5)),
        ("lti", [], lambda d: ltvkit.lti(d)),
        ("tvera", ["--set", "p=10,q=10"], lambda d: ltvkit.tvera(d, future_steps=10, past_steps=10)),
        ("tvokid", [], lambda d: ltvkit.tvokid(d)),
    ],
)
def test_identify_gives_the_same_model(files, cli, method, flags, call):
    data_file = files["ensemble"] if method in ("tvera", "tvokid") else files["train"]
    out = files["dir"] / f"{method}{len(flags)}.npz"
    summary = json.loads(cli("identify", "--method", method, "--data", data_file, *flags, "--out", out, "--json"))
    fit = call(ltvkit.load_dataset(data_file))
    assert fit.model == ltvkit.load_model(out)
    assert fit.params == summary["hyperparameters"]
    assert fit.description == summary["description"]
    assert fit.diagnostics == summary["diagnostics"]


@pytest.mark.parametrize("method", ["cosmic", "tv", "tvokid"])
def test_tune_chooses_what_identify_tune_chooses(files, cli, method):
    train = "ensemble" if method == "tvokid" else "train"
    out = files["dir"] / f"tuned-{method}.npz"
    grid = {"cosmic": ["--grid", "-4:2:7"], "tv": ["--grid", "-7:-3:5"], "tvokid": []}[method]
    cli("identify", "--method", method, "--data", files[train], "--tune", files["validation"], *grid, "--out", out)
    py_grid = {"cosmic": {"lambda": {"start": -4, "stop": 2, "points": 7}},
               "tv": {"lambda": {"start": -7, "stop": -3, "points": 5}}, "tvokid": None}[method]
    tuned = ltvkit.tune(method, ltvkit.load_dataset(files[train]), ltvkit.load_dataset(files["validation"]), grid=py_grid)
    assert tuned.best.model == ltvkit.load_model(out)
    summary = json.loads(cli("identify", "--method", method, "--data", files[train], "--tune", files["validation"], *grid, "--out", out, "--json"))
    assert tuned.edge == summary["tuning"]["grid_edge"]
    losses = [point["loss"] for point in tuned.points]
    assert tuned.best_index == int(np.argmin(losses))


def test_predict_reports_the_same_losses(files, cli):
    model_file = files["dir"] / "cosmic-predict.npz"
    cli("identify", "--method", "cosmic", "--data", files["train"], "--out", model_file)
    report = json.loads(cli("predict", "--model", model_file, "--data", files["validation"], "--json"))
    loss = ltvkit.load_model(model_file).loss(ltvkit.load_dataset(files["validation"]))
    assert report["per_trajectory"] == loss.tolist()


def test_baseline_and_track_match(files, cli):
    out = files["dir"] / "linearization.npz"
    cli("baseline", "--scenario", "ltv", "--kind", "linearization", "--out", out)
    model = ltvkit.paper.baseline("ltv", "linearization")
    assert model == ltvkit.load_model(out)
    runs = files["dir"] / "track.npz"
    stats = json.loads(cli("track", "--model", out, "--scenario", "ltv", "--seed", 3, "--json", "--out", runs))
    result = ltvkit.paper.track(model, "ltv", seed=3)
    assert result["stats"]["rmse"] == stats["rmse"] and result["stats"]["mean"] == stats["mean"]
    with np.load(runs) as npz:
        assert np.array_equal(npz["x"], result["x"]) and np.array_equal(npz["reference"], result["reference"])


def test_the_quick_study_writes_the_same_tables(tmp_path, cli):
    cli("paper", "--quick", "--quiet", "--out", tmp_path / "cli")
    results = ltvkit.paper.run(out=tmp_path / "py", quick=True)
    written = sorted(p.name for p in (tmp_path / "cli").iterdir() if p.suffix == ".csv")
    assert written and written == sorted(p.name for p in (tmp_path / "py").iterdir() if p.suffix == ".csv")
    for name in written:
        assert (tmp_path / "cli" / name).read_bytes() == (tmp_path / "py" / name).read_bytes(), name
    scenarios = [s["scenario"] for s in results["scenarios"]]
    assert scenarios == ["ltv", "nl", "nld", "inst-reconfig", "reconfig"]
    first = results["scenarios"][0]["models"][0]
    assert first["model"] == "cosmic" and first["test_loss"]["mean"] > 0
    cli_explained = json.loads((tmp_path / "cli" / "explain.json").read_text())
    assert results["explanations"]["severity"] == cli_explained["severity"]
    assert {p["scenario"] for p in results["explanations"]["preset"]} == {"inst-reconfig", "reconfig"}


def test_the_study_over_seeds_matches_the_cli(tmp_path, cli):
    cli("paper", "--quick", "--quiet", "--seeds", 2, "--seed", 5, "--out", tmp_path / "cli")
    results = ltvkit.paper.run(out=tmp_path / "py", quick=True, seed=5, seeds=2)
    assert results["seeds"] == [5, 6]
    assert (tmp_path / "cli" / "seeds.csv").read_bytes() == (tmp_path / "py" / "seeds.csv").read_bytes()
    cell = results["over_seeds"][0]
    assert cell["model"] == "cosmic" and cell["test_loss"]["finite"] == 2
