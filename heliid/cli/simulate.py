"""`heliid simulate` (placeholder until its stage lands)."""

from heliid.cli._common import placeholder_command

simulate = placeholder_command("simulate")
