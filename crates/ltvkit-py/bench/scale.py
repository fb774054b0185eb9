"""COSMIC on data that is large for one machine: 1,000 trajectories x 1e5 steps (p = 2, q = 1,
about 2.4 GB of float64) in 100 shard files, fitted three ways and timed:

- streamed by the command line (`ltvkit identify --data DIR`: one file at a time), with its peak
  resident memory (`/usr/bin/time -v`);
- on a Dask LocalCluster of 2 process workers (`ltvkit.dask.cosmic`);
- in memory (every shard loaded with numpy, one `ltvkit.cosmic` on the arrays), where it fits.

    python bench/scale.py --dir /tmp/ltvkit-scale        # the full size (writes 2.4 GB)
    python bench/scale.py --dir /tmp/s --trajectories 40 --steps 20000 --shards 8
"""

import argparse
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import ltvkit


def write_shards(directory, count, steps, shards, seed=0):
    """`count` runs of a slowly varying stable system, split into `shards` .npz files."""
    rng = np.random.default_rng(seed)
    base = np.array([[0.98, 0.1], [-0.1, 0.95]])
    per = count // shards
    directory.mkdir(parents=True, exist_ok=True)
    for s in range(shards):
        u = rng.standard_normal((per, steps, 1))
        x = np.zeros((per, steps + 1, 2))
        x[:, 0] = rng.standard_normal((per, 2))
        for k in range(steps):
            a = base + 0.02 * np.sin(2 * np.pi * k / steps) * np.array([[0.0, 1.0], [-1.0, 0.0]])
            x[:, k + 1] = x[:, k] @ a.T + u[:, k] * np.array([0.0, 0.1])
        x += 1e-3 * rng.standard_normal(x.shape)
        np.savez(directory / f"shard{s:03d}.npz", x=x, u=u, dt=np.float64(0.01))
    return sorted(directory.glob("shard*.npz"))


def binary():
    path = os.environ.get("LTVKIT_BIN") or str(Path(__file__).resolve().parents[3] / "target" / "release" / "ltvkit")
    if not shutil.which(path):
        sys.exit(f"the ltvkit binary is missing: build it (cargo build --release -p ltvkit-cli) or set LTVKIT_BIN")
    return path


def streamed(directory, lam, out):
    started = time.perf_counter()
    done = subprocess.run(["/usr/bin/time", "-v", binary(), "identify", "--method", "cosmic", "--data", str(directory),
                           "--lambda", str(lam), "--out", str(out)], capture_output=True, text=True, check=True)
    seconds = time.perf_counter() - started
    peak = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", done.stderr).group(1)) / 1024
    return seconds, peak


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dir", type=Path, required=True)
    parser.add_argument("--trajectories", type=int, default=1000)
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--shards", type=int, default=100)
    parser.add_argument("--lambda", dest="lam", type=float, default=0.1)
    parser.add_argument("--no-memory", action="store_true", help="skip the in-memory fit")
    args = parser.parse_args()
    shard_dir = args.dir / "shards"
    paths = sorted(shard_dir.glob("shard*.npz")) or write_shards(shard_dir, args.trajectories, args.steps, args.shards)
    size = sum(p.stat().st_size for p in paths) / 1e9
    samples = args.trajectories * args.steps
    print(f"{len(paths)} shards, {size:.2f} GB, {samples:.2e} samples; {os.cpu_count()} cores")

    seconds, peak = streamed(shard_dir, args.lam, args.dir / "streamed.npz")
    print(f"  streamed (ltvkit identify --data DIR)   {seconds:7.2f} s   peak RSS {peak:7.0f} MB")
    reference = ltvkit.load_model(args.dir / "streamed.npz")

    from distributed import Client, LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        started = time.perf_counter()
        fit = ltvkit.dask.cosmic([str(p) for p in paths], lambda_=args.lam, client=client)
        seconds = time.perf_counter() - started
    err = np.abs(fit.model.a - reference.a).max() / np.abs(reference.a).max()
    print(f"  Dask LocalCluster, 2 process workers    {seconds:7.2f} s   (model within {err:.1e} of the streamed one)")

    if not args.no_memory:
        started = time.perf_counter()
        arrays = [np.load(p) for p in paths]
        x = np.concatenate([a["x"] for a in arrays])
        u = np.concatenate([a["u"] for a in arrays])
        loaded = time.perf_counter() - started
        fit = ltvkit.cosmic(x, u, lambda_=args.lam, dt=float(arrays[0]["dt"]))
        seconds = time.perf_counter() - started
        err = np.abs(fit.model.a - reference.a).max() / np.abs(reference.a).max()
        print(f"  in memory (load all, one fit)           {seconds:7.2f} s   (loading {loaded:.2f} s; model within {err:.1e})")


if __name__ == "__main__":
    import ltvkit.dask  # noqa: F401  (needs dask and distributed)
    main()
