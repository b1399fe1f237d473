"""The README quickstart, CI and the generated docs agree with the code."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _code_blocks(text: str) -> list[str]:
    return [b.strip() for b in re.findall(r"```[^\n]*\n(.*?)```", text, flags=re.S)]


def test_readme_starts_with_two_one_line_commands():
    blocks = _code_blocks((ROOT / "README.md").read_text())
    assert len(blocks) >= 2
    assert all("\n" not in b for b in blocks[:2]), blocks[:2]
    assert "heliid demo" in blocks[0]
    assert "pytest" in blocks[1]


def test_ci_runs_exactly_the_readme_test_command():
    test_cmd = _code_blocks((ROOT / "README.md").read_text())[1]
    ci_lines = [ln.strip() for ln in (ROOT / ".ci/run").read_text().splitlines()]
    assert test_cmd in ci_lines


def test_cli_reference_is_current():
    from heliid.cli.reference import render

    committed = (ROOT / "docs/cli.md").read_text()
    assert committed == render(), "docs/cli.md is stale: run python -m heliid.cli.reference > docs/cli.md"


def test_cli_reference_does_not_depend_on_how_commands_ran_before():
    """Commands invoked on their own (as some tests do) still render with -h: the reference is stable."""
    import importlib

    from click.testing import CliRunner

    from heliid.cli.main import COMMANDS
    from heliid.cli.reference import render

    for target in COMMANDS.values():
        module, attr = target.split(":")
        cmd = getattr(importlib.import_module(module), attr)
        result = CliRunner().invoke(cmd, ["--help"])
        assert result.exit_code == 0 and "-h, --help" in result.output, target
    assert (ROOT / "docs/cli.md").read_text() == render()
