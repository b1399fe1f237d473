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
