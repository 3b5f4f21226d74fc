"""Shared fixtures: the default anatomy is built once per session."""

from __future__ import annotations

import pytest

import shoulder_drake as sd


@pytest.fixture(scope="session")
def anatomy() -> sd.Anatomy:
    return sd.load_anatomy()
