"""Flight logs: the flight folder, the canonical schema, the onboard format, readers, mapping, resampling,
quality checks, import and MCAP export. See docs/logs.md.
"""

from heliid.logs.export import export_mcap
from heliid.logs.flight import Flight, read_flight, write_flight
from heliid.logs.importer import build_flight, import_log, import_logs
from heliid.logs.mapping import apply_profile, choose_profile
from heliid.logs.onboard import OnboardLog, read_onboard, write_onboard
from heliid.logs.quality import check_quality
from heliid.logs.raw import RawLog
from heliid.logs.readers import READERS, detect_format, read_log
from heliid.logs.resample import make_uniform
from heliid.logs.schema import channels, list_profiles, load_profile
from heliid.logs.segments import detect_sweeps, marker_segments

__all__ = [
    "Flight",
    "read_flight",
    "write_flight",
    "RawLog",
    "READERS",
    "detect_format",
    "read_log",
    "OnboardLog",
    "read_onboard",
    "write_onboard",
    "import_log",
    "import_logs",
    "build_flight",
    "make_uniform",
    "apply_profile",
    "choose_profile",
    "check_quality",
    "detect_sweeps",
    "marker_segments",
    "channels",
    "list_profiles",
    "load_profile",
    "export_mcap",
]
