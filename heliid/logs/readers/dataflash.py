"""ArduPilot DataFlash (.bin) reader: FMT-driven, vectorised over the byte layout (pymavlink is only the test oracle).

A DataFlash log is a stream of records ``A3 95 <type> <payload>`` whose length and layout come from the
log's own FMT records (type 0x80: ``Type, Length, Name[4], Format[16], Columns[64]``). There are no
checksums. The reader

1. walks the records once in compiled code (numba), exactly as pymavlink's sequential parser does on a
   clean file: at each offset, a known header starts a record of its FMT length; anything else is a bad
   byte, skipped and counted. After bad bytes, a candidate header is accepted only if another valid
   header (or the end of the file) follows it, which rejects false ``A3 95`` matches inside payloads;
2. groups the record offsets by type and gathers each type's records into one structured numpy array
   whose dtype is built from the FMT format string (``b B h H i I q Q f d g n N Z a c C e E L M``);
   ``c C e E`` are scaled by 0.01 and ``L`` by 1e-7 (divided by 100 / 1e7, as pymavlink does, so values
   are bit-identical), strings decoded (UTF-8, else Latin-1) and cut at the first NUL;
3. splits multi-instance types by their instance column (FMTU unit ``#``) into ``IMU[0]``, ``IMU[1]``, as
   pymavlink names them; ``time`` (s) is ``TimeUS`` * 1e-6 (``TimeMS`` * 1e-3 in old logs);
4. turns PARM into params, MSG into messages, MODE into flight-mode segments, SIDS (+ SIDD) into sweep
   segments, FMTU/UNIT/MULT into ``meta["units"]`` / ``meta["multipliers"]`` (MULT factors are reported,
   not applied, like pymavlink).

Damage is reported, never fatal once the first FMT is read: a record running past the end of the file,
bad bytes (count and offsets), impossible or backwards timestamps.
"""

from __future__ import annotations

import os
import re
import warnings as _warnings
from typing import Any

import numpy as np
import pandas as pd
from numba import njit

from heliid.errors import DataLossWarning, DataQualityWarning, LogFormatError
from heliid.logs.raw import RawLog
from heliid.logs.readers import read_file_bytes
from heliid.logs.readers.ulog import LazyStreams

__all__ = ["FORMAT_CHARS", "SID_AXES", "read_dataflash"]

HEAD1, HEAD2, FMT_TYPE, FMT_LEN = 0xA3, 0x95, 0x80, 89
_MAX_EVENTS = 64
# Timestamps (µs since boot) beyond this are impossible for one flight log (bit flips, misparsed records).
_MAX_TIME_US = 30 * 86_400 * 1_000_000

# format char -> (numpy dtype, multiplier or None, kind); kind: "i"nt, "f"loat, "s"tring, "a"rray
FORMAT_CHARS: dict[str, tuple[str, float | None, str]] = {
    "b": ("<i1", None, "i"), "B": ("<u1", None, "i"), "h": ("<i2", None, "i"), "H": ("<u2", None, "i"),
    "i": ("<i4", None, "i"), "I": ("<u4", None, "i"), "q": ("<i8", None, "i"), "Q": ("<u8", None, "i"),
    "f": ("<f4", None, "f"), "d": ("<f8", None, "f"), "g": ("<f2", None, "f"),
    "n": ("S4", None, "s"), "N": ("S16", None, "s"), "Z": ("S64", None, "s"),
    "a": ("<i2", None, "a"),  # int16[32]
    "c": ("<i2", 0.01, "f"), "C": ("<u2", 0.01, "f"), "e": ("<i4", 0.01, "f"), "E": ("<u4", 0.01, "f"),
    "L": ("<i4", 1.0e-7, "f"), "M": ("<i1", None, "i"),
}
_MULT_PREFIX = {0: "", 1: "", 1.0e-1: "d", 1.0e-2: "c", 1.0e-3: "m", 1.0e-6: "µ", 1.0e-9: "n"}

