"""`heliid export-mcap` (placeholder until its stage lands)."""

from heliid.cli._common import placeholder_command

export_mcap = placeholder_command("export-mcap")
