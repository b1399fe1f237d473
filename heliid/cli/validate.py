"""`heliid validate` (placeholder until its stage lands)."""

from heliid.cli._common import placeholder_command

validate = placeholder_command("validate")