# ArduCopter SID_AXIS (mode_systemid.cpp): number -> (canonical control axis, injection point)
SID_AXES: dict[int, tuple[str, str]] = {
    1: ("lat", "input_roll_angle"), 2: ("lon", "input_pitch_angle"), 3: ("ped", "input_yaw_angle"),
    4: ("lat", "recovery_roll_angle"), 5: ("lon", "recovery_pitch_angle"), 6: ("ped", "recovery_yaw_angle"),
    7: ("lat", "rate_roll"), 8: ("lon", "rate_pitch"), 9: ("ped", "rate_yaw"),
    10: ("lat", "mixer_roll"), 11: ("lon", "mixer_pitch"), 12: ("ped", "mixer_yaw"), 13: ("col", "mixer_thrust"),
    14: ("lat", "measured_lateral_position"), 15: ("lon", "measured_longitudinal_position"),
    16: ("lat", "measured_lateral_velocity"), 17: ("lon", "measured_longitudinal_velocity"),
    18: ("lat", "input_lateral_velocity"), 19: ("lon", "input_longitudinal_velocity"),
}

_COPTER_MODES = {0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
                 7: "CIRCLE", 8: "POSITION", 9: "LAND", 10: "OF_LOITER", 11: "DRIFT", 13: "SPORT", 14: "FLIP",
                 15: "AUTOTUNE", 16: "POSHOLD", 17: "BRAKE", 18: "THROW", 19: "AVOID_ADSB",
                 20: "GUIDED_NOGPS", 21: "SMART_RTL", 22: "FLOWHOLD", 23: "FOLLOW", 24: "ZIGZAG",
                 25: "SYSTEMID", 26: "AUTOROTATE", 27: "AUTO_RTL", 28: "TURTLE", 29: "RATE_ACRO"}
_PLANE_MODES = {0: "MANUAL", 1: "CIRCLE", 2: "STABILIZE", 3: "TRAINING", 4: "ACRO", 5: "FBWA", 6: "FBWB",
                7: "CRUISE", 8: "AUTOTUNE", 10: "AUTO", 11: "RTL", 12: "LOITER", 13: "TAKEOFF", 14: "AVOID_ADSB",
                15: "GUIDED", 16: "INITIALISING", 17: "QSTABILIZE", 18: "QHOVER", 19: "QLOITER", 20: "QLAND",
                21: "QRTL", 22: "QAUTOTUNE", 23: "QACRO", 24: "THERMAL", 25: "LOITERALTQLAND", 26: "AUTOLAND"}
_FIRMWARE_RE = re.compile(r"\b(Ardu\w+|Rover|Blimp|AntennaTracker)\s+V?(\d+\.\d+[\w.\-]*)")

# walk() info slots
_N_REC, _LAST_END, _TRUNC_POS, _TRUNC_TYPE, _TRUNC_LEN, _N_SKIP_RUNS, _SKIPPED, _N_FALSE_SYNC = range(8)


@njit(cache=True)
def _valid_header(buf, pos, lengths):
    n = buf.size
    if pos + 3 > n:
        return pos >= n - 2  # end of file (or a 1-2 byte tail) after the record
    return buf[pos] == 0xA3 and buf[pos + 1] == 0x95 and lengths[buf[pos + 2]] >= 3


@njit(cache=True)
def _walk(buf, out_pos, out_type, out_ver, events):
    """One pass over the records; fills out_* while they have room (call once with size-0 arrays to count).

    ``out_ver[k]`` is the index (among walked records) of the FMT record defining record k's layout, so a
    type redefined mid-log is split correctly. ``events[j] = (offset, length)`` of the first bad-byte runs.
    """
    n = buf.size
    lengths = np.zeros(256, dtype=np.int64)
    lengths[0x80] = 89
    defined_by = np.full(256, -1, dtype=np.int64)
    info = np.zeros(8, dtype=np.int64)
    info[_TRUNC_POS] = -1
    info[_TRUNC_TYPE] = -1
    cap = out_pos.size
    pos = 0
    skip_start = -1
    nrec = 0
    while pos + 3 <= n:
        t = buf[pos + 2]
        ln = lengths[t]
        if buf[pos] == 0xA3 and buf[pos + 1] == 0x95 and ln >= 3:
            end = pos + ln
            if end > n:
                info[_TRUNC_POS] = pos
                info[_TRUNC_TYPE] = t
                info[_TRUNC_LEN] = ln
                break
            if skip_start >= 0 and not _valid_header(buf, end, lengths):
                info[_N_FALSE_SYNC] += 1  # a header inside garbage that does not chain: not a record
                pos += 1
                continue
            if skip_start >= 0:
                k = info[_N_SKIP_RUNS]
                if k < events.shape[0]:
                    events[k, 0] = skip_start
                    events[k, 1] = pos - skip_start
                info[_N_SKIP_RUNS] = k + 1
                info[_SKIPPED] += pos - skip_start
                skip_start = -1
            if t == 0x80:
                ftype = buf[pos + 3]
                flen = buf[pos + 4]
                if flen >= 3:
                    lengths[ftype] = flen
                    defined_by[ftype] = nrec
            if nrec < cap:
                out_pos[nrec] = pos
                out_type[nrec] = t
                out_ver[nrec] = defined_by[t]
            nrec += 1
            info[_LAST_END] = end
            pos = end
        else:
            if skip_start < 0:
                skip_start = pos
            pos += 1
    if skip_start >= 0:
        k = info[_N_SKIP_RUNS]
        stop = info[_TRUNC_POS] if info[_TRUNC_POS] >= 0 else n
        if k < events.shape[0]:
            events[k, 0] = skip_start
            events[k, 1] = stop - skip_start
        info[_N_SKIP_RUNS] = k + 1
        info[_SKIPPED] += stop - skip_start
    elif info[_TRUNC_POS] < 0 and pos < n:
        info[_TRUNC_POS] = pos  # 1-2 byte tail: a header cut short
    info[_N_REC] = nrec
    return info


