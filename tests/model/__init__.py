"""Tests of heliid.model (a package so that test-file names cannot clash with other stages\x27)."""
