"""The sample-efficiency figure: the step curves and their quantiles against a hand computation, the PNG."""

from __future__ import annotations

import numpy as np
import pytest

from mfgait.bench.efficiency_plot import method_bands, plot_efficiency, regret_curve
from mfgait.errors import ConfigError


def _run(method: str, points: list[tuple[float, float | None]]) -> dict:
    return {"method": method, "error": None, "trace": [{"cost": c, "regret": r} for c, r in points]}


def test_regret_curve_is_the_last_recommendation_at_each_cost() -> None:
    grid = np.array([0.0, 1.0, 2.5, 3.0, 10.0])
    c = regret_curve(_run("a", [(1.0, None), (3.0, 2.0), (6.0, 0.5)])["trace"], grid)
    assert np.isnan(c[0]) and np.isnan(c[1]) and np.isnan(c[2])
    assert c[3] == 2.0 and c[4] == 0.5


def test_bands_are_the_seed_quartiles() -> None:
    runs = [_run("m", [(1.0, v), (2.0, v / 10)]) for v in (1.0, 2.0, 3.0, 4.0, 5.0)]
    runs.append({"method": "m", "error": "LinAlgError", "trace": [{"cost": 1.0, "regret": 99.0}]})  # left out
    b = method_bands(runs, 2.0, n_grid=3)["m"]  # grid 0, 1, 2
    assert b["n"] == 5 and np.isnan(b["median"][0])
    assert b["median"][1] == 3.0 and b["q25"][1] == 2.0 and b["q75"][1] == 4.0
    assert b["median"][2] == pytest.approx(0.3)


def test_plot_writes_a_png(tmp_path) -> None:
    runs = [_run("mfes", [(2.0, 1.0), (5.0, 0.01)]), _run("es", [(3.0, 2.0), (6.0, 0.0)])]
    out = plot_efficiency({"p1": (runs, 6.0), "p2": (runs, 6.0)}, tmp_path / "f" / "eff.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ConfigError, match="no runs"):
        plot_efficiency({}, tmp_path / "x.png")


def test_bench_command_plot(tmp_path) -> None:
    from mfgait.cli import main

    out = tmp_path / "eff.png"
    assert main(["bench", "--problem", "forrester", "--methods", "random", "--seeds", "2", "--budget", "8",
                 "--quiet", "--plot", str(out)]) == 0
    assert out.stat().st_size > 1000
