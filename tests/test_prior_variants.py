"""The data-prior variant benchmark (benchmarks/peers/prior_variants.py): variant parsing, one real run per
variant setting, and the table (no peer library needed)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.peers.prior_variants import _task, parse_variant, table  # noqa: E402


def test_parse_variant() -> None:
    assert parse_variant("base") == {}
    assert parse_variant("kernel=se+err=1") == {"kernel": "se", "err": "1"}
    with pytest.raises(SystemExit, match="bad variant item 'lengthscale=2'"):
        parse_variant("lengthscale=2")


def test_a_variant_changes_the_run_and_the_table_shows_it(tmp_path: Path) -> None:
    base = _task(("base", "forrester", 0, str(tmp_path)))
    other = _task(("kernel=se+err=1", "forrester", 0, str(tmp_path)))
    assert base["error"] is None and other["error"] is None
    assert base["regret"] is not None and base["regret"] >= 0.0
    assert other["regret"] != base["regret"]  # the variant reached the model
    text = table([base, other])
    assert "| `base` | 1 |" in text and "| `kernel=se+err=1` | 1 |" in text
    assert f"{base['regret']:.3g}" in text
    assert not list(tmp_path.glob("*.db"))  # the studies are removed
    again = _task(("base", "forrester", 0, str(tmp_path)))  # the same process: the constants are reset
    assert again["regret"] == base["regret"]
