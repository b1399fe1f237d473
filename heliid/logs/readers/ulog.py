"""PX4 ULog reader: pyulog for the payloads, plus our own checks for what pyulog does not report.

``read_ulog(path) -> RawLog`` with

- one stream per (topic, multi_id), named ``topic.multi_id`` (``sensor_gyro.0``, ``sensor_gyro.1``): multi-
  instance topics stay apart. Columns are pyulog's flattened field names (``q[0]``, ``xyz[2]``). ``time``
  (s) is ``timestamp_sample`` where the topic has it (and it is non-zero), else ``timestamp``; both raw
  µs columns are kept. Streams are built on first access (:class:`LazyStreams`), so mapping a profile
  touches only the topics it needs.
- params: the initial parameters; later changes in ``meta["param_changes"]``; defaults (if logged) in
  ``meta["param_defaults"]``.
- messages: logged strings (and tagged ones) with their levels.
- segments: flight modes from ``vehicle_status.nav_state``.
- warnings: what pyulog printed (captured, never shown), logging dropouts, and our own findings:
  truncation (a message running past the end, found by walking the 3-byte message headers), corrupt
  headers and skipped bytes, out-of-order and impossible timestamps, malformed formats.

An invalid header or unknown incompatible flags raise ``LogFormatError`` (one line).
"""

from __future__ import annotations

import contextlib
import io
import itertools
import os
import warnings as _warnings
from collections.abc import Callable, Iterator, Mapping, MutableMapping
from typing import Any

import numpy as np
import pandas as pd
from numba import njit

from heliid.errors import DataLossWarning, DataQualityWarning, LogFormatError
from heliid.logs.raw import RawLog
from heliid.logs.readers import read_file_bytes

__all__ = ["ColumnSource", "FrameColumns", "LazyStreams", "NAV_STATE_NAMES", "read_ulog", "ULOG_MAGIC",
           "stream_columns"]

ULOG_MAGIC = b"\x55\x4c\x6f\x67\x01\x12\x35"
_SYNC = np.frombuffer(b"\x2f\x73\x13\x20\x25\x0c\xbb\x12", dtype=np.uint8).copy()
_PRIMITIVE_SIZE = {"int8_t": 1, "uint8_t": 1, "int16_t": 2, "uint16_t": 2, "int32_t": 4, "uint32_t": 4,
                   "int64_t": 8, "uint64_t": 8, "float": 4, "double": 8, "bool": 1, "char": 1}
# A format flattening to more than this many fields / recursion steps, or to more bytes than a message can
# hold, is rejected before pyulog sees it (nested arrays could otherwise expand exponentially).
_MAX_FIELDS = 20_000
_MAX_STEPS = 200_000
_MAX_MSG_BYTES = 65_535
# Timestamps further than this from the header's start time are impossible (bit flips, garbage).
_MAX_SPAN_US = 2 * 86_400 * 1_000_000
_MAX_BEFORE_START_US = 60 * 1_000_000

# vehicle_status.nav_state (PX4 v1.14 numbering; older firmware used 6-9, 11, 16 for modes since removed).
NAV_STATE_NAMES = {
    0: "MANUAL", 1: "ALTCTL", 2: "POSCTL", 3: "AUTO_MISSION", 4: "AUTO_LOITER", 5: "AUTO_RTL",
    6: "POSITION_SLOW", 7: "AUTO_RTGS", 8: "AUTO_LANDENGFAIL", 9: "AUTO_LANDGPSFAIL", 10: "ACRO",
    11: "RATTITUDE_OLD", 12: "DESCEND", 13: "TERMINATION", 14: "OFFBOARD", 15: "STAB", 16: "RATTITUDE",
    17: "AUTO_TAKEOFF", 18: "AUTO_LAND", 19: "AUTO_FOLLOW_TARGET", 20: "AUTO_PRECLAND", 21: "ORBIT",
    22: "AUTO_VTOL_TAKEOFF",
}

