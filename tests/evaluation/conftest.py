"""Small campaigns: missions of a few robots and tasks, so a real cluster runs them quickly."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml

SMALL_SAR = {"robots": 3, "sites": 1, "obstacles": 3, "gather": False}
SMALL_WAREHOUSE = {"robots": 3, "orders": 2, "scans": 1, "pair_share": 0.0, "aisles": 2}


def campaign_doc(**update: Any) -> dict[str, Any]:
    doc: dict[str, Any] = {
        "name": "small", "seed": 5, "missions": 2,
        "families": [{"family": "search_rescue", "params": SMALL_SAR},
                     {"family": "warehouse", "params": SMALL_WAREHOUSE}],
        "policies": [{"allocation": "exact", "rates": "networks", "tables": "expert"},
                     {"allocation": "exact", "rates": "cost"}]}
    doc.update(update)
    return doc


def write_campaign(folder: Path, **update: Any) -> Path:
    path = folder / "campaign.yaml"
    path.write_text(yaml.safe_dump(campaign_doc(**update), sort_keys=False))
    return path


@pytest.fixture
def small_campaign(tmp_path: Path) -> Path:
    return write_campaign(tmp_path)
