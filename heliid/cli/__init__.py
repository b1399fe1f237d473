"""The heliid command line: a thin shell over the library's public functions (see heliid.cli.main)."""