# walk() info slots
(_N_MSGS, _LAST_END, _TRUNC_POS, _TRUNC_TYPE, _TRUNC_SIZE, _N_CORRUPT, _NOSYNC_POS, _SKIPPED, _NWANT,
 _N_UNKNOWN) = range(10)
_MAX_EVENTS = 64
_KNOWN_TYPES = np.zeros(256, dtype=np.bool_)
_KNOWN_TYPES[[ord(c) for c in "FDIMPQARSOLCB"]] = True


class ColumnSource:
    """A stream's columns built on first use: ``columns()`` gives ``{name: numpy array}`` (``time`` first),
    calling it gives the DataFrame of those same arrays. The mapping reads columns without a DataFrame."""

    __slots__ = ("_make", "_cols")

    def __init__(self, make: Callable[[], dict[str, np.ndarray]]):
        self._make = make
        self._cols: dict[str, np.ndarray] | None = None

    def columns(self) -> dict[str, np.ndarray]:
        if self._cols is None:
            self._cols = self._make()
        return self._cols

    def __call__(self) -> pd.DataFrame:
        return pd.DataFrame(self.columns(), copy=False)


class FrameColumns(Mapping):
    """A DataFrame seen as ``{column: numpy array}`` (what :meth:`LazyStreams.columns` gives for a stream that
    is a DataFrame already)."""

    def __init__(self, df: pd.DataFrame):
        self._df = df

    def __getitem__(self, key: str) -> np.ndarray:
        if key not in self._df.columns:
            raise KeyError(key)
        return self._df[key].to_numpy()

    def __contains__(self, key: object) -> bool:
        return key in self._df.columns

    def __iter__(self) -> Iterator[str]:
        return iter(self._df.columns)

    def __len__(self) -> int:
        return len(self._df.columns)


class LazyStreams(MutableMapping):
    """A dict of DataFrames whose values are built on first access (then cached).

    Behaves like ``dict[str, DataFrame]`` (``[]``, ``in``, ``len``, iteration, ``items()``, assignment,
    ``del``); ``dict(lazy)`` builds everything. A builder may be a :class:`ColumnSource`; then
    :meth:`columns` gives the stream's numpy columns without building its DataFrame.
    """

    def __init__(self, builders: dict[str, Callable[[], pd.DataFrame]]):
        self._builders = dict(builders)
        self._frames: dict[str, pd.DataFrame] = {}

    def __getitem__(self, key: str) -> pd.DataFrame:
        if key in self._frames:
            return self._frames[key]
        df = self._builders[key]()
        self._frames[key] = df
        return df

    def columns(self, key: str) -> Mapping[str, np.ndarray]:
        """The stream's columns as ``{name: numpy array}`` (the same values as its DataFrame's ``to_numpy()``)."""
        if key not in self._frames:
            b = self._builders[key]
            if isinstance(b, ColumnSource):
                return b.columns()
        return FrameColumns(self[key])

    def __setitem__(self, key: str, value: pd.DataFrame) -> None:
        self._builders[key] = lambda: value
        self._frames[key] = value

    def __delitem__(self, key: str) -> None:
        del self._builders[key]
        self._frames.pop(key, None)

    def __iter__(self) -> Iterator[str]:
        return iter(self._builders)

    def __len__(self) -> int:
        return len(self._builders)

    def __contains__(self, key: object) -> bool:
        return key in self._builders

    def __repr__(self) -> str:
        return f"LazyStreams({list(self._builders)})"


def stream_columns(streams: Mapping[str, pd.DataFrame], key: str) -> Mapping[str, np.ndarray]:
    """A stream's columns as ``{name: numpy array}``, without building a DataFrame where the reader allows it."""
    if isinstance(streams, LazyStreams):
        return streams.columns(key)
    return FrameColumns(streams[key])


@njit(cache=True)
def _find_sync(buf, start):
    n = buf.size
    i = start
    while i + 8 <= n:
        if (buf[i] == 0x2F and buf[i + 1] == 0x73 and buf[i + 2] == 0x13 and buf[i + 3] == 0x20
                and buf[i + 4] == 0x25 and buf[i + 5] == 0x0C and buf[i + 6] == 0xBB and buf[i + 7] == 0x12):
            return i
        i += 1
    return -1


