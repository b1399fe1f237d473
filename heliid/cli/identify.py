"""`heliid identify` (placeholder until its stage lands)."""

from heliid.cli._common import placeholder_command

identify = placeholder_command("identify")
