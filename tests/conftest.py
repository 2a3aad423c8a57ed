"""Fixtures every test group may take."""

import pytest

from tests.lib.runs import SCENARIOS


@pytest.fixture
def paper():
    from protocol.scenario import load

    return load(SCENARIOS / "paper.toml")