@njit(cache=True)
def _walk(buf, start, stops, known, want, out_pos, events):
    """Follow the 3-byte message headers (uint16 size, uint8 type) from ``start`` the way pyulog does.

    ``stops``: increasing segment ends (appended-data offsets, then the file size); a message crossing a
    segment end other than the last is dropped and reading resumes at that offset (pyulog's behaviour).
    A corrupt header (a type not in ``known`` with size 0 or > 10000, or type 0: pyulog's test) resynchronises
    at the next sync marker. Offsets of messages whose type is in ``want`` go to ``out_pos`` while it has room;
    ``events[k] = (offset, bytes skipped)`` for the first corrupt headers. Returns the info array.
    """
    n = buf.size
    info = np.zeros(10, dtype=np.int64)
    info[_LAST_END] = start
    info[_TRUNC_POS] = -1
    info[_TRUNC_TYPE] = -1
    info[_NOSYNC_POS] = -1
    pos = start
    seg = 0
    nseg = stops.size
    while True:
        stop = stops[seg]
        if pos + 3 > stop:
            if seg < nseg - 1:
                pos = stop
                seg += 1
                continue
            if pos < n:
                info[_TRUNC_POS] = pos
            break
        size = np.int64(buf[pos]) | (np.int64(buf[pos + 1]) << 8)
        typ = np.int64(buf[pos + 2])
        if not known[typ] and (typ == 0 or size == 0 or size > 10000):
            q = _find_sync(buf, pos + 1)
            k = info[_N_CORRUPT]
            skipped = (q + 8 - pos) if q >= 0 else (n - pos)
            if k < events.shape[0]:
                events[k, 0] = pos
                events[k, 1] = skipped
            info[_N_CORRUPT] = k + 1
            info[_SKIPPED] += skipped
            if q < 0:
                info[_NOSYNC_POS] = pos
                break
            pos = q + 8
            while seg < nseg - 1 and pos >= stops[seg]:
                seg += 1
            continue
        end = pos + 3 + size
        if end > stop:
            if seg < nseg - 1 and end <= n:
                pos = stop
                seg += 1
                continue
            info[_TRUNC_POS] = pos
            info[_TRUNC_TYPE] = typ
            info[_TRUNC_SIZE] = size
            break
        info[_N_MSGS] += 1
        if not known[typ]:
            info[_N_UNKNOWN] += 1
        if want[typ]:
            j = info[_NWANT]
            if j < out_pos.size:
                out_pos[j] = pos
            info[_NWANT] = j + 1
        info[_LAST_END] = end
        pos = end
    return info


class _Runaway(Exception):
    """pyulog read far more than the file holds: it is looping on damaged data."""


class _BudgetIO(io.BytesIO):
    """The bytes pyulog parses, with a read budget (pyulog can seek backwards forever on some damage)."""

    def __init__(self, data: bytes):
        super().__init__(data)
        # a clean parse reads every byte once or twice, in two calls per message of >= 3 bytes
        self._bytes_left = 4 * len(data) + (1 << 20)
        self._calls_left = len(data) + 10_000

    def read(self, size: int | None = -1) -> bytes:
        out = super().read(size)
        self._bytes_left -= len(out)
        self._calls_left -= 1
        if self._bytes_left < 0 or self._calls_left < 0:
            raise _Runaway()
        return out


def _cstr(b: bytes) -> str:
    return b.decode("utf-8", errors="replace")


