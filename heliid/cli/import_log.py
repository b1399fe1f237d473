"""`heliid import-log` (placeholder until its stage lands)."""

from heliid.cli._common import placeholder_command

import_log = placeholder_command("import-log")
