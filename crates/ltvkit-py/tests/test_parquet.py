"""Parquet datasets: ltvkit's files read by pyarrow with the same values, pandas' files (with
and without `free`, any row-group size) read by ltvkit bit for bit, and malformed files named."""

import os

import numpy as np
import pytest

import ltvkit

try:
    import pandas as pd
    import pyarrow as pa
    import pyarrow.parquet as pq
except ImportError:  # pragma: no cover - CI installs them
    if os.environ.get("CI"):
        raise
    pytest.skip("pandas and pyarrow are not installed", allow_module_level=True)


@pytest.fixture
def data(rng):
    """Five runs of different lengths, two of them free responses."""
    xs = [rng.standard_normal((n + 1, 2)) for n in (30, 22, 30, 17, 9)]
    us = [rng.standard_normal((n, 1)) for n in (30, 22, 30, 17, 9)]
    for i in (1, 3):
        us[i][:] = 0.0
    return ltvkit.Dataset(xs, us, dt=0.05, free=[False, True, False, True, False])


def long_frame(d, free=True):
    rows = []
    for l, (x, u, f) in enumerate(zip(d.x, d.u, d.free)):
        for k in range(len(x)):
            row = {"trajectory": l, "k": k, "t": k * d.dt, "x1": x[k, 0], "x2": x[k, 1],
                   "u1": u[k, 0] if k < len(u) else np.nan}
            if free:
                row["free"] = f
            rows.append(row)
    return pd.DataFrame(rows)


def same(a, b):
    assert len(a.x) == len(b.x) and a.free == b.free and a.dt == b.dt
    for xa, xb, ua, ub in zip(a.x, b.x, a.u, b.u):
        assert np.array_equal(xa, xb) and np.array_equal(ua, ub)


def test_ltvkit_parquet_is_read_by_pyarrow_with_the_same_values(data, tmp_path):
    data.save(tmp_path / "d.parquet")
    table = pq.read_table(tmp_path / "d.parquet")
    assert table.schema.field("x1").type == pa.float64() and table.schema.field("k").type == pa.int64()
    frame = table.to_pandas()
    for l, (x, u) in enumerate(zip(data.x, data.u)):
        run = frame[frame.trajectory == l]
        assert np.array_equal(run[["x1", "x2"]].to_numpy(), x)
        assert np.array_equal(run["u1"].to_numpy()[:-1], u[:, 0]) and np.isnan(run["u1"].to_numpy()[-1])
        assert np.array_equal(run["k"].to_numpy(), np.arange(len(x)))
    same(ltvkit.load_dataset(tmp_path / "d.parquet"), data)


@pytest.mark.parametrize("row_group_size", [1, 7, 1000])
@pytest.mark.parametrize("free", [True, False])
def test_pandas_parquet_is_read_bit_for_bit(data, tmp_path, row_group_size, free):
    long_frame(data, free=free).to_parquet(tmp_path / "p.parquet", row_group_size=row_group_size)
    got = ltvkit.load_dataset(tmp_path / "p.parquet")
    if free:
        same(got, data)
    else:
        assert got.free == [False] * 5
        for xa, xb in zip(got.x, data.x):
            assert np.array_equal(xa, xb)


def test_the_command_line_converts_every_way_bit_exactly(data, tmp_path, cli):
    data.save(tmp_path / "a.csv")
    cli("convert", tmp_path / "a.csv", tmp_path / "b.parquet")
    cli("convert", tmp_path / "b.parquet", tmp_path / "c.csv")
    same(ltvkit.load_dataset(tmp_path / "c.csv"), data)
    uniform = ltvkit.Dataset(np.stack(data.x[:1] * 3), np.stack(data.u[:1] * 3), dt=0.05)
    uniform.save(tmp_path / "u.npz")
    cli("convert", tmp_path / "u.npz", tmp_path / "u.parquet")
    cli("convert", tmp_path / "u.parquet", tmp_path / "v.npz")
    with np.load(tmp_path / "u.npz") as a, np.load(tmp_path / "v.npz") as b:
        assert all(np.array_equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize(
    "spoil, message",
    [
        (lambda f: f.drop(columns=["x1"]), "missing column `x1`"),
        (lambda f: f.drop(columns=["k"]), "missing column `k`"),
        (lambda f: f.assign(x1=f.x1.astype(str)), "column `x1` has type"),
        (lambda f: f.assign(k=f.k.astype(float)), "column `k` has type"),
        (lambda f: f.drop(index=5), "row 5: trajectory 0 jumps from k = 4 to k = 6"),
        (lambda f: f.assign(x2=f.x2.where(f.index != 12)), "row 12: column `x2` is null"),
        (lambda f: f.assign(x1=f.x1.where(f.index != 3, np.inf)), "row 3 (trajectory 0, k = 3): column `x1`"),
        (lambda f: f.assign(free=f.free.where(f.index != 10, True)), "row 10: column `free` changes"),
    ],
)
def test_malformed_parquet_is_named(data, tmp_path, spoil, message):
    spoil(long_frame(data)).reset_index(drop=True).to_parquet(tmp_path / "bad.parquet")
    with pytest.raises(ltvkit.LtvkitError, match=message.replace("(", r"\(").replace(")", r"\)")):
        ltvkit.load_dataset(tmp_path / "bad.parquet")


def test_a_truncated_file_is_named(data, tmp_path):
    data.save(tmp_path / "d.parquet")
    whole = (tmp_path / "d.parquet").read_bytes()
    (tmp_path / "cut.parquet").write_bytes(whole[: len(whole) // 2])
    with pytest.raises(ltvkit.LtvkitError, match="cut.parquet: not a readable Parquet file"):
        ltvkit.load_dataset(tmp_path / "cut.parquet")
