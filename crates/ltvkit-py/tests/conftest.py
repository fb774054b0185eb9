"""Shared fixtures: random LTV systems and their trajectories, and the command line."""

import os
import pathlib
import shutil
import subprocess
import zlib

import numpy as np
import pytest

REPO = pathlib.Path(__file__).resolve().parents[3]


def random_system(rng, n, p, q):
    """A smoothly varying, stable LTV system: (N, p, p) and (N, p, q) arrays."""
    base = rng.standard_normal((p, p))
    base *= 0.9 / max(1.0, np.abs(np.linalg.eigvals(base)).max())
    drift = 0.05 * rng.standard_normal((p, p))
    t = np.arange(n)[:, None, None]
    a = base + drift * np.sin(2 * np.pi * t / max(n, 2))
    b = rng.standard_normal((p, q)) + 0.1 * np.cos(2 * np.pi * t / max(n, 2)) * rng.standard_normal((p, q))
    return a, b


def rollout(a, b, x0, u):
    """x(k+1) = A(k) x(k) + B(k) u(k) by a plain loop: (n+1, p)."""
    x = np.zeros((u.shape[0] + 1, a.shape[1]))
    x[0] = x0
    for k in range(u.shape[0]):
        x[k + 1] = a[k] @ x[k] + b[k] @ u[k]
    return x


def trajectories(rng, a, b, count, noise=0.0):
    """`count` runs of the system from random states under random inputs (plus output noise)."""
    n, p, q = b.shape
    u = rng.standard_normal((count, n, q))
    x = np.stack([rollout(a, b, rng.standard_normal(p), u[l]) for l in range(count)])
    return x + noise * rng.standard_normal(x.shape), u


@pytest.fixture
def rng(request):
    return np.random.default_rng(zlib.crc32(request.node.name.encode()))


def cli_binary():
    """The `ltvkit` binary: $LTVKIT_BIN, else the workspace's release build."""
    path = os.environ.get("LTVKIT_BIN") or str(REPO / "target" / "release" / "ltvkit")
    return path if shutil.which(path) else None


@pytest.fixture(scope="session")
def cli():
    binary = cli_binary()
    if binary is None:
        message = "the ltvkit binary is missing: `cargo build --release -p ltvkit-cli` or set LTVKIT_BIN"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)

    def run(*args):
        done = subprocess.run([binary, *map(str, args)], capture_output=True, text=True)
        assert done.returncode == 0, f"ltvkit {' '.join(map(str, args))}: {done.stderr}"
        return done.stdout

    return run