@njit(cache=True)
def _gather(buf, pos, length):
    """Copy the records starting at ``pos`` (each ``length`` bytes, all inside ``buf``) into one 2-D array."""
    out = np.empty((pos.size, length), dtype=np.uint8)
    for i in range(pos.size):
        p = pos[i]
        for j in range(length):
            out[i, j] = buf[p + j]
    return out


def _decode_str(b: bytes, raw: bool = False) -> Any:
    cut = b.split(b"\x00", 1)[0]
    if raw:
        return b
    try:
        return cut.decode("utf-8")
    except UnicodeDecodeError:
        return cut.decode("latin-1")


def _strings(arr: np.ndarray, raw: bool = False) -> np.ndarray:
    """Decode a fixed-width bytes column into str objects (cut at the first NUL, like pymavlink)."""
    if raw:  # FILE.Data: keep the bytes (with their NULs), like pymavlink
        full = arr.view(np.dtype((np.void, arr.dtype.itemsize)))
        return np.array([bytes(v) for v in full], dtype=object)
    out = np.empty(arr.shape[0], dtype=object)
    out[:] = _decode_list(arr.tolist())
    return out


def _decode_list(items: list[bytes]) -> list[str]:
    """Bytes (trailing NULs already stripped by numpy) -> str: UTF-8, else latin-1 per value; cut at a NUL.

    A plain comprehension: faster than numpy's vectorised decode (or a unique/inverse pass) at log sizes.
    """
    try:
        out = [b.decode("utf-8") for b in items]
    except UnicodeDecodeError:
        return [_decode_str(b) for b in items]
    return [t if "\x00" not in t else t.split("\x00", 1)[0] for t in out]


_FORMAT_CACHE: dict[tuple, "_Format"] = {}
_FORMAT_CACHE_MAX = 4096


def _format(type_id: int, length: int, name: str, fmt: str, columns: list[str]) -> "_Format":
    """The _Format for one FMT definition, shared between logs (ArduPilot's definitions repeat from log to log;
    a _Format is never modified after construction). Bounded: a hostile stream of distinct FMT records
    cannot grow it without limit."""
    key = (type_id, length, name, fmt, tuple(columns))
    f = _FORMAT_CACHE.get(key)
    if f is None:
        f = _Format(type_id, length, name, fmt, columns)
        if len(_FORMAT_CACHE) < _FORMAT_CACHE_MAX:
            _FORMAT_CACHE[key] = f
    return f


class _Format:
    """One FMT definition: name, length, format chars, column names, numpy record dtype."""

    def __init__(self, type_id: int, length: int, name: str, fmt: str, columns: list[str]):
        self.type_id, self.length, self.name, self.fmt = type_id, length, name, fmt
        self.error: str | None = None
        names: list[str] = []
        fields: list[tuple[str, Any]] = [("_hdr", "V3")]
        seen: set[str] = set()
        for i, ch in enumerate(fmt):
            if ch not in FORMAT_CHARS:
                self.error = f"unsupported format character {ch!r}"
                break
            col = columns[i] if i < len(columns) and columns[i] else f"_field{i}"
            while col in seen:
                col += "_"
            seen.add(col)
            names.append(col)
            dt = FORMAT_CHARS[ch][0]
            fields.append((col, (dt, (32,)) if ch == "a" else dt))
        self.columns = names
        if self.error is None:
            self.dtype = np.dtype(fields)
            if self.dtype.itemsize != length:
                self.error = f"format {fmt!r} is {self.dtype.itemsize - 3} bytes but FMT says {length - 3}"


