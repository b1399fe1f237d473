"""`heliid identify --method freq` end to end on a short simulated sweep flight; bad inputs exit 2 with one line."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from heliid.cli.main import cli
from heliid.ident import load_model
from heliid.logs import write_flight


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    from heliid.model import HelicopterParams
    from heliid.sim import simulate
    from heliid.sim.manoeuvres import hover, tischler_sweep

    p = HelicopterParams.paper()
    root = tmp_path_factory.mktemp("flights")
    res = simulate(p, tischler_sweep(axis="all", f_min_hz=0.2, f_max_hz=5.0, duration_s=30.0), seed=4, dt=2.5e-3)
    assert not res.failed
    sweep = write_flight(res.to_flight(), root / "sweep")
    calm = simulate(p, hover(duration_s=20.0), seed=5, dt=2.5e-3)
    assert not calm.failed
    fl = calm.to_flight()
    fl.segments = [s for s in fl.segments if s.get("kind") != "sweep"]
    return sweep, write_flight(fl, root / "hover")


def test_identify_writes_model_tables_and_figures(flights, tmp_path):
    sweep, _ = flights
    out, figs = tmp_path / "MODEL.json", tmp_path / "figs"
    r = CliRunner().invoke(cli, ["identify", str(sweep), "--method", "freq", "--structure", "paper9",
                                 "--out", str(out), "--plots", str(figs)])
    assert r.exit_code == 0, r.output
    m = load_model(out)
    assert m.structure == "paper9" and m.source == "identified"
    assert np.all(np.isfinite(m.A)) and m.A.shape == (len(m.states), len(m.states))
    # the printed tables carry every parameter and every fitted pair's J
    for p in m.parameters:
        assert p["name"] in r.output
    J = m.extra["fit"]["cost"]
    assert J and all(k in r.output for k in J) and "J_ave" in r.output
    prov = m.extra["provenance"]
    # why the fit ranges start where they do: paper9's validity floors (no u, v) are printed per fitted pair
    out_flat = " ".join(r.output.split())
    valid = prov["settings"]["structure_valid_from_rad_s"]
    assert "stays within" in out_flat and f"p/delta_lat {valid['p/delta_lat']:.2f}" in out_flat
    assert prov["flights"] == [str(sweep.resolve())]
    assert prov["settings"]["frf_estimator"] == "instrument"  # the simulator logs the excitation: auto takes it
    assert [s["axis"] for s in prov["segments"]] == ["lat", "lon", "ped", "col"]
    pngs = sorted(f.name for f in figs.iterdir())
    assert "parameters.png" in pngs
    assert {f"bode_{k.replace('/', '_')}.png" for k in J} <= set(pngs)
    assert all((figs / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for f in pngs)
    json.loads(out.read_text())  # plain JSON


def _one_line_error(r, *words):
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output
    lines = [ln for ln in r.output.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, r.output
    assert lines[0].startswith("error:")
    for w in words:
        assert w in lines[0], (w, lines[0])


def test_missing_flight(tmp_path):
    missing = tmp_path / "nope"
    r = CliRunner().invoke(cli, ["identify", str(missing), "--out", str(tmp_path / "m.json")])
    _one_line_error(r, str(missing), "not a flight folder")
    assert not (tmp_path / "m.json").exists()


def test_flight_without_sweeps(flights, tmp_path):
    _, calm = flights
    r = CliRunner().invoke(cli, ["identify", str(calm), "--out", str(tmp_path / "m.json")])
    _one_line_error(r, "no sweep segments", str(calm.resolve()))
    assert not (tmp_path / "m.json").exists()


def test_unknown_structure(flights, tmp_path):
    sweep, _ = flights
    r = CliRunner().invoke(cli, ["identify", str(sweep), "--structure", "paper7", "--out", str(tmp_path / "m.json")])
    _one_line_error(r, "paper7", "paper9", "hover")


def test_estimator_option_reaches_the_model(flights, tmp_path):
    sweep, _ = flights
    out = tmp_path / "MODEL.json"
    r = CliRunner().invoke(cli, ["identify", str(sweep), "--estimator", "H1", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert load_model(out).extra["provenance"]["settings"]["frf_estimator"] == "H1"


@pytest.mark.parametrize("args, words", [(["--method", "time", "--estimator", "H1"], ["--estimator", "freq"]),
                                         (["--window", "1.0"], ["--window", "time"])])
def test_options_of_another_method_are_one_line_errors(flights, tmp_path, args, words):
    sweep, _ = flights
    r = CliRunner().invoke(cli, ["identify", str(sweep), *args, "--out", str(tmp_path / "m.json")])
    _one_line_error(r, *words)
    assert not (tmp_path / "m.json").exists()


def test_time_window_segments_on_a_flight_without_markers(flights, tmp_path):
    """Real logs rarely mark their sweeps: --segments AXIS@T0-T1 names them by time (here the sweep flight
    with its markers removed, windows at the former markers). A window past a flight's end is a one-line
    error naming the flight, before any work."""
    from heliid.logs import read_flight

    sweep, calm = flights
    fl = read_flight(sweep)
    marked = [s for s in fl.segments if s.get("kind") == "sweep"]
    fl.segments = [s for s in fl.segments if s.get("kind") != "sweep"]
    bare = write_flight(fl, tmp_path / "bare")
    windows = ",".join(f"{s['axis']}@{s['t_start']!r}-{s['t_end']!r}@{s['f_min_hz']!r}-{s['f_max_hz']!r}Hz"
                       for s in marked)
    out, ref = tmp_path / "MODEL.json", tmp_path / "REF.json"
    r = CliRunner().invoke(cli, ["identify", str(bare), "--segments", windows, "--out", str(out)])
    assert r.exit_code == 0, r.output
    m = load_model(out)
    segs = m.extra["provenance"]["segments"]
    assert [s["axis"] for s in segs] == [s["axis"] for s in marked] and not any(s["detected"] for s in segs)
    # windows and bands at the former markers: the same records, floors and fit as the marked flight's
    assert CliRunner().invoke(cli, ["identify", str(sweep), "--out", str(ref)]).exit_code == 0
    vals = {p["name"]: p["value"] for p in m.parameters}
    for p in load_model(ref).parameters:
        assert vals[p["name"]] == pytest.approx(p["value"], rel=1e-9, abs=1e-12), p["name"]
    r = CliRunner().invoke(cli, ["identify", str(calm), "--segments", "lat@1-9999", "--out", str(tmp_path / "x.json")])
    _one_line_error(r, str(calm.resolve()), "lat@1-9999", "outside the flight's time span")
    assert not (tmp_path / "x.json").exists()
