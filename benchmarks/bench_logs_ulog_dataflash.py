"""ULog and DataFlash import speed against the reference parsers, measured in the same run.

    python benchmarks/bench_logs_ulog_dataflash.py [--repeat 3] [--scale 25]

1. DataFlash: heliid's numpy reader against pymavlink's ``recv_match()`` loop over the same file (open +
   iterate every message, nothing stored), on the real logs and on a larger synthetic log made by repeating
   the real log's records with shifted TimeUS. ``heliid s``: read_dataflash, which frames every record and
   copies it into its type's contiguous block, where every column is a typed numpy view of the records (the
   counterpart of recv_match's struct.unpack of every message), reads every time column,
   checks it, and decodes params, messages, modes, units. A column's view (and scaled or string decoding)
   is made when the column is first used, as pymavlink decodes on attribute access: a cost per type and
   column, none per record. ``cold s``: the same with the FMT layout cache emptied before every call (a log
   of a firmware not seen before: every FMT definition decoded again). ``cold+cols s``: cold, then every
   stream's columns made (typed numpy arrays, scaled and string columns decoded: more than recv_match does).
   ``+frames s`` also builds every stream's DataFrame (all columns decoded). The values are checked equal
   (every field of every stream; pymavlink's own parse) before timing. Target: >= 20x.
2. ULog: a full import (read_ulog + profile mapping + the canonical tables written as Parquet by
   heliid.logs.flight.write_table into a new folder) against pyulog's bare ``ULog(path)`` parse, on the
   real logs and on a larger synthetic log made by repeating a real log's data section back to back with
   shifted timestamps (``timestamp`` and ``timestamp_sample``). Target: <= 1.5x. The end-to-end
   ``import_log`` (which also resamples, detects sweeps, checks quality, hashes the file and writes the
   folder atomically) is printed for information.

Best of ``--repeat`` runs each, warm (numba compiled, modules imported), the reference and heliid's code called
in alternation (each round runs each twice, timing the second), so both see the same load. The machine is
shared: figures are pessimistic, the ratios are what matters.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import shutil
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
from _timing import best_of

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT.parent / "shared" / "data" / "real-logs"
warnings.simplefilter("ignore")


def interleaved_best_of(fns, repeat: int) -> list[float]:
    """Minimum wall time of each of ``fns`` over ``repeat`` rounds, s; every round runs each twice in a row and
    times the second run (the first warms caches and settles the previous function's garbage, as consecutive
    runs of one function did), the order rotated from round to round. A reference and the code compared with
    it see the same machine load (on a shared machine, timing one block of runs after the other lets a load
    change between the blocks move the ratio either way)."""
    times = [[] for _ in fns]
    for r in range(repeat):
        for k in range(len(fns)):
            i = (k + r) % len(fns)
            fns[i]()
            t = time.perf_counter()
            fns[i]()
            times[i].append(time.perf_counter() - t)
    return [min(t) for t in times]


# ---------------------------------------------------------------- DataFlash
def pymavlink_loop(path):
    from pymavlink import mavutil

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        m = mavutil.mavlink_connection(str(path))
        n = 0
        while m.recv_match() is not None:
            n += 1
    return n


def pymavlink_values(path):
    from pymavlink import mavutil

    out = {}
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        m = mavutil.mavlink_connection(str(path))
        while (msg := m.recv_match()) is not None:
            name = msg.get_type()
            if name in ("FMT", "FMTU", "UNIT", "MULT"):
                continue
            inst = msg.fmt.instance_field
            key = name if inst is None else f"{name}[{getattr(msg, inst)}]"
            d = out.setdefault(key, {})
            for col in msg.fmt.columns:
                d.setdefault(col, []).append(getattr(msg, col))
    return out


def heliid_dataflash(path):
    from heliid.logs.readers.dataflash import read_dataflash

    raw = read_dataflash(path)
    return raw, dict(raw.streams)


def read_dataflash_cold(path):
    """read_dataflash with the layout cache (the _Format of each FMT record's bytes) emptied first."""
    from heliid.logs.readers import dataflash as D

    D._RAW_FORMAT_CACHE.clear()
    return D.read_dataflash(path)


def read_dataflash_cold_columns(path):
    raw = read_dataflash_cold(path)
    for key in raw.streams:
        raw.streams.columns(key)
    return raw


def check_dataflash_values(path):
    raw, frames = heliid_dataflash(path)
    ref = pymavlink_values(path)
    nvals = 0
    for key, fields in ref.items():
        if "TimeUS" not in fields and "TimeMS" not in fields:
            continue
        df = frames[key]
        for col, vals in fields.items():
            if vals and hasattr(vals[0], "typecode"):
                arr = np.array([list(v) for v in vals])
                ours = np.stack([df[f"{col}[{j}]"].to_numpy() for j in range(arr.shape[1])], axis=1)
                same = np.array_equal(ours, arr)
            elif vals and isinstance(vals[0], (str, bytes)):
                same = list(df[col]) == vals
            else:
                same = np.array_equal(df[col].to_numpy(np.float64), np.asarray(vals, np.float64), equal_nan=True)
            if not same:
                raise SystemExit(f"VALUES DIFFER: {path.name} {key}.{col}")
            nvals += len(vals)
    return nvals


def synthetic_dataflash(src: Path, copies: int, out: Path) -> Path:
    """The real log's records repeated ``copies`` times, TimeUS shifted so time keeps increasing."""
    from heliid.logs.readers import dataflash as D

    data = src.read_bytes()
    buf = np.frombuffer(data, np.uint8)
    ev = np.zeros((64, 2), np.int64)
    e, eu = np.empty(0, np.int64), np.empty(0, np.uint8)
    n = int(D._walk(buf, e, eu, e, ev)[0])
    pos, typ, ver = np.empty(n, np.int64), np.empty(n, np.uint8), np.empty(n, np.int64)
    D._walk(buf, pos, typ, ver, ev)
    raw = D.read_dataflash(src)
    timed = {int(t) for t in np.unique(typ)} - {0x80}
    # types whose first field is TimeUS (uint64 at payload offset 0)
    fmt_pos = pos[typ == 0x80]
    first_q = set()
    for p in fmt_pos.tolist():
        t, fmt, cols = data[p + 3], data[p + 9:p + 25].split(b"\0")[0], data[p + 25:p + 89].split(b"\0")[0]
        if fmt[:1] == b"Q" and cols.split(b",")[0] == b"TimeUS":
            first_q.add(t)
    shift_pos = pos[np.isin(typ, sorted(first_q & timed))] + 3
    header_end = int(pos[np.flatnonzero(~np.isin(typ, [0x80]))[0]])
    span_us = int((raw.streams["ATT"]["TimeUS"].iloc[-1] - raw.streams["ATT"]["TimeUS"].iloc[0]) + 1_000_000)
    body = np.frombuffer(data[header_end:], np.uint8)
    rel = shift_pos - header_end
    idx = rel[:, None] + np.arange(8)
    with open(out, "wb") as f:
        f.write(data[:header_end])
        for k in range(copies):
            chunk = body.copy()
            t = chunk[idx].view("<u8").reshape(-1) + np.uint64(k * span_us)
            chunk[idx] = t.view(np.uint8).reshape(-1, 8)
            f.write(chunk.tobytes())
    return out


# ---------------------------------------------------------------- ULog
def pyulog_parse(path):
    from pyulog import ULog

    with contextlib.redirect_stdout(io.StringIO()):
        return ULog(str(path))


def heliid_ulog_import(path, outdir):
    """read_ulog + profile mapping + canonical tables written as Parquet by heliid's own writer into a new
    folder (what an import costs: import_log writes new files into a fresh temporary folder; rewriting the
    same files in place would also time the file system's truncate-and-rewrite flush, up to ~4 ms a file)."""
    from heliid.logs.flight import write_table
    from heliid.logs.mapping import apply_profile, choose_profile
    from heliid.logs.readers.ulog import read_ulog

    raw = read_ulog(path)
    tables = apply_profile(raw, choose_profile(raw))
    folder = tempfile.mkdtemp(dir=outdir)
    for name, df in tables.items():
        write_table(df, os.path.join(folder, f"{name}.parquet"))
    return tables


def synthetic_ulog(src: Path, copies: int, out: Path) -> Path:
    """A real ULog's data section repeated ``copies`` times, back to back: every D message's ``timestamp`` and,
    where the topic has one, ``timestamp_sample`` shifted by the flight's span per copy (a continuous flight
    ``copies`` times as long). The span is that of the bulk of the timestamps (0.1 to 99.9 percentiles), so a
    single far-off stamp (px4_vtol_small's ``mission`` at 1194 s in a 7 s flight) does not spread the copies
    apart into a mostly empty log."""
    from pyulog import ULog

    from heliid.logs.readers import ulog as U

    data = src.read_bytes()
    buf = np.frombuffer(data, np.uint8)
    want = np.zeros(256, np.bool_)
    want[ord("D")] = True
    ev = np.zeros((64, 2), np.int64)
    stops = np.array([len(data)], np.int64)
    info = U._walk(buf, 16, stops, U._KNOWN_TYPES, want, np.empty(0, np.int64), ev)
    dpos = np.empty(int(info[8]), np.int64)
    U._walk(buf, 16, stops, U._KNOWN_TYPES, want, dpos, ev)
    body_start = int(dpos[0])  # definitions and the first subscriptions stay once, in front
    msg_id = buf[dpos + 3].astype(np.int64) | (buf[dpos + 4].astype(np.int64) << 8)
    ts = buf[(dpos[:, None] + 5 + np.arange(8))].copy().view("<u8").reshape(-1)
    lo, hi = np.percentile(ts[ts > 0].astype(np.float64), [0.1, 99.9])
    span = int(hi - lo) + 1_000_000
    # byte offset of timestamp_sample in each topic's payload: where the raw uint64 equals pyulog's values
    with contextlib.redirect_stdout(io.StringIO()):
        ulog = ULog(str(src))
    sample_off = {}
    for d in ulog.data_list:
        if "timestamp_sample" not in d.data:
            continue
        pos = dpos[msg_id == d.msg_id]
        want_vals = d.data["timestamp_sample"].astype(np.uint64)
        size = int(buf[pos[0]]) | (int(buf[pos[0] + 1]) << 8)
        for o in range(8, size - 2 - 8 + 1):
            vals = buf[(pos[:, None] + 5 + o + np.arange(8))].copy().view("<u8").reshape(-1)
            if vals.size == want_vals.size and np.array_equal(vals, want_vals):
                sample_off[d.msg_id] = o
                break
    body = np.frombuffer(data[body_start:], np.uint8)
    idx = [(dpos - body_start)[:, None] + 5 + np.arange(8)]
    for mid, o in sample_off.items():
        idx.append((dpos[msg_id == mid] - body_start)[:, None] + 5 + o + np.arange(8))
    idx = np.concatenate(idx)
    with open(out, "wb") as f:
        f.write(data[:body_start])
        for k in range(copies):
            chunk = body.copy()
            t = chunk[idx].view("<u8").reshape(-1)
            t = np.where(t > 0, t + np.uint64(k * span), t)
            chunk[idx] = t.view(np.uint8).reshape(-1, 8)
            f.write(chunk.tobytes())
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--scale", type=int, default=25, help="copies of the real log in the synthetic large logs")
    ap.add_argument("--only", choices=("dataflash", "ulog"), help="run one of the two parts")
    args = ap.parse_args()
    if not (REAL / "dataflash").is_dir() or not (REAL / "ulog").is_dir():
        print(f"real logs not found under {REAL}: nothing to measure")
        return 0
    tmp = Path(tempfile.mkdtemp(prefix="bench_logs_"))
    print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} (shared; timings pessimistic)")

    try:
        if args.only != "ulog":
            bench_dataflash(args, tmp)
        if args.only != "dataflash":
            bench_ulog(args, tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)  # the synthetic logs and the written tables
    return 0