def _format_costs(formats: dict[str, list[tuple[str, int, str]]]) -> dict[str, str]:
    """Names of formats whose flattening would be absurd, with the reason (cycle, too many fields/bytes)."""
    memo: dict[str, tuple[int, int, int]] = {}
    bad: dict[str, str] = {}

    def cost(name: str, stack: tuple[str, ...]) -> tuple[int, int, int]:
        if name in memo:
            return memo[name]
        if name in stack:
            raise ValueError(f"nested type {name!r} contains itself")
        fields = nbytes = steps = 0
        for typ, count, _ in formats.get(name, []):
            k = max(count, 1)
            if typ in _PRIMITIVE_SIZE:
                fields += k
                nbytes += k * _PRIMITIVE_SIZE[typ]
                steps += k
            elif typ in formats:
                f2, b2, s2 = cost(typ, stack + (name,))
                fields += k * f2
                nbytes += k * b2
                steps += k * (1 + s2)
            if fields > _MAX_FIELDS or nbytes > _MAX_MSG_BYTES or steps > _MAX_STEPS:
                raise ValueError(f"flattens to more than {_MAX_FIELDS} fields or {_MAX_MSG_BYTES} bytes")
        memo[name] = (fields, nbytes, steps)
        return memo[name]

    for name in formats:
        try:
            cost(name, ())
        except (ValueError, RecursionError) as exc:
            bad[name] = str(exc)
    return bad


def _parse_format(payload: bytes) -> tuple[str, list[tuple[str, int, str]]] | None:
    text = _cstr(payload)
    if ":" not in text:
        return None
    name, _, body = text.partition(":")
    fields = []
    for item in body.split(";"):
        if not item:
            continue
        parts = item.split(" ")
        if len(parts) < 2:
            return None
        typ, fname = parts[0], parts[1]
        count = 0
        if "[" in typ:
            a, b = typ.find("["), typ.find("]")
            try:
                count = int(typ[a + 1:b])
            except ValueError:
                return None
            typ = typ[:a]
        fields.append((typ, count, fname))
    return name, fields


_BAD_FORMATS_CACHE: dict[tuple[bytes, ...], dict[str, str]] = {}


def _bad_formats(payloads: tuple[bytes, ...]) -> dict[str, str]:
    """_format_costs of the formats defined by these 'F' payloads (later definitions of a name win); cached on
    the payload bytes, which define the result entirely (logs of one firmware share their definitions);
    bounded to a few definition sets."""
    bad = _BAD_FORMATS_CACHE.get(payloads)
    if bad is None:
        formats: dict[str, list[tuple[str, int, str]]] = {}
        for payload in payloads:
            parsed = _parse_format(payload)
            if parsed is not None:
                formats[parsed[0]] = parsed[1]
        bad = _format_costs(formats)
        if len(_BAD_FORMATS_CACHE) >= 16:
            _BAD_FORMATS_CACHE.pop(next(iter(_BAD_FORMATS_CACHE)))
        _BAD_FORMATS_CACHE[payloads] = bad
    return dict(bad)


def _neutralise_bad_subscriptions(data: bytes, def_pos: np.ndarray, warnings: list[str], path: str) -> bytes:
    """Check every format ('F') and subscription ('A'); hide subscriptions to absurd formats from pyulog.

    A subscription is hidden by changing its message type to one pyulog skips as unknown (in a copy of the
    bytes; the input file is never modified).
    """
    fpayloads: list[bytes] = []
    adds: list[tuple[int, bytes]] = []
    in_definitions = True
    for pos in def_pos.tolist():
        typ = data[pos + 2]
        size = data[pos] | (data[pos + 1] << 8)
        if typ in (0x41, 0x4C, 0x43):  # A, L, C end pyulog's definitions section
            in_definitions = False
        if typ == 0x46 and in_definitions:  # F
            fpayloads.append(data[pos + 3:pos + 3 + size])
        elif typ == 0x41 and size > 3:
            adds.append((pos, data[pos + 6:pos + 3 + size]))
    bad = _bad_formats(tuple(fpayloads))
    if not bad:
        return data
    patched = bytearray(data)
    for pos, raw_name in adds:
        name = _cstr(raw_name)
        if name in bad:
            patched[pos + 2] = 0x58  # 'X': not a ULog message type
            warnings.append(f"{path}: byte {pos}: subscription to {name!r} skipped: its format {bad[name]}")
    return bytes(patched)


