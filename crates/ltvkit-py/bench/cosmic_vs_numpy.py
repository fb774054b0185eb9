"""`ltvkit.cosmic` on numpy arrays against the same normal equations solved in numpy with a
per-step loop over the blocks (the way the sid toolbox's Python port solves them), in one
process, conversion included; then two Python threads fitting at once against one.

    python bench/cosmic_vs_numpy.py            # N = 1e5, L = 10, p = 2, q = 1
    python bench/cosmic_vs_numpy.py --steps 20000

If the sid toolbox's Python package (`import sid`) is installed, its `ltv_disc` is timed too,
on the same data and λ.
"""

import argparse
import os
import statistics
import subprocess
import sys
import threading
import time

import numpy as np

import ltvkit


def ltv_data(rng, n, count, p, q):
    """`count` runs of a smoothly varying stable system: (L, N+1, p), (L, N, q)."""
    t = np.arange(n)[:, None, None]
    base = rng.standard_normal((p, p))
    base *= 0.95 / np.abs(np.linalg.eigvals(base)).max()
    a = base + 0.02 * np.sin(2 * np.pi * t / n) * rng.standard_normal((p, p))
    b = rng.standard_normal((p, q)) * np.ones((n, 1, 1))
    u = rng.standard_normal((count, n, q))
    x = np.zeros((count, n + 1, p))
    x[:, 0] = rng.standard_normal((count, p))
    for k in range(n):
        x[:, k + 1] = x[:, k] @ a[k].T + u[:, k] @ b[k].T
    return x + 1e-3 * rng.standard_normal(x.shape), u


def numpy_cosmic(x, u, lam, check_conditioning=True):
    """The COSMIC normal equations (S_k/N + (λ_k + λ_{k+1}) I) C_k - λ_k C_{k-1} - λ_{k+1} C_{k+1}
    = Θ_k/N by a per-step loop, the steps sid's Python port takes: the blocks, a forward
    Schur-complement pass (with its per-step condition estimate), a backward pass."""
    count, n, q = u.shape
    p = x.shape[2]
    d = p + q
    eye = np.eye(d)
    s = np.zeros((n, d, d))
    theta = np.zeros((n, d, p))
    for k in range(n):
        v = np.hstack([x[:, k], u[:, k]])
        s[k] = v.T @ v / n
        theta[k] = v.T @ x[:, k + 1] / n
    s[0] += lam * eye
    s[n - 1] += lam * eye
    for k in range(1, n - 1):
        s[k] += 2 * lam * eye
    schur = np.zeros((n, d, d))
    y = np.zeros((n, d, p))
    schur[0] = s[0]
    y[0] = np.linalg.solve(schur[0], theta[0])
    for k in range(1, n):
        if check_conditioning and 1.0 / np.linalg.cond(schur[k - 1]) < np.finfo(float).eps:
            print(f"step {k - 1}: near-singular Schur complement", file=sys.stderr)
        schur[k] = s[k] - lam**2 * np.linalg.solve(schur[k - 1], eye)
        y[k] = np.linalg.solve(schur[k], theta[k] + lam * y[k - 1])
    c = np.zeros((n, d, p))
    c[n - 1] = y[n - 1]
    for k in range(n - 2, -1, -1):
        c[k] = y[k] + lam * np.linalg.solve(schur[k], c[k + 1])
    return np.transpose(c[:, :p], (0, 2, 1)), np.transpose(c[:, p:], (0, 2, 1))


def timed(call, repeats):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        result = call()
        times.append(time.perf_counter() - t)
    return result, min(times), statistics.median(times)


def threads_child(steps, count):
    """Run with RAYON_NUM_THREADS=1: one fit, then two fits in two Python threads at once."""
    x, u = ltv_data(np.random.default_rng(1), steps, count, 2, 1)
    ltvkit.cosmic(x, u, lambda_=0.1)
    _, one, _ = timed(lambda: ltvkit.cosmic(x, u, lambda_=0.1), 7)

    def two():
        workers = [threading.Thread(target=ltvkit.cosmic, args=(x, u), kwargs={"lambda_": 0.1}) for _ in range(2)]
        for w in workers:
            w.start()
        for w in workers:
            w.join()

    _, both, _ = timed(two, 7)
    print(f"{one} {both}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--trajectories", type=int, default=10)
    parser.add_argument("--lambda", dest="lam", type=float, default=0.1)
    parser.add_argument("--threads-child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.threads_child:
        return threads_child(args.steps, args.trajectories)
    n, count, lam = args.steps, args.trajectories, args.lam
    x, u = ltv_data(np.random.default_rng(0), n, count, 2, 1)
    print(f"COSMIC, N = {n}, L = {count}, p = 2, q = 1, lambda = {lam}; {os.cpu_count()} cores")

    fit, fastest, median = timed(lambda: ltvkit.cosmic(x, u, lambda_=lam), 30)
    print(f"  ltvkit.cosmic (numpy in, model out)  fastest {fastest * 1e3:8.2f} ms   median {median * 1e3:8.2f} ms")
    for label, check in [("numpy, per-step loop as sid's port", True), ("  the same without condition checks", False)]:
        (a, b), np_fastest, _ = timed(lambda: numpy_cosmic(x, u, lam, check), 2)
        err = max(np.abs(fit.model.a - a).max() / np.abs(a).max(), np.abs(fit.model.b - b).max() / np.abs(b).max())
        print(f"  {label:36s} fastest {np_fastest * 1e3:8.0f} ms"
              f"   ({np_fastest / fastest:.0f}x; models agree to {err:.1e} relative)")
    try:
        import sid
    except ImportError:
        sid = None
    if sid is not None:
        sx, su = ltvkit.sid.to_sid_data(x, u)
        result, sid_fastest, _ = timed(lambda: sid.ltv_disc(sx, su, lambda_=lam), 1)
        sid_a = np.moveaxis(result.a, 2, 0)
        err = np.abs(fit.model.a - sid_a).max() / np.abs(sid_a).max()
        print(f"  {'sid.ltv_disc (sid Python port)':36s} once    {sid_fastest * 1e3:8.0f} ms"
              f"   ({sid_fastest / fastest:.0f}x; models agree to {err:.1e} relative)")

    env = dict(os.environ, RAYON_NUM_THREADS="1")
    done = subprocess.run([sys.executable, __file__, "--threads-child", "--steps", str(n), "--trajectories", str(count)],
                          env=env, capture_output=True, text=True, check=True)
    one, both = map(float, done.stdout.split())
    print(f"  RAYON_NUM_THREADS=1: one fit {one * 1e3:.2f} ms, two Python threads at once {both * 1e3:.2f} ms"
          f" ({both / one:.2f}x)")


if __name__ == "__main__":
    main()