def _unpack_fmt_records(buf: np.ndarray, pos: np.ndarray) -> list[tuple[int, int, str, str, list[str]]]:
    dt = np.dtype([("_hdr", "V3"), ("Type", "u1"), ("Length", "u1"), ("Name", "S4"), ("Format", "S16"),
                   ("Columns", "S64")])
    rec = _gather(buf, pos, FMT_LEN).view(dt).reshape(-1)
    names, fmts, cols = (_decode_list(rec[k].tolist()) for k in ("Name", "Format", "Columns"))
    return [(t, ln, n, f, c.split(",") if c else [])
            for t, ln, n, f, c in zip(rec["Type"].tolist(), rec["Length"].tolist(), names, fmts, cols)]


def _columns(fmt: _Format, rec: np.ndarray) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for col, ch in zip(fmt.columns, fmt.fmt):
        _, mult, kind = FORMAT_CHARS[ch]
        v = rec[col]
        if kind == "s":
            out[col] = _strings(v, raw=(fmt.name == "FILE" and ch == "Z"))
        elif kind == "a":
            for j in range(32):
                out[f"{col}[{j}]"] = v[:, j]
        elif mult is not None:
            out[col] = v.astype(np.float64) / (1.0 / mult)  # pymavlink divides: bit-identical values
        else:
            out[col] = v
    return out


def _time_of(cols: dict[str, np.ndarray]) -> np.ndarray | None:
    if "TimeUS" in cols and cols["TimeUS"].dtype.kind in "iu":
        return cols["TimeUS"].astype(np.float64) * 1e-6
    if "TimeMS" in cols and cols["TimeMS"].dtype.kind in "iuf":
        return cols["TimeMS"].astype(np.float64) * 1e-3
    return None


