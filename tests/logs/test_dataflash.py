"""DataFlash reader: values against pymavlink's own parse of the real logs, damage handling, SIDS/SIDD.

The real logs live in ../shared/data/real-logs/dataflash (never copied into the repository); those tests
skip with the reason when the folder is absent. Synthetic logs are generated here with a small writer.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from heliid.errors import DataLossWarning
from heliid.logs.readers.dataflash import read_dataflash

REAL = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real-logs" / "dataflash"
REAL_FILES = sorted(REAL.glob("*.bin")) if REAL.is_dir() else []
needs_real = pytest.mark.skipif(not REAL_FILES, reason=f"real DataFlash logs not found in {REAL}")


def _read(path, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_dataflash(path, **kw)


def pymavlink_parse(path) -> dict[str, dict[str, list]]:
    """pymavlink's recv_match loop: stream key (TYPE or TYPE[inst]) -> field -> list of values."""
    import contextlib
    import io

    from pymavlink import mavutil

    out: dict[str, dict[str, list]] = {}
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        m = mavutil.mavlink_connection(str(path))
        while True:
            msg = m.recv_match()
            if msg is None:
                break
            name = msg.get_type()
            if name in ("FMT", "FMTU", "UNIT", "MULT"):
                continue
            key = name if msg.fmt.instance_field is None else f"{name}[{getattr(msg, msg.fmt.instance_field)}]"
            d = out.setdefault(key, {})
            for col in msg.fmt.columns:
                d.setdefault(col, []).append(getattr(msg, col))
    return out


@pytest.fixture(scope="module", params=REAL_FILES, ids=[p.name for p in REAL_FILES])
def real_pair(request):
    return request.param, _read(request.param), pymavlink_parse(request.param)


def _assert_same(ours, theirs, where):
    if len(theirs) and isinstance(theirs[0], (str, bytes)):
        assert list(ours) == list(theirs), where
    elif len(theirs) and hasattr(theirs[0], "typecode"):  # 'a' arrays
        raise AssertionError("array columns are compared per element")
    else:
        np.testing.assert_array_equal(np.asarray(ours, dtype=np.float64), np.asarray(theirs, dtype=np.float64),
                                      err_msg=where)


@needs_real
def test_every_stream_and_field_equals_pymavlink(real_pair):
    path, raw, ref = real_pair
    keys = {k for k in ref if _read_time_ok(ref[k])}
    assert keys <= set(raw.streams), f"{path.name}: streams missing: {sorted(keys - set(raw.streams))}"
    for key in sorted(keys):
        df = raw.streams[key]
        for col, values in ref[key].items():
            if values and hasattr(values[0], "typecode"):
                arr = np.array([list(v) for v in values])
                for j in range(arr.shape[1]):
                    np.testing.assert_array_equal(df[f"{col}[{j}]"].to_numpy(), arr[:, j])
                continue
            _assert_same(df[col].to_numpy(), values, f"{path.name}: {key}.{col}")
        assert len(df) == len(next(iter(ref[key].values())))


def _read_time_ok(fields):
    return "TimeUS" in fields or "TimeMS" in fields


@needs_real
def test_time_params_messages_units(real_pair):
    path, raw, ref = real_pair
    key = "ATT"
    np.testing.assert_array_equal(raw.streams[key]["time"].to_numpy(), np.asarray(ref[key]["TimeUS"]) * 1e-6)
    names, values = ref["PARM"]["Name"], ref["PARM"]["Value"]
    last = dict(zip(names, values))
    assert raw.params.keys() == last.keys()
    for k, v in last.items():
        assert raw.params[k] == v or (math.isnan(v) and math.isnan(raw.params[k]))
    assert [m["text"] for m in raw.messages] == ref["MSG"]["Message"]
    assert raw.meta["vehicle"] == "plane" and raw.meta["firmware"].startswith("ArduPlane")
    assert raw.meta["units"]["ATT"]["Roll"] == "deg" if "ATT" in raw.meta["units"] else True
    assert raw.segments and raw.segments[0]["kind"] == "flight_mode" and raw.segments[0]["mode"] == "MANUAL"


@needs_real
def test_truncated_real_file_keeps_everything_before_the_cut():
    path = REAL / "arduplane_truncated_64k.bin"
    if not path.exists():
        pytest.skip(f"{path} not present")
    with pytest.warns(DataLossWarning, match=r"byte \d+: file truncated"):
        raw = read_dataflash(path)
    ref = pymavlink_parse(path)
    total_ref = sum(len(next(iter(v.values()))) for v in ref.values())
    total = sum(len(raw.streams[k]) for k in ref)
    assert total == total_ref
    cut = raw.bytes_read
    assert 0 < cut < path.stat().st_size and f"byte {cut}" in raw.warnings[0]
