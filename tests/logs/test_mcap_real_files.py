"""Real MCAP files from other projects (../shared/data/real-logs/mcap, see SOURCES.md): all import, the
values agree with mcap + mcap-ros2-support's own decoding, and the bad-schema file loses only that channel."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from heliid.errors import DataLossWarning
from heliid.logs import import_log, read_flight, read_log

REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real-logs" / "mcap"
FILES = sorted(REAL.glob("*.mcap")) if REAL.is_dir() else []
pytestmark = pytest.mark.skipif(not FILES, reason=f"real MCAP logs not present at {REAL}")


def _reference(path: Path, topics: list[str] | None = None) -> dict[str, list]:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list] = {}
    with open(path, "rb") as f:
        for _, channel, msg, dec in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
            topics=topics, log_time_order=False
        ):
            out.setdefault(channel.topic, []).append((msg.log_time, dec))
    return out


@pytest.mark.parametrize("path", FILES, ids=[p.name for p in FILES])
def test_every_real_mcap_imports(tmp_path, path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DataLossWarning)
        flight = import_log(path, tmp_path / "flight")
    back = read_flight(tmp_path / "flight")
    assert back.tables and set(back.tables) == set(flight.tables)
    assert back.meta["source"]["name"] == path.name and back.meta["format"] == "mcap"


def test_float64_values_match_the_reference_decoder():
    path = REAL / "ros2_float64_50k.mcap"
    raw = read_log(path)
    ref = _reference(path)["/bulk/data"]
    got = raw.streams["bulk/data"]
    assert len(got) == len(ref) == 50000
    # bit for bit (this file's payloads are random bytes: NaNs included)
    assert got["data"].to_numpy().tobytes() == np.array([d.data for _, d in ref], dtype=np.float64).tobytes()
    assert np.array_equal(got["log_time"].to_numpy(), np.array([t for t, _ in ref]) * 1e-9)


def test_rosout_becomes_log_messages():
    raw = read_log(REAL / "ros2_talker.mcap")
    ref = _reference(REAL / "ros2_talker.mcap")["/rosout"]
    assert [m["text"] for m in raw.messages] == [d.msg for _, d in ref]
    assert raw.meta["stream_types"]["topic"] == "std_msgs/msg/String"


def test_bad_schema_gives_a_channel_warning_and_reads_the_rest():
    path = REAL / "ros2_bad_schema.mcap"
    with pytest.warns(DataLossWarning, match=r"channel '/bad/data': schema 'broken_msgs/Garbage' cannot be parsed"):
        raw = read_log(path)
    ref = _reference(path, ["/good/data"])["/good/data"]  # mcap itself crashes on /bad/data
    assert "bad/data" not in raw.streams
    assert raw.streams["good/data"]["data"].tolist() == [d.data for _, d in ref] and len(ref) > 0
