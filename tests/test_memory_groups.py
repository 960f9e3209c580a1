"""The memory check counts a grid task's whole network group: one node stage and every
fusion center sharing it (thousands of capacities or UCB constants on one network)."""

import pytest

from crnsim import ConfigError, Scenario
from crnsim.experiments import Grid, run_grid
from crnsim.experiments.runner import check_grid_memory
from crnsim.limits import estimate_bytes, member_bytes


def test_a_group_of_many_fusion_centers_is_refused_up_front(monkeypatch):
    base = Scenario(n_cpi=2000)
    # 3,000 capacities of one network: one task of 3,000 fusion centers (paper scenario).
    many = Grid(base, [{"capacity": c} for c in range(1, 3001)], ["aoi"], 1, 0)
    one = estimate_bytes(base)
    assert one + 2999 * member_bytes(base) > 3000 * 0.3 * 2**20  # ~1 MiB per member at least
    monkeypatch.setattr("crnsim.limits.available_memory", lambda: int(8 * one))
    check_grid_memory(Grid(base, [{"capacity": 2}], ["aoi"], 1, 0), 1)  # one point fits
    with pytest.raises(ConfigError, match=r"a grid task .* 3000 fusion centers"):
        check_grid_memory(many, 1)
    with pytest.raises(ConfigError, match="3000 fusion centers"):
        run_grid(many, workers=1, progress=False)


def test_many_policies_on_one_network_count_too(monkeypatch):
    base = Scenario(n_cpi=2000)
    grid = Grid(base, [{}], [f"ucb:c={k / 1000}" for k in range(2000)], 1, 0)
    monkeypatch.setattr("crnsim.limits.available_memory", lambda: int(8 * estimate_bytes(base)))
    with pytest.raises(ConfigError, match="2000 fusion centers"):
        check_grid_memory(grid, 1)
