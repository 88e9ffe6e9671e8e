"""``epds bench-day`` names the busiest nodes and their demand, the busiest first."""

from __future__ import annotations

import math

from epds.simulation.day_bench import BUSIEST_SHOWN, one_day


def test_a_day_reports_its_busiest_nodes_in_order():
    day = one_day("cbd36", 10, 40, 2000.0, "pad-aware-promised/oracle", 0)
    assert day["delivered"] == 40
    busiest = day["busiest_nodes"]
    assert 0 < len(busiest) <= BUSIEST_SHOWN
    assert busiest[0][0] == day["busiest_node"] and math.isclose(busiest[0][1], day["busiest_node_demand"])
    assert [d for _, d in busiest] == sorted((d for _, d in busiest), reverse=True)