def read_dataflash(path: str | os.PathLike, **options: Any) -> RawLog:
    """Read an ArduPilot DataFlash .bin log into a RawLog (see the module docstring)."""
    spath, data = read_file_bytes(path)
    size = len(data)
    if size == 0:
        raise LogFormatError("empty file", spath)
    if size < 3 or data[0] != HEAD1 or data[1] != HEAD2:
        raise LogFormatError("not a DataFlash log: it does not start with a record header A3 95", spath, "byte 0")
    buf = np.frombuffer(data, dtype=np.uint8)
    found: list[tuple[str, type]] = []

    def warn(msg: str, cat: type = DataLossWarning) -> None:
        found.append((f"{spath}: {msg}", cat))

    events = np.zeros((_MAX_EVENTS, 2), dtype=np.int64)
    empty_i, empty_u = np.empty(0, np.int64), np.empty(0, np.uint8)
    info = _walk(buf, empty_i, empty_u, empty_i, events)
    nrec = int(info[_N_REC])
    pos = np.empty(nrec, np.int64)
    typ = np.empty(nrec, np.uint8)
    ver = np.empty(nrec, np.int64)
    info = _walk(buf, pos, typ, ver, events)

    fmt_idx = np.flatnonzero(typ == FMT_TYPE)
    if fmt_idx.size == 0:
        raise LogFormatError("not a DataFlash log: no complete FMT record", spath, "byte 0")
    fmt_defs = _unpack_fmt_records(buf, pos[fmt_idx])
    formats: dict[int, _Format] = {-1: _Format(FMT_TYPE, FMT_LEN, "FMT", "BBnNZ",
                                               ["Type", "Length", "Name", "Format", "Columns"])}
    fmt_def_of = dict(zip(fmt_idx.tolist(), fmt_defs))
    by_record: dict[int, _Format] = {}

    def format_at(k: int) -> _Format | None:
        """The layout defined by the FMT record with walk index k (built only for types that have records)."""
        if k not in by_record and k in fmt_def_of:
            by_record[k] = _format(*fmt_def_of[k])
        return by_record.get(k)

    # Group records by (type, defining FMT record): a counting sort on the type byte, then split by version.
    order = np.argsort(typ, kind="stable")
    styp = typ[order]
    bounds = np.flatnonzero(np.diff(styp.astype(np.int16))) + 1
    starts = np.concatenate([[0], bounds])
    ends = np.concatenate([bounds, [nrec]])
    groups: list[tuple[_Format, np.ndarray]] = []
    for s, e in zip(starts.tolist(), ends.tolist()):
        idx = order[s:e]
        t = int(styp[s])
        vers = ver[idx]
        v0 = int(vers[0])
        uv = np.array([v0]) if (vers == v0).all() else np.unique(vers)  # one definition per type: the rule
        for v in uv.tolist():
            sel = idx if uv.size == 1 else idx[vers == v]
            fmt = format_at(v)
            if t == FMT_TYPE and (fmt is None or fmt.error):
                fmt = formats[-1]
            if fmt is None:
                continue
            if fmt.error:
                warn(f"type {t} ({fmt.name}): {fmt.error}; its {sel.size} record(s) skipped")
                continue
            groups.append((fmt, sel))

    # Decode every type into columns (merging versions of the same name and identical layout).
    decoded: dict[str, list[tuple[_Format, dict[str, np.ndarray]]]] = {}
    for fmt, sel in groups:
        if fmt.name == "FMT":  # already read above; never a stream and not looked up again
            decoded.setdefault("FMT", [])
            continue
        rec = _gather(buf, pos[sel], fmt.length).view(fmt.dtype).reshape(-1)
        decoded.setdefault(fmt.name, []).append((fmt, _columns(fmt, rec)))

    tables: dict[str, dict[str, np.ndarray]] = {}
    for name, parts in decoded.items():
        if not parts:
            continue
        if len(parts) == 1:
            tables[name] = parts[0][1]
            continue
        keys = [k for k in parts[0][1] if all(k in p[1] for p in parts)]
        merged = {k: np.concatenate([p[1][k] for p in parts]) for k in keys}
        t = _time_of(merged)
        if t is not None:
            o = np.argsort(t, kind="stable")
            merged = {k: v[o] for k, v in merged.items()}
        tables[name] = merged
    table = tables.get

    # Units (FMTU/UNIT/MULT) and instance fields.
    unit_lookup: dict[str, str] = {}
    mult_lookup: dict[str, float] = {}
    if (u := table("UNIT")) is not None and "Id" in u and "Label" in u:
        unit_lookup = {chr(int(i) & 0xFF): str(lab) for i, lab in zip(u["Id"].tolist(), u["Label"].tolist())}
    if (m := table("MULT")) is not None and "Id" in m and "Mult" in m:
        mult_lookup = {chr(int(i) & 0xFF): float("%.7g" % v) for i, v in zip(m["Id"].tolist(), m["Mult"].tolist())}
    fmt_by_type = {fmt.type_id: fmt for fmt, _ in groups}
    last_def = {d[0]: k for k, d in fmt_def_of.items()}  # type -> its last FMT record

    def format_of_type(t: int) -> _Format | None:
        return fmt_by_type.get(t) or (format_at(last_def[t]) if t in last_def else None)
    units: dict[str, dict[str, str]] = {}
    multipliers: dict[str, dict[str, float]] = {}
    instance_field: dict[str, str] = {}
    if (fu := table("FMTU")) is not None and {"FmtType", "UnitIds", "MultIds"} <= set(fu):
        for ftype, uids, mids in zip(fu["FmtType"].tolist(), fu["UnitIds"].tolist(), fu["MultIds"].tolist()):
            fmt = fmt_by_type.get(int(ftype))  # units only for types that have records
            if fmt is None or fmt.error:
                continue
            ucols, mcols = {}, {}
            for i, col in enumerate(fmt.columns):
                ch = fmt.fmt[i]
                unit = unit_lookup.get(uids[i], "") if i < len(uids) else ""
                mult = mult_lookup.get(mids[i]) if i < len(mids) else None
                if mult is not None and mult not in (0.0, 1.0) and FORMAT_CHARS[ch][1] is None:
                    mcols[col] = mult
                    if unit:
                        unit = _MULT_PREFIX.get(mult, f"{mult:.4g} ") + unit
                ucols[col] = unit
                if i < len(uids) and uids[i] == "#" and fmt.name not in instance_field:
                    instance_field[fmt.name] = col
            units[fmt.name] = ucols
            if mcols:
                multipliers[fmt.name] = mcols

    # Streams: one per type, or per instance for multi-instance types.
    meta_types = {"FMT", "FMTU", "UNIT", "MULT"}
    builders: dict[str, Any] = {}
    stream_types: dict[str, str] = {}
    untimed: list[str] = []
    times = {name: _time_of(cols) for name, cols in tables.items() if name not in meta_types}
    timed = [t for t in times.values() if t is not None and t.size]
    ref_t = float(np.median(np.concatenate(timed))) if timed else 0.0
    for name, t in times.items():
        cols = tables[name]
        if t is None:
            untimed.append(name)
            continue
        # Two reductions settle the common case (every time finite, >= 0 and near the median): |t - ref_t| is
        # largest at the extremes. A NaN makes lo >= 0 false, so any doubt takes the element-wise test.
        lo, hi = (float(t.min()), float(t.max())) if t.size else (0.0, 0.0)
        span = _MAX_TIME_US * 1e-6
        if lo >= 0 and np.isfinite(hi) and hi - ref_t <= span and ref_t - lo <= span:
            bad = None
        else:
            bad = ~np.isfinite(t) | (t < 0) | (np.abs(t - ref_t) > span)
        if bad is not None and bad.any():
            i = int(np.flatnonzero(bad)[0])
            warn(f"{name}: {int(bad.sum())} record(s) with impossible timestamps dropped (first: {t[i]:.6g} s, "
                 f"log median {ref_t:.6g} s)")
            cols = {k: v[~bad] for k, v in cols.items()}
            t = t[~bad]
        inst = instance_field.get(name)
        pieces: list[tuple[str, np.ndarray | None]] = [(name, None)]
        if inst is not None and inst in cols:
            iv = cols[inst]
            uniq = pd.unique(iv)
            pieces = [(f"{name}[{u}]", iv == u) for u in uniq]
        for sname, mask in pieces:
            c = cols if mask is None else {k: v[mask] for k, v in cols.items()}
            ts = t if mask is None else t[mask]
            back = np.flatnonzero(np.diff(ts) < 0)
            if back.size:
                warn(f"{sname}: time goes backwards {back.size} time(s) (first {ts[back[0]]:.6f} s -> "
                     f"{ts[back[0] + 1]:.6f} s); records kept in file order", DataQualityWarning)
            frame = {"time": ts}
            frame.update(c)
            builders[sname] = _frame_builder(frame)
            stream_types[sname] = name

    # Damage found by the walk.
    tpos = int(info[_TRUNC_POS])
    if tpos >= 0:
        ttype = int(info[_TRUNC_TYPE])
        if ttype >= 0:
            f = format_of_type(ttype)
            tname = f.name if f is not None else f"type {ttype}"
            warn(f"byte {tpos}: file truncated: a {tname} record needs {int(info[_TRUNC_LEN])} bytes but only "
                 f"{size - tpos} remain; that record is lost, everything before byte {tpos} was read")
        else:
            warn(f"byte {tpos}: file ends inside a record header; {size - tpos} trailing byte(s) lost")
    if info[_N_SKIP_RUNS]:
        nruns = int(info[_N_SKIP_RUNS])
        where = ", ".join(f"byte {int(o)} (+{int(n)})" for o, n in events[: min(nruns, 5)])
        more = "" if nruns <= 5 else f" and {nruns - 5} more"
        warn(f"{int(info[_SKIPPED])} bad byte(s) skipped in {nruns} run(s): {where}{more}")

    # Parameters, messages, vehicle, segments.
    params: dict[str, Any] = {}
    param_changes: list[dict[str, Any]] = []
    defaults: dict[str, float] = {}
    if (p := table("PARM")) is not None and "Name" in p and "Value" in p:
        pt = _time_of(p)
        for i, (n, v) in enumerate(zip(p["Name"].tolist(), p["Value"].tolist())):
            if n in params and params[n] != v and not (v != v and params[n] != params[n]):
                param_changes.append({"time": float(pt[i]) if pt is not None else None, "name": n, "value": v})
            params[n] = v
        if "Default" in p:
            defaults = {n: d for n, d in zip(p["Name"].tolist(), p["Default"].tolist()) if d == d}
    messages: list[dict[str, Any]] = []
    firmware = None
    if (mm := table("MSG")) is not None and "Message" in mm:
        mt = _time_of(mm)
        for i, text in enumerate(mm["Message"].tolist()):
            messages.append({"time": float(mt[i]) if mt is not None else None, "level": "INFO", "text": text})
            if firmware is None and _FIRMWARE_RE.search(text):
                firmware = text
    vehicle = _vehicle(firmware, decoded)
    t_last = max((float(t[-1]) for t in timed), default=0.0)
    segments = _mode_segments(table("MODE"), vehicle, t_last) + _sweep_segments(table("SIDS"), params, warn)

    meta: dict[str, Any] = {
        "source_format": "dataflash",
        "firmware": firmware,
        "vehicle": vehicle,
        "units": units,
        "multipliers": multipliers,
        "instance_fields": instance_field,
        "stream_types": stream_types,
        "untimed_types": untimed,
        "param_changes": param_changes,
        "param_defaults": defaults,
        "record_count": nrec,
        "file_size": size,
        "has_heli": "HELI" in decoded,
    }
    if (ver_t := table("VER")) is not None and "BT" in ver_t:
        meta["build_type"] = int(ver_t["BT"][0])
    out_warnings = []
    for msg, cat in found:
        _warnings.warn(msg, cat, stacklevel=2)
        out_warnings.append(msg)
    return RawLog(format="dataflash", streams=LazyStreams(builders), params=params, messages=messages, meta=meta,
                  segments=segments, warnings=out_warnings, bytes_read=int(info[_LAST_END]))


