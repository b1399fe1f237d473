"""Onboard-log benchmark: read speed (target >= 300 MB/s) and peak memory of importing a ~1 GB log
(target <= about 2x the resulting tables). Prints its figures and ratios to baselines measured in the same run.

    python benchmarks/bench_logs_onboard.py [--size-gb 1.0] [--repeat 3] [--tmp DIR]

The log is generated in a temporary folder (deleted at the end). Each measurement runs in a fresh child
process, so one measurement's memory never counts in another's peak. Baselines: ``np.fromfile`` of the
same file (reading the bytes into memory, no decoding) for speed; the in-memory size of the tables the
read/import produces for memory. Peak memory is the child's peak resident set size above its resident size
just before the measured call; the memory-mapped input's pages count in it while they are resident.
The machine is shared: timings are pessimistic, so the best of ``--repeat`` runs is reported with the median.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

GENERATE = """
import numpy as np, pandas as pd, sys
from heliid.logs import write_onboard
size_gb, path = float(sys.argv[1]), sys.argv[2]
bytes_per_s = 1000 * 56 + 500 * 32 + 200 * 40 + 10 * 56 + 10 * 10  # imu, attitude, actuators, gps, status
duration = size_gb * 1e9 / bytes_per_s
rng = np.random.default_rng(0)
def table(rate, names, kind="f8"):
    n = int(duration * rate)
    t = np.arange(n) / rate
    cols = {"time": t}
    for k, c in enumerate(names):
        cols[c] = (np.sin(t * (0.3 + 0.1 * k)) + 0.01 * rng.standard_normal(n)).astype(kind)
    return pd.DataFrame(cols)
tables = {"imu": table(1000, ["p", "q", "r", "ax", "ay", "az"]),
          "attitude": table(500, ["phi", "theta", "psi"]),
          "actuators": table(200, ["delta_lat", "delta_lon", "delta_ped", "delta_col"]),
          "gps": table(10, ["pos_n", "pos_e", "pos_d", "vel_n", "vel_e", "vel_d"])}
n = len(tables["gps"])
tables["status"] = pd.DataFrame({"time": tables["gps"]["time"], "flight_mode": np.full(n, 3, np.int16)})
write_onboard(tables, path, vehicle="bench", params={"duration_s": duration})
print(duration)
"""

READ_SPEED = """
import json, os, sys, time, numpy as np
from heliid.logs import read_onboard
path, repeat = sys.argv[1], int(sys.argv[2])
size = os.path.getsize(path)
t_read, t_raw, c_read, c_raw = [], [], [], []
for _ in range(repeat):
    c0, t0 = time.process_time(), time.perf_counter(); raw = np.fromfile(path, dtype=np.uint8)
    t_raw.append(time.perf_counter() - t0); c_raw.append(time.process_time() - c0); del raw
    c0, t0 = time.process_time(), time.perf_counter(); log = read_onboard(path)
    t_read.append(time.perf_counter() - t0); c_read.append(time.process_time() - c0)
    rows = sum(len(df) for df in log.tables.values()); del log
print(json.dumps({"size": size, "read_s": t_read, "raw_s": t_raw, "read_cpu_s": c_read, "raw_cpu_s": c_raw,
                  "rows": rows}))
"""

MEMORY = """
import json, resource, sys, tempfile, os, shutil
import numpy as np, pandas as pd, pyarrow
from heliid.logs import import_log, read_onboard
def rss_kb():
    with open("/proc/self/status") as f:
        return next(int(l.split()[1]) for l in f if l.startswith("VmRSS"))
what, path, out = sys.argv[1], sys.argv[2], sys.argv[3]
before = rss_kb()
if what == "read":
    tables = read_onboard(path).tables
else:
    tables = import_log(path, out).tables
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
size = {k: int(v.memory_usage(index=False, deep=True).sum()) for k, v in tables.items()}
print(json.dumps({"before_kb": before, "peak_kb": peak, "tables_bytes": size}))
"""


def _child(code: str, *args: str) -> str:
    res = subprocess.run([sys.executable, "-c", textwrap.dedent(code), *args], capture_output=True, text=True)
    if res.returncode:
        raise SystemExit(f"benchmark child failed:\n{res.stderr}")
    return res.stdout.strip().splitlines()[-1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size-gb", type=float, default=1.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--tmp", default=None, help="folder for the generated log (default: system temp)")
    ap.add_argument("--no-memory", action="store_true", help="skip the memory measurements (read speed only)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="heliid-bench-", dir=args.tmp) as d:
        log = Path(d) / "big.hlog"
        duration = float(_child(GENERATE, str(args.size_gb), str(log)))
        size = log.stat().st_size
        print(
            f"generated onboard log: {size / 1e9:.3f} GB, {duration / 3600:.2f} h of flight "
            f"(imu 1 kHz, attitude 500 Hz, actuators 200 Hz, gps + status 10 Hz)"
        )

        r = json.loads(_child(READ_SPEED, str(log), str(args.repeat)))
        best, med = min(r["read_s"]), sorted(r["read_s"])[len(r["read_s"]) // 2]
        raw_best = min(r["raw_s"])
        verdict = "met" if size / best >= 300e6 else "MISSED"
        print(
            f"read_onboard: best {size / best / 1e6:.0f} MB/s ({best:.2f} s), median {size / med / 1e6:.0f} MB/s, "
            f"{r['rows'] / best / 1e6:.1f} M rows/s  [target >= 300 MB/s: {verdict}]"
        )
        cpu, raw_cpu = min(r["read_cpu_s"]), min(r["raw_cpu_s"])
        print(
            f"  CPU time (user+sys of the reader, robust to a shared machine): {size / cpu / 1e6:.0f} MB/s per CPU "
            f"second; np.fromfile {size / raw_cpu / 1e6:.0f} MB/s per CPU second"
        )
        print(
            f"baseline np.fromfile (bytes only, no decoding): best {size / raw_best / 1e6:.0f} MB/s; "
            f"read_onboard / fromfile time ratio {best / raw_best:.2f}"
        )

        for what in () if args.no_memory else ("read", "import"):
            m = json.loads(_child(MEMORY, what, str(log), str(Path(d) / "flight")))
            tables = sum(m["tables_bytes"].values())
            peak = (m["peak_kb"] - m["before_kb"]) * 1024
            label = "read_onboard" if what == "read" else "import_log (read, map, uniform, quality, Parquet)"
            print(
                f"{label}: peak memory {peak / 1e9:.2f} GB above start for {tables / 1e9:.2f} GB of resulting tables "
                f"({', '.join(f'{k} {v / 1e9:.2f}' for k, v in m['tables_bytes'].items())} GB): "
                f"ratio {peak / tables:.2f}  [target <= ~2: {'met' if peak / tables <= 2.2 else 'MISSED'}]"
            )
            if what == "import":
                flight = Path(d) / "flight"
                on_disk = sum(p.stat().st_size for p in flight.iterdir())
                print(f"flight folder on disk: {on_disk / 1e9:.2f} GB")


if __name__ == "__main__":
    main()
