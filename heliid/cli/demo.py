"""`heliid demo` (placeholder until its stage lands)."""

from heliid.cli._common import placeholder_command

demo = placeholder_command("demo")
