"""Shared fixtures for the logs tests."""

from __future__ import annotations

import pytest
from logs_synth import make_tables


@pytest.fixture
def tables():
    return make_tables()