def _vehicle(firmware: str | None, decoded: dict) -> str:
    """'heli', 'copter', 'plane', 'rover', 'sub' or 'unknown' from the firmware banner and HELI records."""
    fw = (firmware or "").lower()
    if "HELI" in decoded or "heli" in fw:
        return "heli"
    for key, name in (("copter", "copter"), ("plane", "plane"), ("rover", "rover"), ("sub", "sub")):
        if key in fw:
            return name
    return "unknown"


def _frame_builder(columns: dict[str, np.ndarray]):
    return lambda: pd.DataFrame(columns, copy=False)


def _mode_segments(mode: dict | None, vehicle: str, t_last: float) -> list[dict[str, Any]]:
    if mode is None or "Mode" not in mode:
        return []
    t = _time_of(mode)
    if t is None or t.size == 0:
        return []
    nums = mode["ModeNum"] if "ModeNum" in mode else mode["Mode"]
    names = _PLANE_MODES if vehicle == "plane" else _COPTER_MODES
    segs = []
    for i in range(t.size):
        raw = mode["Mode"][i]
        num = int(nums[i]) if not isinstance(nums[i], str) else -1
        label = raw if isinstance(raw, str) else names.get(num, f"MODE_{num}")
        t_end = float(t[i + 1]) if i + 1 < t.size else max(t_last, float(t[i]))
        seg = {"kind": "flight_mode", "t_start": float(t[i]), "t_end": t_end, "mode": label, "mode_num": num}
        if "Rsn" in mode:
            seg["reason"] = int(mode["Rsn"][i])
        segs.append(seg)
    return segs