@njit(cache=True)
def _time_scan(t, lo, hi, all_low):
    """One pass over a stream's timestamps (µs, int64): (unset count, impossible count (outside [lo, hi], or
    every non-zero one if ``all_low``: lo beyond the int64 range), index of the first impossible one, backward
    steps among the kept samples, the first such step's two values)."""
    n_unset = 0
    n_bad = 0
    first_bad = -1
    n_back = 0
    back_a = 0
    back_b = 0
    have_prev = False
    prev = 0
    for i in range(t.size):
        x = t[i]
        if x == 0:
            n_unset += 1
            continue
        if x > hi or x < lo or all_low:
            if first_bad < 0:
                first_bad = i
            n_bad += 1
            continue
        if have_prev and x < prev:
            if n_back == 0:
                back_a = prev
                back_b = x
            n_back += 1
        prev = x
        have_prev = True
    return n_unset, n_bad, first_bad, n_back, back_a, back_b


@njit(cache=True)
def _prefer_set(tss, ts):
    """``np.where(tss > 0, tss, ts)``."""
    out = np.empty(ts.size, np.int64)
    for i in range(ts.size):
        out[i] = tss[i] if tss[i] > 0 else ts[i]
    return out


@njit(cache=True)
def _time_scan_all(t, starts, lo, hi, all_low):
    """_time_scan of each topic's slice ``t[starts[k]:starts[k+1]]``, plus (kept count, first and last kept)."""
    out = np.zeros((starts.size - 1, 9), np.int64)
    for k in range(starts.size - 1):
        a, b = starts[k], starts[k + 1]
        r = _time_scan(t[a:b], lo, hi, all_low)
        n_kept = 0
        first = 0
        last = 0
        for i in range(a, b):
            x = t[i]
            if x != 0 and lo <= x <= hi and not all_low:
                if n_kept == 0:
                    first = x
                last = x
                n_kept += 1
        out[k, 0], out[k, 1], out[k, 2], out[k, 3], out[k, 4], out[k, 5] = r
        out[k, 6], out[k, 7], out[k, 8] = n_kept, first, last
    return out


def _time_warnings(name: str, t: np.ndarray, start_us: int, scan: tuple, warnings: list[str]) -> np.ndarray | None:
    """Warnings about unset, impossible and out-of-order timestamps (µs) from one _time_scan result; return a
    keep-mask (None: keep all)."""
    lo, hi = start_us - _MAX_BEFORE_START_US, start_us + _MAX_SPAN_US
    n_unset, n_bad, first_bad, n_back, back_a, back_b = scan
    keep = None
    if n_unset:
        warnings.append(f"{name}: {n_unset} of {t.size} sample(s) have timestamp 0 (never set); dropped")
    if n_bad:
        warnings.append(f"{name}: {n_bad} sample(s) with impossible timestamps dropped (first at sample "
                        f"{first_bad}: {int(t[first_bad])} µs, log starts at {start_us} µs)")
    if n_unset or n_bad:
        keep = (t != 0) & (t <= hi) & (t >= lo)
    if n_back:
        warnings.append(f"{name}: time goes backwards {n_back} time(s) (first at {back_a * 1e-6:.6f} s -> "
                        f"{back_b * 1e-6:.6f} s); samples kept in logged order")
    return keep


def _stream_builder(columns: dict[str, np.ndarray], t_us: np.ndarray, keep: np.ndarray | None) -> ColumnSource:
    def build() -> dict[str, np.ndarray]:
        cols = columns if keep is None else {k: v[keep] for k, v in columns.items()}
        t = t_us if keep is None else t_us[keep]
        out = {"time": t.astype(np.float64) * 1e-6}
        out.update(cols)
        return out

    return ColumnSource(build)


