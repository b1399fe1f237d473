"""heliid's log schema as package data: ``channels.json`` (canonical channels), ``onboard-format.md``
(the SD-card log format spec) and ``profiles/*.json`` (source -> canonical mappings).

Load it through :mod:`heliid.logs.schema`, not by path.
"""
