"""Fixtures shared by several test files."""
from __future__ import annotations

from pathlib import Path

import pytest

SCEN = Path(__file__).resolve().parents[1] / "scenarios"


@pytest.fixture(scope="session")
def small(tmp_path_factory):
    """en50318_300 shortened to 3 spans on 1 m elements: a 2.2 s passage in about a second."""
    text = (SCEN / "en50318_300.toml").read_text()
    for old, new in (("n_spans = 10 ", "n_spans = 3 "), ("element_length = 0.35 ", "element_length = 1.0 "),
                     ('name = "en50318_300"', 'name = "small3"')):
        assert old in text
        text = text.replace(old, new)
    p = tmp_path_factory.mktemp("scen") / "small3.toml"
    p.write_text(text)
    return p
