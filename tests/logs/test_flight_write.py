"""write_flight's Parquet options (no dictionary, no statistics) keep every table bit-exact on read."""

import numpy as np
import pandas as pd

from heliid.logs.flight import Flight, read_flight, write_flight


def test_mixed_dtypes_round_trip_exactly(tmp_path):
    rng = np.random.default_rng(3)
    n = 257
    df = pd.DataFrame({
        "time": np.cumsum(rng.uniform(0.001, 0.01, n)),
        "q[0]": rng.standard_normal(n).astype(np.float32),
        "nan_col": np.where(rng.random(n) < 0.1, np.nan, rng.standard_normal(n)),
        "count": rng.integers(0, 255, n).astype(np.uint8),
        "big": rng.integers(-2**62, 2**62, n),
        "flag": rng.random(n) < 0.5,
        "mode": rng.choice(["MANUAL", "STABILIZE", "AUTO"], n),
    })
    df["mode_cat"] = pd.Categorical(df["mode"])
    empty = df.drop(columns="mode_cat").iloc[:0]  # (an empty categorical loses its categories in any Parquet)
    write_flight(Flight({"imu": df, "empty": empty}), tmp_path / "f")
    back = read_flight(tmp_path / "f")
    pd.testing.assert_frame_equal(back.tables["imu"], df, check_exact=True)
    pd.testing.assert_frame_equal(back.tables["empty"], empty, check_exact=True)


def test_plain_numeric_table_written_by_pyarrow_reads_back_as_pandas_writes_it(tmp_path):
    """The direct pyarrow path (no pandas metadata) reads back identical to DataFrame.to_parquet's file."""
    import pyarrow.parquet as pq

    from heliid.logs.flight import write_table

    rng = np.random.default_rng(5)
    n = 1001
    df = pd.DataFrame({
        "time": np.cumsum(rng.uniform(0.001, 0.01, n)),
        "p": rng.standard_normal(n),
        "q[0]": rng.standard_normal(n).astype(np.float32),
        "nan_col": np.where(rng.random(n) < 0.1, np.nan, rng.standard_normal(n)),
        "u8": rng.integers(0, 255, n).astype(np.uint8),
        "u64": rng.integers(0, 2**63, n).astype(np.uint64) * np.uint64(2),
        "i64": rng.integers(-2**62, 2**62, n),
        "flag": rng.random(n) < 0.5,
    })
    strided = pd.DataFrame({"time": df["time"].to_numpy()[::2], "x": np.arange(2 * n, dtype=np.int16)[::4][:501]})
    for name, table in (("plain", df), ("strided", strided), ("empty", df.iloc[:0])):
        ours, ref = tmp_path / f"{name}.parquet", tmp_path / f"{name}_pandas.parquet"
        write_table(table, ours)
        table.to_parquet(ref, index=False)
        assert b"pandas" not in (pq.read_schema(ours).metadata or {})  # the direct path was taken
        ta, tb = pq.read_table(ours), pq.read_table(ref)
        assert [c.null_count for c in ta.columns] == [c.null_count for c in tb.columns]  # NaN stored as null
        a, b = pd.read_parquet(ours), pd.read_parquet(ref)
        pd.testing.assert_frame_equal(a, b, check_exact=True, check_column_type=True)
        pd.testing.assert_frame_equal(a, table.reset_index(drop=True), check_exact=True)
    # the in-memory encoding of small tables writes the same bytes as pyarrow's file writer (uncompressed, no
    # Arrow schema)
    floats = df[["time", "p", "nan_col"]]
    write_table(floats, tmp_path / "floats.parquet")
    with open(tmp_path / "floats_direct.parquet", "wb") as f:
        import pyarrow as pa

        pq.write_table(pa.Table.from_arrays([pa.array(floats[c].to_numpy(), from_pandas=True) for c in floats],
                                            names=list(floats.columns)), f, use_dictionary=False,
                       write_statistics=False, compression="none", store_schema=False)
    assert (tmp_path / "floats.parquet").read_bytes() == (tmp_path / "floats_direct.parquet").read_bytes()
    meta = pq.read_metadata(tmp_path / "floats.parquet")
    assert {meta.row_group(0).column(i).compression for i in range(3)} == {"UNCOMPRESSED"}
    odd = df.set_axis(pd.Index(df.columns, name="channels"), axis=1)
    write_table(odd, tmp_path / "odd.parquet")  # a named column index: pandas' own path, metadata kept
    assert b"pandas" in pq.read_schema(tmp_path / "odd.parquet").metadata
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "odd.parquet"), df, check_exact=True)


def test_large_plain_table_snappy_and_every_dtype_reads_back(tmp_path):
    """Above 2^20 values the direct path writes snappy (still no Arrow schema); every plain dtype reads back
    as it was, as from pandas' own file."""
    import pyarrow.parquet as pq

    from heliid.logs.flight import _SMALL_TABLE, write_table

    rng = np.random.default_rng(8)
    kinds = ["<f8", "<f4", "<i1", "<i2", "<i4", "<i8", "<u1", "<u2", "<u4", "<u8", "?"]
    n = _SMALL_TABLE // len(kinds) + 7
    cols = {"time": np.arange(n) * 0.0025}
    for k in kinds:
        dt = np.dtype(k)
        if dt.kind == "f":
            v = rng.standard_normal(n).astype(dt)
            v[::97] = np.nan
        elif dt.kind == "b":
            v = rng.random(n) < 0.3
        else:
            info = np.iinfo(dt)
            v = rng.integers(info.min, info.max, n, dtype=dt, endpoint=True)
        cols[f"c{k}"] = v
    df = pd.DataFrame(cols)
    assert len(df) * df.shape[1] > _SMALL_TABLE
    write_table(df, tmp_path / "big.parquet")
    df.to_parquet(tmp_path / "big_pandas.parquet", index=False)
    meta = pq.read_metadata(tmp_path / "big.parquet")
    assert meta.row_group(0).column(0).compression == "SNAPPY"
    assert b"ARROW:schema" not in (meta.metadata or {})
    back = pd.read_parquet(tmp_path / "big.parquet")
    pd.testing.assert_frame_equal(back, df, check_exact=True)
    pd.testing.assert_frame_equal(back, pd.read_parquet(tmp_path / "big_pandas.parquet"), check_exact=True)


def test_dtypes_helper_equals_pandas_dtypes():
    from heliid.logs.flight import _dtypes

    n = 5
    frames = [
        pd.DataFrame({"a": np.arange(n, dtype=np.int16), "b": np.ones(n), "c": np.ones(n, np.float32),
                      "d": np.arange(n) > 2, "e": list("abcde")}),
        pd.DataFrame(np.zeros((n, 3)), columns=["x", "y", "z"]),
        pd.DataFrame({"cat": pd.Categorical(list("aabba")), "i": pd.array([1, None, 3, 4, 5], dtype="Int64"),
                      "t": pd.date_range("2020", periods=n, tz="UTC"), "u": np.arange(n, dtype=np.uint64)}),
        pd.DataFrame({"t": np.arange(n) * 0.1}).assign(v=np.arange(n, dtype=np.int8), w=np.ones(n)),
        pd.DataFrame(),
    ]
    for df in frames:
        assert _dtypes(df) == df.dtypes.tolist()
