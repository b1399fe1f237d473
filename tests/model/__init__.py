"""Tests of heliid.model (a package, so test-file names cannot clash with other stages)."""
