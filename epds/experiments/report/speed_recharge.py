"""Experiment 6: EPDS's reduction against A* over drone speeds and recharging times."""

from __future__ import annotations

import math

from epds.experiments.claims import HOLDS, UNSETTLED, Claim
from epds.experiments.report.markdown import column_cell, find_row, grid_table, percent
from epds.experiments.report.section import (against_paper, figure_lines, gain_claims, mean_of, reasons,
                                             reduction_estimate)

TITLE = "6. Drone speed and recharging time"


def section(config: dict, built: dict, settings: dict) -> list[str]:
    rows = built["rows"]
    grid = config["speed_recharge"]
    speeds, recharges = sorted(grid["speed_mps"]), sorted(grid["stop_recharge_s"])
    fixed_speed, fixed_recharge, corner = built["fixed_speed"], built["fixed_recharge"], built["corner"]
    paper = config["paper"]["long_distance_fast_recharge_reduction_pct"]
    lines = figure_lines(built, "speed_recharge", "Speed and recharging time", (
        f"EPDS, A* and Dijkstra on {grid['network']} with {grid['drones']} drones at every speed and full "
        "recharging time. EPDS's reduction of the average delivery time against A*, % (mean ± 95 %, paired "
        "by seed):"))

    def at(variant: str, speed: float, recharge: float) -> dict:
        return find_row(rows, speed_mps=speed, stop_recharge_s=recharge, variant=variant)

    def speed_name(speed: float) -> str:
        return f"{100 * speed:g} cm/s"

    lines += grid_table("speed \\ recharge per stop", speeds, recharges, speed_name, lambda r: f"{r:g} s",
                   lambda s, r: column_cell(at("epds", s, r), "reduction_vs_astar_pct"))
    slow, fast = (mean_of(rows, "reduction_vs_astar_pct", variant="epds", speed_mps=s)
                  for s in (speeds[0], speeds[-1]))
    quick_charge, slow_charge = (mean_of(rows, "reduction_vs_astar_pct", variant="epds", stop_recharge_s=r)
                                 for r in (recharges[0], recharges[-1]))
    epds, astar = at("epds", *corner), at("astar", *corner)
    cuts = {"along the speeds": ((speeds[0], fixed_recharge), (speeds[-1], fixed_recharge)),
            "along the recharging times": ((fixed_speed, recharges[0]), (fixed_speed, recharges[-1]))}
    along_speeds, along_recharges = cuts.values()
    claims = [
        Claim(f"Slower drones gain more (at a {fixed_recharge:g} s recharge per stop)",
              reduction_estimate(f"the reduction at {speed_name(speeds[0])}", at("epds", *along_speeds[0])), ">",
              reduction_estimate(f"that at {speed_name(speeds[-1])}", at("epds", *along_speeds[1]))),
        Claim(f"Faster recharging gains more (at {speed_name(fixed_speed)})",
              reduction_estimate(f"the reduction with a {recharges[0]:g} s recharge per stop",
                                 at("epds", *along_recharges[0])), ">",
              reduction_estimate(f"that with {recharges[-1]:g} s", at("epds", *along_recharges[1]))),
        *gain_claims("At the slowest speed with the fastest recharge EPDS is below A*",
                     reduction_estimate("EPDS's reduction against A* there", epds), paper)]
    lines += against_paper(
        "EPDS is superior to A* for long-distance services (slow drones), and does better as recharging gets "
        f"faster; for long distances and fast recharging it is about {paper:g} % below A*.",
        [f"averaged over the recharging times, EPDS is {percent(slow)} below A* at {speed_name(speeds[0])} and "
         f"{percent(fast)} at {speed_name(speeds[-1])}; averaged over the speeds, {percent(quick_charge)} with a "
         f"{recharges[0]:g} s recharge per stop and {percent(slow_charge)} with {recharges[-1]:g} s. At the slowest "
         f"speed with the fastest recharge: EPDS {column_cell(epds, 'delivery_s')} s, A* "
         f"{column_cell(astar, 'delivery_s')} s, a reduction of {column_cell(epds, 'reduction_vs_astar_pct')} % "
         f"(paper: about {paper:g} %)."], claims)

    def waits(points: tuple) -> list[list[float]]:
        return [[at(v, *point).get("ground_wait_s", math.nan) for point in points] for v in ("astar", "epds")]

    def waits_text(points: tuple) -> str:
        (a0, a1), (e0, e1) = waits(points)
        return f"A*'s drones wait {a0:.1f} s and {a1:.1f} s, EPDS's {e0:.1f} s and {e1:.1f} s"

    def trend(name: str, points: tuple, claim: Claim) -> str:
        """The reduction where A*'s drones wait longer on a cut, as far as the cut's claim settles it."""
        if claim.verdict == UNSETTLED:
            return f"{name} the reductions at the two ends are not told apart (above)"
        (first, second), _ = waits(points)
        larger = (claim.verdict == HOLDS) == (first > second)
        return f"{name} the reduction is {'larger' if larger else 'smaller'} where A*'s drones wait longer"

    trends = "; ".join(trend(name, points, claim) for (name, points), claim in zip(cuts.items(), claims))
    if trends.count("is larger") == len(cuts):
        trends = ("Along both the speeds and the recharging times the reduction is larger where A*'s drones wait "
                  "longer: it follows the waiting A* leaves")
    return lines + reasons(
        "Without prediction, a drone waiting for a pad is cleared only when the drone ahead lands; EPDS clears it "
        "during the flight ahead, which gains only where the stay ahead is shorter than the waiting drone's own "
        "flight (it then removes the flight less that stay from the wait), and nothing where the stay is longer, "
        "as the landing report still comes early enough (experiment 8 takes this apart). On the ground, "
        f"at {speed_name(speeds[0])} and "
        f"{speed_name(speeds[-1])} (recharge per stop {fixed_recharge:g} s), {waits_text(along_speeds)}; with a "
        f"{recharges[0]:g} s and a {recharges[-1]:g} s recharge per stop at {speed_name(fixed_speed)}, "
        f"{waits_text(along_recharges)}. {trends[0].upper()}{trends[1:]}.",
        f"The paper does not state the number of drones or the network behind its {paper:g} %; here "
        f"{grid['drones']} drones share {grid['network']} (experiment 4 shows how the reduction changes with the "
        "number of drones).")