def _sweep_segments(sids: dict | None, params: dict, warn) -> list[dict[str, Any]]:
    """One sweep segment per SIDS record: from its time to time + SIDS.TR (SID_T_REC), ArduCopter's axis table."""
    if sids is None:
        return []
    t = _time_of(sids)
    if t is None:
        return []
    segs = []
    for i in range(t.size):
        def get(col, param, default=float("nan"), i=i):
            if col in sids:
                return float(sids[col][i])
            return float(params.get(param, default))

        ax = int(get("Ax", "SID_AXIS", 0))
        t_rec = get("TR", "SID_T_REC")
        if not np.isfinite(t_rec) or t_rec <= 0:
            warn(f"SIDS at {t[i]:.3f} s has no usable record time (TR={t_rec}); sweep segment skipped")
            continue
        axis, injection = SID_AXES.get(ax, (f"sid_axis_{ax}", f"sid_axis_{ax}"))
        segs.append({"kind": "sweep", "t_start": float(t[i]), "t_end": float(t[i]) + t_rec, "axis": axis,
                     "injection": injection, "sid_axis": ax, "magnitude": get("Mag", "SID_MAGNITUDE"),
                     "f_min_hz": get("FSt", "SID_F_START_HZ"), "f_max_hz": get("FSp", "SID_F_STOP_HZ"),
                     "t_fade_in_s": get("TFin", "SID_T_FADE_IN"), "t_const_freq_s": get("TC", "SID_T_CONST"),
                     "t_fade_out_s": get("TFout", "SID_T_FADE_OUT"), "source": "SIDS"})
    return segs
