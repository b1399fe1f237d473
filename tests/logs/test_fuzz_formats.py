"""Property-based damage tests: flip, cut and splice bytes of valid onboard, CSV and MCAP files. The reader
(and the whole import) must return data, with warnings, or raise a clean HeliidError: never crash or hang."""

from __future__ import annotations

import io
import os
import tempfile
import warnings

import pandas as pd
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from logs_synth import make_tables

from heliid.errors import HeliidError
from heliid.logs import Flight, build_flight, export_mcap, read_log, write_flight, write_onboard


def _valid_files() -> dict[str, bytes]:
    tables = make_tables(seed=5, duration_s=1.0, imu_hz=200.0)
    out = {}
    with tempfile.TemporaryDirectory() as d:
        out["onboard"] = write_onboard(tables, os.path.join(d, "a.hlog"), block_size=512).read_bytes()
        buf = io.StringIO()
        pd.concat([tables["imu"], tables["gps"].drop(columns="time")], axis=1).to_csv(buf, index=False)
        out["csv"] = buf.getvalue().encode()
        write_flight(Flight({k: tables[k] for k in ("imu", "gps")}), os.path.join(d, "f"))
        out["mcap"] = export_mcap(os.path.join(d, "f"), os.path.join(d, "f.mcap")).read_bytes()
    return out


VALID = _valid_files()


@st.composite
def damaged(draw, fmt: str) -> bytes:
    data = bytearray(VALID[fmt])
    n = len(data)
    kind = draw(st.sampled_from(["flip", "cut", "splice", "delete", "copy"]))
    if kind == "flip":
        for _ in range(draw(st.integers(1, 8))):
            data[draw(st.integers(0, n - 1))] ^= draw(st.integers(1, 255))
    elif kind == "cut":
        data = data[: draw(st.integers(0, n - 1))]
    elif kind == "splice":
        pos = draw(st.integers(0, n))
        data[pos:pos] = draw(st.binary(min_size=1, max_size=64))
    elif kind == "delete":
        a = draw(st.integers(0, n - 1))
        del data[a : a + draw(st.integers(1, 600))]
    else:  # a piece of the file copied over another place (a misdirected sector write)
        a, b, k = draw(st.integers(0, n - 1)), draw(st.integers(0, n - 1)), draw(st.integers(1, 1024))
        piece = data[a : a + k]
        data[b : b + len(piece)] = piece
    return bytes(data)


def _check(data: bytes, fmt: str | None, full: bool) -> None:
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "x.log")
        with open(path, "wb") as f:
            f.write(data)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                if full:
                    build_flight(path, format=fmt)
                else:
                    raw = read_log(path, format=fmt)
                    assert all("time" in df.columns for df in raw.streams.values())
            except HeliidError as exc:
                assert "\n" not in str(exc)


N = int(os.environ.get("HELIID_FUZZ_EXAMPLES", "60"))  # raise it for a long local run
FUZZ = settings(max_examples=N, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@FUZZ
@given(damaged("onboard"), st.booleans())
def test_onboard_damage(data, forced):
    _check(data, "onboard" if forced else None, full=False)


@FUZZ
@given(damaged("csv"), st.booleans())
def test_csv_damage(data, forced):
    _check(data, "csv" if forced else None, full=False)


@FUZZ
@given(damaged("mcap"), st.booleans())
def test_mcap_damage(data, forced):
    _check(data, "mcap" if forced else None, full=False)


@settings(max_examples=max(5, N // 2), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(["onboard", "csv", "mcap"]).flatmap(lambda f: st.tuples(st.just(f), damaged(f))))
def test_whole_import_survives_damage(case):
    _check(case[1], None, full=True)


@settings(max_examples=max(5, N // 2), deadline=None)
@given(st.binary(max_size=2048), st.sampled_from(["onboard", "csv", "mcap", None]))
def test_arbitrary_bytes(data, fmt):
    _check(data, fmt, full=False)