def _flight_modes(ulog, last_us: int) -> list[dict[str, Any]]:
    segs: list[dict[str, Any]] = []
    try:
        vs = ulog.get_dataset("vehicle_status", 0)
    except (IndexError, KeyError):
        return segs
    if "nav_state" not in vs.data or "timestamp" not in vs.data:
        return segs
    t = vs.data["timestamp"].astype(np.int64)
    x = vs.data["nav_state"].astype(np.int64)
    ok = t > 0
    t, x = t[ok], x[ok]
    if t.size == 0:
        return segs
    idx = np.concatenate([[0], np.flatnonzero(x[1:] != x[:-1]) + 1])
    ends = np.concatenate([t[idx[1:]], [max(int(t[-1]), last_us)]])
    for i, j in enumerate(idx.tolist()):
        num = int(x[j])
        segs.append({"kind": "flight_mode", "t_start": float(t[j]) * 1e-6, "t_end": float(ends[i]) * 1e-6,
                     "mode": NAV_STATE_NAMES.get(num, f"NAV_STATE_{num}"), "mode_num": num,
                     "source": "vehicle_status.nav_state"})
    return segs


def _version_str(ulog) -> str | None:
    try:
        return ulog.get_version_info_str()
    except (TypeError, ValueError, KeyError):  # a damaged ver_sw_release entry
        return None


_PLAIN_TYPES = (int, float, str, bool)
_PLAIN_SET = frozenset(_PLAIN_TYPES)


def _plain(v: Any) -> Any:
    if type(v) in _PLAIN_TYPES:
        return v
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, (bytes, bytearray)):
        return bytes(v).hex()
    return v


def _plain_dict(d: Mapping[str, Any]) -> dict[str, Any]:
    """``{k: _plain(v)}``; a dict of plain values (parameters, in practice) is copied as it is."""
    if set(map(type, d.values())) <= _PLAIN_SET:
        return dict(d)
    return {k: _plain(v) for k, v in d.items()}


