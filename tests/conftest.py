import json
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

REFERENCE = Path(__file__).parent / "reference"


@pytest.fixture(scope="session")
def seed001():
    """Numbers printed in seed 001, with their sources."""
    return json.loads((REFERENCE / "seed001.json").read_text(encoding="utf-8"))
