"""`heliid report` (placeholder until its stage lands)."""

from heliid.cli._common import placeholder_command

report = placeholder_command("report")
