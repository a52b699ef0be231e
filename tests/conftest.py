"""Shared fixtures: one simulated cell per test (building one takes about 0.1 s)."""

import pytest


@pytest.fixture
def cell():
    from jigsawbot.sim import build_cell

    c = build_cell(seed=0)
    yield c
    c.close()