def bench_dataflash(args, tmp: Path) -> None:
    print("\n== DataFlash: heliid numpy reader vs pymavlink recv_match loop (target >= 20x)")
    bins = sorted((REAL / "dataflash").glob("*.bin"))
    big = synthetic_dataflash(REAL / "dataflash" / "arduplane_manual.bin", args.scale, tmp / "big.bin")
    print(f"{'file':34s} {'MB':>6s} {'msgs':>8s} {'values':>9s} {'pymavlink s':>11s} {'heliid s':>9s} "
          f"{'ratio':>7s} {'cold s':>9s} {'ratio':>7s} {'cold+cols s':>11s} {'ratio':>7s} {'+frames s':>9s} "
          f"{'ratio':>7s}")
    df_ratios, df_ratios_cold, df_ratios_cols, df_ratios_frames = [], [], [], []
    for path in bins + [big]:
        heliid_dataflash(path)  # warm
        nvals = check_dataflash_values(path)
        nmsg = pymavlink_loop(path)
        from heliid.logs.readers.dataflash import read_dataflash

        t_ref, t_lazy, t_cold, t_cols, t_ours = interleaved_best_of(
            [lambda p=path: pymavlink_loop(p), lambda p=path: read_dataflash(p),
             lambda p=path: read_dataflash_cold(p), lambda p=path: read_dataflash_cold_columns(p),
             lambda p=path: heliid_dataflash(p)], max(1, args.repeat - 1) if path == big else args.repeat)
        df_ratios.append(t_ref / t_lazy)
        df_ratios_cold.append(t_ref / t_cold)
        df_ratios_cols.append(t_ref / t_cols)
        df_ratios_frames.append(t_ref / t_ours)
        name = path.name if path != big else f"synthetic {args.scale}x arduplane_manual"
        print(f"{name:34s} {path.stat().st_size / 1e6:6.2f} {nmsg:8d} {nvals:9d} {t_ref:11.4f} {t_lazy:9.4f} "
              f"{t_ref / t_lazy:6.1f}x {t_cold:9.4f} {t_ref / t_cold:6.1f}x {t_cols:11.4f} {t_ref / t_cols:6.1f}x "
              f"{t_ours:9.4f} {t_ref / t_ours:6.1f}x")
    print("values: every field of every stream equal to pymavlink's (checked before timing)")
    for label, r in (("records read", df_ratios), ("records read, cold layout cache", df_ratios_cold),
                     ("cold, + every stream's columns", df_ratios_cols), ("+ every DataFrame built", df_ratios_frames)):
        verdict = "MET" if min(r) >= 20 else "MISSED"
        print(f"DataFlash ratio ({label}): min {min(r):.1f}x, large file {r[-1]:.1f}x (target >= 20x on every "
              f"file: {verdict})")



