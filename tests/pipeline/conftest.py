"""Fixtures of the end-to-end pipeline tests (real worker processes: tests/conftest.py)."""

from __future__ import annotations

import pytest


@pytest.fixture
def media(settings):
    """The workers read the files this process stores: both use the test MEDIA_ROOT."""
    return settings.MEDIA_ROOT
