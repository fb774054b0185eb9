"""Whole-command timings of the `ltvkit` binary: the cases of the performance targets, each
run several times, reported as the fastest and the median wall time (and, for fits, the fit
time the command reports in its `--json` summary). Needs only the Python standard library and
a release build (`cargo build --release`).

    python crates/ltvkit-cli/bench/commands.py                  # every case, 7 runs each
    python crates/ltvkit-cli/bench/commands.py --runs 3 --only paper tv-200

Cases (the data are simulated by `ltvkit simulate` on the paper's LTV plant, seed 42):
- cosmic-1e5: `identify --method cosmic` on 10 trajectories x 1e5 steps (a 24 MB .npz);
- tv-200, tv-1000, tv-1e5: `identify --method tv` (default λ) on one trajectory of that length;
- tvokid: `identify --method tvokid --set o=10,p=10,q=10` on the 40 forced + 40 free runs
  (N = 1000) of the ensemble split;
- paper: the whole default study, `ltvkit paper`, with its CPU time over wall time.

Peers, each where it is installed (numpy too), on the same file, timed as their users pay it:
- cvxpy with Clarabel solves the TV cases up to N = 1000 at the same λ (problem construction
  included), with the relative difference of the objectives;
- the sid toolbox's Python package (`sid-toolbox`, `sid.ltv_disc`) fits COSMIC on the cosmic-1e5
  file at the same λ, with the largest difference of the A(k) to ltvkit's;
- systemID (PyPI `systemID`) runs TVOKID + TVERA on the ensemble with the same o, p, q and
  order. Its package `__init__` fails to import (25.0.5), so its algorithm modules are loaded
  under a stub package.
"""

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
BINARY = ROOT / "target" / "release" / "ltvkit"


