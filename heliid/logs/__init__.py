"""Flight logs: the flight folder, the canonical schema, the onboard format, readers, mapping, resampling,
quality checks, import and MCAP export. See docs/logs.md.
"""

from heliid.logs.flight import Flight, read_flight, write_flight
from heliid.logs.onboard import OnboardLog, read_onboard, write_onboard
from heliid.logs.raw import RawLog
from heliid.logs.readers import READERS, detect_format, read_log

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
]