def read_ulog(path: str | os.PathLike, **options: Any) -> RawLog:
    """Read a PX4 ULog file into a RawLog (see the module docstring). ``options`` are accepted and ignored."""
    from pyulog import ULog
    from pyulog.exceptions import ULogException

    spath, data = read_file_bytes(path)
    size = len(data)
    if size < 16:
        raise LogFormatError(f"not a ULog file: {size} bytes is shorter than the 16-byte header", spath)
    if data[:7] != ULOG_MAGIC:
        raise LogFormatError("not a ULog file: the header magic is wrong", spath, "byte 0")
    warnings: list[str] = []
    if data[7] > 1:
        warnings.append(f"{spath}: ULog version {data[7]} is newer than 1; read as version 1")
    start_us = int.from_bytes(data[8:16], "little")

    buf = np.frombuffer(data, dtype=np.uint8)
    stops = [size]
    # Flag bits ('B') must be the first message: appended-data offsets split the data section.
    if size >= 19 and data[18] == 0x42:
        bsize = data[16] | (data[17] << 8)
        body = data[19:19 + bsize]
        if len(body) >= 40:
            offs = [int.from_bytes(body[16 + 8 * i:24 + 8 * i], "little") for i in range(3)]
            offs = [o for o in offs if o > 0]
            if body[8] & 1 and offs:
                good = [o for o in offs if 16 < o <= size]
                if len(good) < len(offs):
                    warnings.append(f"{spath}: appended-data offsets {offs} point beyond the file ({size} bytes)")
                stops = sorted(set(good)) + [size]
    want = np.zeros(256, dtype=np.bool_)
    want[[0x46, 0x41, 0x4C, 0x43]] = True  # F, A, L, C: formats and subscriptions are checked below
    events = np.zeros((_MAX_EVENTS, 2), dtype=np.int64)
    stops_arr = np.asarray(stops, dtype=np.int64)
    # One walk with room for 4096 definition messages (a real log has a few hundred); a second, exact one only
    # if there are more.
    def_pos = np.empty(4096, dtype=np.int64)
    info = _walk(buf, 16, stops_arr, _KNOWN_TYPES, want, def_pos, events)
    if int(info[_NWANT]) > def_pos.size:
        events[:] = 0
        def_pos = np.empty(int(info[_NWANT]), dtype=np.int64)
        info = _walk(buf, 16, stops_arr, _KNOWN_TYPES, want, def_pos, events)
    def_pos = def_pos[:int(info[_NWANT])]
    parse_data = _neutralise_bad_subscriptions(data, def_pos, warnings, spath)

    captured = io.StringIO()
    try:
        with contextlib.redirect_stdout(captured):
            try:
                # A clean chain of known messages cannot send pyulog backwards: no read budget needed there.
                clean = info[_N_CORRUPT] == 0 and info[_N_UNKNOWN] == 0
                ulog = ULog(io.BytesIO(parse_data) if clean else _BudgetIO(parse_data))
            except _Runaway:
                # pyulog loops (or crawls byte by byte) on some damage; keep what precedes the first damage.
                stop = int(events[0, 0]) if info[_N_CORRUPT] else int(info[_LAST_END])
                warnings.append(f"{spath}: byte {stop}: pyulog does not get through the damaged data after this "
                                f"offset; only the {stop} bytes before it were parsed")
                ulog = ULog(_BudgetIO(parse_data[:stop]))
    except _Runaway:
        raise LogFormatError("pyulog cannot get through this file's definitions", spath) from None
    except ULogException as exc:
        raise LogFormatError(str(exc), spath) from None
    except Exception as exc:  # pyulog is a third-party parser fed damaged bytes: anything it raises is about them
        raise LogFormatError(f"pyulog cannot parse this file ({type(exc).__name__}: {exc})", spath) from None
    for line in captured.getvalue().splitlines():
        if line.strip():
            warnings.append(f"{spath}: pyulog: {line.strip()}")

    # Truncation and corruption found by the framing walk.
    topic_of_id = {d.msg_id: f"{d.name}.{d.multi_id}" for d in ulog.data_list}
    tpos = int(info[_TRUNC_POS])
    if tpos >= 0:
        ttype = int(info[_TRUNC_TYPE])
        if ttype < 0:
            warnings.append(f"{spath}: byte {tpos}: file ends inside a message header; "
                            f"{size - tpos} trailing byte(s) lost")
        else:
            what = f"a {chr(ttype)!r} message"
            if ttype == 0x44 and tpos + 5 <= size:
                mid = data[tpos + 3] | (data[tpos + 4] << 8)
                what += f" of {topic_of_id.get(mid, f'msg_id {mid}')}"
            need = int(info[_TRUNC_SIZE]) + 3
            warnings.append(f"{spath}: byte {tpos}: file truncated: {what} needs {need} bytes but only "
                            f"{size - tpos} remain; that message is lost, everything before byte {tpos} was read")
    ncorrupt = int(info[_N_CORRUPT])
    if ncorrupt:
        first = ", ".join(f"byte {int(p)} (+{int(s)})" for p, s in events[: min(ncorrupt, 5)])
        warnings.append(f"{spath}: {ncorrupt} corrupt message header(s), {int(info[_SKIPPED])} bytes skipped "
                        f"to the next sync marker: {first}")
        if info[_NOSYNC_POS] >= 0:
            warnings.append(f"{spath}: byte {int(info[_NOSYNC_POS])}: no sync marker after a corrupt header; "
                            f"the rest of the file ({size - int(info[_NOSYNC_POS])} bytes) may be lost")
    if ulog.file_corruption and not ncorrupt:
        warnings.append(f"{spath}: pyulog reports corrupt messages (skipped)")

    # Dropouts reported by the logger.
    dropouts = [{"time": float(d.timestamp) * 1e-6, "duration_s": d.duration * 1e-3} for d in ulog.dropouts]
    if dropouts:
        total = sum(d["duration_s"] for d in dropouts)
        big = max(dropouts, key=lambda d: d["duration_s"])
        warnings.append(f"{spath}: {len(dropouts)} logging dropout(s), {total * 1e3:.0f} ms in total "
                        f"(largest {big['duration_s'] * 1e3:.0f} ms at {big['time']:.3f} s)")

    builders: dict[str, Callable[[], pd.DataFrame]] = {}
    rates: dict[str, float] = {}
    # Every topic's sample times (µs) and their checks in one compiled pass over all topics at once.
    topics = [(f"{d.name}.{d.multi_id}", d.data) for d in ulog.data_list]
    timed = [cols for _, cols in topics if "timestamp" in cols]
    starts_l = [0, *itertools.accumulate(len(cols["timestamp"]) for cols in timed)]
    starts = np.array(starts_l, np.int64)
    lo_us, hi_us = start_us - _MAX_BEFORE_START_US, start_us + _MAX_SPAN_US
    if timed:
        t_all = np.concatenate([c["timestamp"] for c in timed], dtype=np.int64, casting="unsafe")
        if any("timestamp_sample" in c for c in timed):
            tss_all = np.concatenate([c["timestamp_sample"] if "timestamp_sample" in c
                                      else np.zeros(len(c["timestamp"]), np.int64) for c in timed],
                                     dtype=np.int64, casting="unsafe")
            t_all = _prefer_set(tss_all, t_all)  # _sample_time_us for every topic
    else:
        t_all = np.zeros(0, np.int64)
    # (the header's start time is a uint64: bounds beyond int64 are clamped, exactly: no int64 is above a
    # clamped hi, and a lo above every int64 makes every sample impossible)
    i64_max = int(np.iinfo(np.int64).max)
    stats = _time_scan_all(t_all, starts, min(lo_us, i64_max), min(hi_us, i64_max), lo_us > i64_max).tolist()
    k = 0
    for name, cols in topics:
        if "timestamp" not in cols:
            warnings.append(f"{spath}: {name}: topic has no timestamp field; skipped")
            continue
        t_us = t_all[starts_l[k]:starts_l[k + 1]]
        n_unset, n_bad, first_bad, n_back, back_a, back_b, n_kept, first_kept, last_kept = stats[k]
        k += 1
        keep = None
        if n_unset or n_bad or n_back:
            keep = _time_warnings(f"{spath}: {name}", t_us, start_us, (n_unset, n_bad, first_bad, n_back, back_a,
                                                                        back_b), warnings)
        if n_kept == 0:
            continue  # nothing usable left (the warning says why)
        builders[name] = _stream_builder(cols, t_us, keep)
        if n_kept > 1 and last_kept > first_kept:  # mean rate; the quality report has jitter
            rates[name] = float((n_kept - 1) * 1e6 / (last_kept - first_kept))

    params: dict[str, Any] = _plain_dict(ulog.initial_parameters)
    meta: dict[str, Any] = {
        "source_format": "ulog",
        "start_time_s": start_us * 1e-6,
        "last_time_s": ulog.last_timestamp * 1e-6,
        "info": _plain_dict(ulog.msg_info_dict),
        "sys_name": ulog.msg_info_dict.get("sys_name"),
        "ver_hw": ulog.msg_info_dict.get("ver_hw"),
        "ver_sw": ulog.msg_info_dict.get("ver_sw"),
        "ver_sw_release": _version_str(ulog),
        "param_changes": [{"time": float(t) * 1e-6, "name": n, "value": _plain(v)}
                          for t, n, v in ulog.changed_parameters],
        "dropouts": dropouts,
        "stream_rates_hz": rates,
        "has_data_appended": bool(ulog.has_data_appended),
        "file_size": size,
    }
    if ulog.has_default_parameters:
        meta["param_defaults"] = _plain_dict(ulog.get_default_parameters(0))
    messages = [{"time": m.timestamp * 1e-6, "level": m.log_level_str(), "text": m.message}
                for m in ulog.logged_messages]
    for tag, items in ulog.logged_messages_tagged.items():
        messages.extend({"time": m.timestamp * 1e-6, "level": m.log_level_str(), "text": m.message, "tag": tag}
                        for m in items)
    messages.sort(key=lambda m: m["time"])
    for line in warnings:
        quality = any(k in line for k in ("time goes backwards", "logging dropout", "never set"))
        _warnings.warn(line, DataQualityWarning if quality else DataLossWarning, stacklevel=2)
    return RawLog(format="ulog", streams=LazyStreams(builders), params=params, messages=messages, meta=meta,
                  segments=_flight_modes(ulog, ulog.last_timestamp), warnings=warnings,
                  bytes_read=int(info[_LAST_END]))