def run(args, capture=True):
    """Runs the binary; returns (wall seconds, CPU seconds of the child, stdout)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run([str(BINARY), *args], capture_output=capture, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        sys.exit(f"ltvkit {' '.join(args)} failed:\n{done.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, done.stdout


def simulate(work, name, horizon, split, trajectories, free):
    """A dataset of the LTV plant with the given horizon (seconds, dt = 0.01)."""
    path = work / f"{name}.npz"
    if not path.exists():
        config = work / f"{name}.toml"
        config.write_text(f"[plant]\nhorizon = {horizon}\n")
        run(["simulate", "--scenario", "ltv", "--split", split, "--trajectories",
             str(trajectories), "--free", str(free), "--config", str(config), "--out", str(path)])
    return path


def cvxpy_tv(path, lam, runs):
    """The LTVModels problem of one trajectory with cvxpy + Clarabel: (fastest seconds,
    objective), or None without cvxpy."""
    try:
        import cvxpy as cp
        import numpy as np
    except ImportError:
        return None
    data = np.load(path)
    x, u = data["x"][0], data["u"][0]
    n, p = u.shape[0], x.shape[1]
    v = np.hstack([x[:-1], u])
    d = v.shape[1]
    times, value = [], None
    for _ in range(runs):
        start = time.perf_counter()
        c = cp.Variable((n, d * p))  # row k: C(k) (d x p) column by column
        fit = sum(cp.sum_squares(cp.sum(cp.multiply(v, c[:, j * d:(j + 1) * d]), axis=1)
                                 - x[1:, j]) for j in range(p))
        penalty = cp.sum(cp.norm(c[1:] - c[:-1], 2, axis=1))
        problem = cp.Problem(cp.Minimize(fit / (2 * n) + lam * penalty))
        problem.solve(solver=cp.CLARABEL)
        times.append(time.perf_counter() - start)
        value = problem.value
    return min(times), value


def sid_cosmic(path, lam, model, runs):
    """sid toolbox COSMIC on the dataset: (fastest seconds, max |A_sid - A_ltvkit|), or None."""
    try:
        import numpy as np
        import sid
    except ImportError:
        return None
    data = np.load(path)
    x = np.ascontiguousarray(np.transpose(data["x"], (1, 2, 0)))  # (N+1, p, L)
    u = np.ascontiguousarray(np.transpose(data["u"], (1, 2, 0)))  # (N, q, L)
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        result = sid.ltv_disc(x, u, lambda_=lam)
        times.append(time.perf_counter() - start)
    ours = np.transpose(np.load(model)["a"], (1, 2, 0))
    return min(times), float(np.abs(result.a - ours).max())


def systemid_tvokid(path, o, p, q, order, runs):
    """systemID TVOKID + TVERA on the ensemble: fastest seconds, or None."""
    try:
        import importlib.util
        import types
        import numpy as np
        spec = importlib.util.find_spec("systemID")
    except ImportError:
        return None
    if spec is None:
        return None
    if "systemID" not in sys.modules:
        stub = types.ModuleType("systemID")
        stub.__path__ = list(spec.submodule_search_locations)
        sys.modules["systemID"] = stub
    algorithms = "systemID.core.algorithms."
    tvokid = importlib.import_module(
        algorithms + "time_varying_observer_kalman_identification_algorithm_with_observer")
    tvera = importlib.import_module(algorithms + "time_varying_eigensystem_realization_algorithm")
    data = np.load(path)
    x, u, free = data["x"], data["u"], data["free"].astype(bool)
    steps = u.shape[1]
    forced_u = np.transpose(u[~free], (2, 1, 0))  # (q, N, runs)
    forced_y = np.transpose(x[~free][:, :steps], (2, 1, 0))
    free_y = np.transpose(x[free][:, :steps], (2, 1, 0))
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        markov = tvokid.time_varying_observer_kalman_identification_algorithm_with_observer(
            forced_u, forced_y, o)
        tvera.time_varying_eigensystem_realization_algorithm(
            markov["hki"], markov["D"], order, float(data["dt"]), free_response_data=free_y,
            p=p, q=q)
        times.append(time.perf_counter() - start)
    return min(times)


def cases(work):
    out = work / "model.npz"
    cosmic = simulate(work, "cosmic-1e5", 1000.0, "train", 10, 0)
    yield "cosmic-1e5", ["identify", "--method", "cosmic", "--data", str(cosmic), "--out", str(out)]
    for label, horizon in [("tv-200", 2.0), ("tv-1000", 10.0), ("tv-1e5", 1000.0)]:
        data = simulate(work, label, horizon, "train", 1, 0)
        yield label, ["identify", "--method", "tv", "--data", str(data), "--out", str(out)]
    ensemble = simulate(work, "ensemble", 10.0, "ensemble", 40, 40)
    yield "tvokid", ["identify", "--method", "tvokid", "--data", str(ensemble), "--set",
                     "o=10,p=10,q=10", "--out", str(out)]
    yield "paper", ["paper", "--out", str(work / "report")]


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--only", nargs="*", help="case names to run (default: all)")
    parser.add_argument("--dir", type=Path, help="working directory (default: a temporary one)")
    args = parser.parse_args()
    if not BINARY.exists():
        sys.exit(f"{BINARY} is missing: run `cargo build --release` first")
    with tempfile.TemporaryDirectory() as tmp:
        work = args.dir or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        print(f"{'case':<12} {'wall fastest':>13} {'wall median':>12} {'fit fastest':>12} "
              f"{'fit median':>11} {'CPU/wall':>9}  notes")
        for name, command in cases(work):
            if args.only and name not in args.only:
                continue
            fit_json = name != "paper"
            walls, fits, ratios, notes = [], [], [], ""
            for _ in range(args.runs):
                wall, cpu, stdout = run(command + (["--json"] if fit_json else []))
                walls.append(wall)
                ratios.append(cpu / wall)
                if fit_json:
                    summary = json.loads(stdout)
                    fits.append(summary["fit_seconds"])
                    diagnostics = summary.get("diagnostics", {})
                    if "iterations" in diagnostics:
                        notes = (f"{diagnostics['status']}, {diagnostics['iterations']} "
                                 f"iterations, objective {diagnostics['objective']:.12e}")
            ms = lambda values, pick: f"{pick(values) * 1e3:.1f} ms" if values else "-"
            print(f"{name:<12} {ms(walls, min):>13} {ms(walls, statistics.median):>12} "
                  f"{ms(fits, min):>12} {ms(fits, statistics.median):>11} "
                  f"{statistics.median(ratios):>9.2f}  {notes}", flush=True)
            peers = min(args.runs, 3)
            data = command[command.index("--data") + 1] if fit_json else None
            if name == "cosmic-1e5":
                peer = sid_cosmic(data, summary["hyperparameters"]["lambda"],
                                  command[command.index("--out") + 1], peers)
                if peer is not None:
                    seconds, gap = peer
                    print(f"{'  sid':<12} {seconds * 1e3:>10.1f} ms (fastest, sid.ltv_disc; "
                          f"{seconds / min(walls):.0f}x the whole command) "
                          f"max |A_sid - A_ltvkit| = {gap:.1e}", flush=True)
            if name == "tvokid":
                h = summary["hyperparameters"]
                seconds = systemid_tvokid(data, h["observer_order"], h["future_steps"],
                                          h["past_steps"], summary["diagnostics"]["order"], peers)
                if seconds is not None:
                    print(f"{'  systemID':<12} {seconds * 1e3:>10.1f} ms (fastest, TVOKID + "
                          f"TVERA; {seconds / min(walls):.0f}x the whole command)", flush=True)
            if name in ("tv-200", "tv-1000"):
                lam = summary["hyperparameters"]["lambda"]
                peer = cvxpy_tv(data, lam, peers)
                if peer is not None:
                    seconds, value = peer
                    ours = summary["diagnostics"]["objective"]
                    print(f"{'  cvxpy':<12} {seconds * 1e3:>10.1f} ms (fastest, Clarabel; "
                          f"{seconds / min(walls):.0f}x the whole command) objective "
                          f"{value:.12e}, (ltvkit - cvxpy) / cvxpy = "
                          f"{(ours - value) / value:+.1e}", flush=True)


if __name__ == "__main__":
    main()
