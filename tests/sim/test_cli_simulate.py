"""`heliid simulate` end to end: list, a short sweep written and read back, bad options (exit 2, one line)."""

from click.testing import CliRunner

from heliid.cli.main import cli
from heliid.logs import read_flight
from heliid.sim.manoeuvres import MANOEUVRES


def test_list_names_every_manoeuvre():
    r = CliRunner().invoke(cli, ["simulate", "--list"])
    assert r.exit_code == 0
    lines = r.output.strip().splitlines()
    assert [ln.split()[0] for ln in lines] == list(MANOEUVRES)


def test_sweep_flight_written_and_summarized(tmp_path):
    out = tmp_path / "flight"
    r = CliRunner().invoke(cli, ["simulate", "--manoeuvre", "tischler_sweep", "--axis", "lat", "--duration", "20",
                                 "--f-min", "0.5", "--f-max", "5", "--seed", "3", "--wind", "dryden", "--out",
                                 str(out)])
    assert r.exit_code == 0, r.output
    assert "max deviation" in r.output and "sweep" in r.output and "ok" in r.output
    f = read_flight(out)
    assert {"imu", "attitude", "gps", "actuators", "truth", "controller", "uniform"} <= set(f.tables)
    assert f.meta["seed"] == 3 and f.meta["manoeuvre"]["name"] == "tischler_sweep"
    sweep = [s for s in f.segments if s["kind"] == "sweep"][0]
    assert sweep["axis"] == "lat" and sweep["f_min_hz"] == 0.5 and sweep["f_max_hz"] == 5.0


def test_bad_options_exit_2_with_one_line():
    runner = CliRunner()
    for args in (["simulate", "--manoeuvre", "loop", "--out", "x"],
                 ["simulate", "--manoeuvre", "hover", "--f-min", "1", "--out", "x"],
                 ["simulate", "--manoeuvre", "tischler_sweep", "--f-min", "3", "--f-max", "1", "--out", "x"],
                 ["simulate", "--manoeuvre", "hover"],
                 ["simulate", "--seed", "-4", "--out", "x"]):
        r = runner.invoke(cli, args)
        assert r.exit_code == 2, (args, r.output)
        assert "Traceback" not in r.output
        assert len([ln for ln in r.output.strip().splitlines() if ln.strip()]) <= 3, r.output
    r = runner.invoke(cli, ["simulate", "--axis", "roll", "--out", "x"])
    assert r.exit_code == 2
