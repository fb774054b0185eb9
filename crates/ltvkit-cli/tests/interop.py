#!/usr/bin/env python3
"""NumPy interop for ltvkit files (run by tests/interop.rs).

    interop.py check-ltvkit DIR   read the files ltvkit wrote in DIR, check shapes, dtypes, values
    interop.py write-numpy DIR    write datasets and a model with numpy for ltvkit to read

The reference values come from the same closed forms as tests/common/mod.rs (x_value, u_value)
and tests/interop.rs (model entries); all are exactly representable, so checks are exact.
"""
import sys

import numpy as np

L, N, P, Q = 3, 5, 2, 1
DT = 0.05
FREE = [0, 0, 1]


def x_value(l, k, i):
    return (l * 100 + k * 10 + i) * 0.5 + 0.25


def u_value(l, k, j):
    return -float(l * 100 + k * 10 + j) * 0.125


def reference_x():
    return np.array([[[x_value(l, k, i) for i in range(P)] for k in range(N + 1)] for l in range(L)])


def reference_u():
    return np.array([[[u_value(l, k, j) for j in range(Q)] for k in range(N)] for l in range(L)])


def model_a(k, i, j):
    return k + i * 0.5 + j * 0.25


def model_b(k, i, j):
    return -(k + i * 0.5 + j * 0.25) - 100.0


def reference_a():
    return np.array([[[model_a(k, i, j) for j in range(P)] for i in range(P)] for k in range(N)])


def reference_b():
    return np.array([[[model_b(k, i, j) for j in range(Q)] for i in range(P)] for k in range(N)])


def expect(cond, message):
    if not cond:
        raise SystemExit(f"interop check failed: {message}")


def check_array(arr, name, shape, dtype, values=None):
    expect(arr.shape == shape, f"{name} shape {arr.shape}, expected {shape}")
    expect(arr.dtype == np.dtype(dtype), f"{name} dtype {arr.dtype}, expected {dtype}")
    if values is not None:
        expect(np.array_equal(arr, values), f"{name} values differ: {arr} vs {values}")


def read_csv(path):
    """The long-format CSV as (header, rows of floats with NaN for empty cells)."""
    with open(path) as f:
        header = f.readline().strip().split(",")
    rows = np.genfromtxt(path, delimiter=",", skip_header=1, dtype=np.float64, filling_values=np.nan)
    return header, np.atleast_2d(rows)


def csv_matches_npz(csv_path, data):
    header, rows = read_csv(csv_path)
    x, u = data["x"], data["u"]
    l_count, n1, p = x.shape
    q = u.shape[2]
    expected = ["trajectory", "k", "t"] + [f"x{i + 1}" for i in range(p)] + [f"u{j + 1}" for j in range(q)]
    if "free" in data.files:
        expected.append("free")
    expect(header == expected, f"{csv_path} header {header}, expected {expected}")
    expect(rows.shape[0] == l_count * n1, f"{csv_path} has {rows.shape[0]} rows, expected {l_count * n1}")
    for l in range(l_count):
        block = rows[l * n1:(l + 1) * n1]
        expect(np.array_equal(block[:, 0], np.full(n1, l)), f"{csv_path} trajectory column of {l}")
        expect(np.array_equal(block[:, 1], np.arange(n1)), f"{csv_path} k column of {l}")
        expect(np.array_equal(block[:, 2], np.arange(n1) * float(data["dt"])), f"{csv_path} t column of {l}")
        expect(np.array_equal(block[:, 3:3 + p], x[l]), f"{csv_path} x of trajectory {l} differs from the npz")
        expect(np.array_equal(block[:-1, 3 + p:3 + p + q], u[l]), f"{csv_path} u of trajectory {l} differs")
        expect(np.all(np.isnan(block[-1, 3 + p:3 + p + q])), f"{csv_path} last row u of {l} not empty")
        if "free" in data.files:
            expect(np.all(block[:, -1] == data["free"][l]), f"{csv_path} free column of {l}")


def check_ltvkit(d):
    data = np.load(f"{d}/data.npz")
    expect(sorted(data.files) == ["dt", "free", "u", "x"], f"data.npz arrays {data.files}")
    check_array(data["x"], "x", (L, N + 1, P), "float64", reference_x())
    check_array(data["u"], "u", (L, N, Q), "float64", reference_u())
    check_array(data["dt"], "dt", (), "float64", np.float64(DT))
    check_array(data["free"], "free", (L,), "uint8", np.array(FREE, dtype=np.uint8))
    csv_matches_npz(f"{d}/data.csv", data)

    model = np.load(f"{d}/model.npz")
    expect(sorted(model.files) == ["a", "b", "dt"], f"model.npz arrays {model.files}")
    check_array(model["a"], "a", (N, P, P), "float64", reference_a())
    check_array(model["b"], "b", (N, P, Q), "float64", reference_b())
    check_array(model["dt"], "dt", (), "float64", np.float64(DT))

    # A simulated ensemble written by the binary, and its CSV conversion.
    sim = np.load(f"{d}/sim.npz")
    check_array(sim["x"], "sim x", (5, 1001, 2), "float64")
    check_array(sim["u"], "sim u", (5, 1000, 1), "float64")
    check_array(sim["dt"], "sim dt", (), "float64", np.float64(0.01))
    check_array(sim["free"], "sim free", (5,), "uint8", np.array([0, 0, 0, 1, 1], dtype=np.uint8))
    expect(np.all(sim["u"][3:] == 0.0), "free runs must have u = 0")
    expect(np.all(np.isfinite(sim["x"])), "simulated states finite")
    csv_matches_npz(f"{d}/sim.csv", sim)

    # A baseline model written by the binary: the linearization of the ltv plant is stable.
    lin = np.load(f"{d}/lin.npz")
    check_array(lin["a"], "lin a", (1000, 2, 2), "float64")
    check_array(lin["b"], "lin b", (1000, 2, 1), "float64")
    radius = np.max(np.abs(np.linalg.eigvals(lin["a"])))
    expect(radius < 1.0, f"linearization spectral radius {radius}")
    print("numpy read ltvkit files: ok")


def write_numpy(d):
    x, u = reference_x(), reference_u()
    free = np.array(FREE, dtype=np.uint8)
    np.savez(f"{d}/np_data.npz", x=x, u=u, dt=np.float64(DT), free=free)
    # Compressed, Fortran-ordered, big-endian, bool flags, Python-float dt: all must read the same.
    np.savez_compressed(
        f"{d}/np_variant.npz",
        x=np.asfortranarray(x).astype(">f8"),
        u=np.asfortranarray(u),
        dt=DT,
        free=free.astype(bool),
    )
    np.savez(f"{d}/np_model.npz", a=reference_a(), b=reference_b(), dt=np.float64(DT))
    print("numpy wrote files: ok")


if __name__ == "__main__":
    if len(sys.argv) != 3 or sys.argv[1] not in ("check-ltvkit", "write-numpy"):
        raise SystemExit(__doc__)
    {"check-ltvkit": check_ltvkit, "write-numpy": write_numpy}[sys.argv[1]](sys.argv[2])