def bench_ulog(args, tmp: Path) -> None:
    print("\n== ULog: full import (read + map + Parquet) vs pyulog bare parse (target <= 1.5x)")
    ulgs = sorted((REAL / "ulog").glob("*.ulg"))
    bigu = synthetic_ulog(REAL / "ulog" / "px4_vtol_small.ulg", args.scale, tmp / "big.ulg")
    from heliid.logs import import_log

    print(f"{'file':34s} {'MB':>6s} {'pyulog s':>9s} {'import s':>9s} {'ratio':>6s} {'import_log s':>12s} "
          f"{'ratio':>6s}")
    u_ratios = []
    for path in ulgs + [bigu]:
        out = tmp / f"pq_{path.stem}"
        out.mkdir(exist_ok=True)
        heliid_ulog_import(path, out)  # warm
        t_ref, t_imp = interleaved_best_of([lambda p=path: pyulog_parse(p),
                                            lambda p=path, o=out: heliid_ulog_import(p, o)], args.repeat)
        t_full = best_of(lambda p=path: import_log(p, tmp / f"flight_{p.stem}"), max(1, args.repeat - 1))
        u_ratios.append(t_imp / t_ref)
        name = path.name if path != bigu else f"synthetic {args.scale}x px4_vtol_small"
        print(f"{name:34s} {path.stat().st_size / 1e6:6.2f} {t_ref:9.4f} {t_imp:9.4f} {t_imp / t_ref:5.2f}x "
              f"{t_full:12.4f} {t_full / t_ref:5.2f}x")
    print(f"ULog ratio max {max(u_ratios):.2f}x (target <= 1.5x: {'MET' if max(u_ratios) <= 1.5 else 'MISSED'}; "
          f"large file {u_ratios[-1]:.2f}x)")


if __name__ == "__main__":
    sys.exit(main())
