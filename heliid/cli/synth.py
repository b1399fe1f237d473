"""`heliid synth` (placeholder until its stage lands)."""

from heliid.cli._common import placeholder_command

synth = placeholder_command("synth")
