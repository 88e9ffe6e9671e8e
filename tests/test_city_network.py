"""City-sized skyways: the generator's city, skyway files read back exactly, every bad file refused,
the planners unchanged on a loaded copy, and the planning benchmark."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import networkx as nx
import pytest

from epds.network import load_city_settings, read_skyway, skyway_geometry, write_skyway
from epds.cli import main as epds_main
from epds.core.errors import ConfigError
from epds.core.limits import MAX_NODES
from epds.core.paths import resolve
from epds.network import build_network, cosine_similarity, load_measurements, parse_network_name
from epds.planning import Problem, better, planner, walk_back
from epds.planning.latency_bench import run_planning_bench
from epds.simulation import load_settings

DATASET = "data/sample_dataset"
PLANNERS = ("astar", "dijkstra", "epds", "bellman-ford")


@pytest.fixture(scope="module")
def settings():
    return load_settings()


@pytest.fixture(scope="module")
def measurements(settings):
    return load_measurements(DATASET, settings.drone)


@pytest.fixture(scope="module")
def city(settings):
    return load_city_settings(resolve(settings.network.city))


@pytest.fixture(scope="module")
def city200(settings, measurements):
    return build_network("city:200:3", settings.drone, measurements, settings.network)


def _net(spec, settings, measurements, network_settings=None):
    return build_network(spec, settings.drone, measurements, network_settings or settings.network)


def _edges(network):
    return [(u, v, data) for u, v, data in network.graph.edges(data=True)]


def _pairs(network, count=25):
    nodes = network.nodes
    return [(nodes[(7 * k) % len(nodes)], nodes[(13 * k + 5) % len(nodes)]) for k in range(count)
            if nodes[(7 * k) % len(nodes)] != nodes[(13 * k + 5) % len(nodes)]]


# -- the generator ----------------------------------------------------------------------------

def test_a_city_is_connected_within_the_length_limit_with_the_stated_pads(city200, city):
    graph = city200.graph
    assert graph.number_of_nodes() == 200 and city200.name == "city:200:3"
    assert nx.is_strongly_connected(graph)
    lengths = [data["length_m"] for _, _, data in graph.edges(data=True)]
    assert max(lengths) <= city.max_segment_m and min(lengths) >= city.block_m * (1 - 2 * city.jitter) - 1e-12
    pads = [city200.pad_count(n) for n in city200.nodes]
    assert set(pads) <= set(city.pad_counts) and len(set(pads)) == len(city.pad_counts)
    roofs = [city200.position(n)[2] for n in city200.nodes]
    assert city.roof_min_m <= min(roofs) and max(roofs) <= city.roof_max_m
    for u, v in graph.edges:
        assert graph.has_edge(v, u)


def test_the_same_seed_gives_the_same_city_and_another_seed_another(settings, measurements, city200):
    again = _net("city:200:3", settings, measurements)
    assert _edges(again) == _edges(city200)
    assert [again.position(n) for n in again.nodes] == [city200.position(n) for n in city200.nodes]
    other = _net("city:200:4", settings, measurements)
    assert [other.position(n) for n in other.nodes] != [city200.position(n) for n in city200.nodes]


def test_a_citys_segments_follow_the_rule_of_every_generated_network(settings, measurements, city200):
    cbd7 = _net("cbd7", settings, measurements)
    references = {key: (cbd7.graph.edges[key]["vector"], cbd7.graph.edges[key]["path_m"],
                        measurements.mean_energy_mah(key)) for key in measurements.by_segment}
    for _, _, data in city200.graph.edges(data=True):
        scores = {key: cosine_similarity(data["vector"], ref[0]) for key, ref in references.items()}
        key = data["draw_from"]
        assert math.isclose(scores[key], max(scores.values()), abs_tol=1e-12)
        ratio = data["path_m"] / references[key][1]
        assert math.isclose(data["energy_ref_mah"], references[key][2] * ratio)
        assert data["source"].startswith("cosine-matched")
    random = _net("random:30:1", settings, measurements)
    calibration = _calibrations(random, settings)[0]
    for net in (random, city200):
        assert all(math.isclose(c, calibration) for c in _calibrations(net, settings))


def _calibrations(network, settings):
    """Each segment's vertical legs and hovers, measured over modelled time: one constant for all."""
    kin = settings.network.kinematics
    index = {n: i for i, n in enumerate(network.nodes)}
    out = []
    for u, v, data in network.graph.edges(data=True):
        zu, zv = network.position(u)[2], network.position(v)[2]
        lane = 0.0 if index[u] < index[v] else kin.return_lane_offset_m
        out.append(data["fixed_s"] / kin.vertical_legs(zu, zv, max(zu, zv) + settings.network.clearance_m + lane)[2])
    return out


def test_the_city_file_is_validated_on_load(tmp_path, settings, measurements):
    base = resolve(settings.network.city).read_text()
    cases = {
        "pad_shares": ("pad_shares = [0.5714285714285714, 0.4285714285714286]", "pad_shares = [0.9, 0.9]"),
        "cannot reach": ("max_segment_m = 150.0", "max_segment_m = 60.0"),
        "swap them": ("roof_min_m = 30.0", "roof_min_m = 60.0"),
        "unknown field": ("seed = 0", "seed = 0\nsed = 1"),
        "names a count twice": ("pad_counts = [1, 2]", "pad_counts = [1, 1]"),
    }
    for message, (old, new) in cases.items():
        path = tmp_path / f"{message.replace(' ', '_')}.toml"
        path.write_text(base.replace(old, new))
        with pytest.raises(ConfigError, match=message):
            _net("city:20", settings, measurements, replace(settings.network, city=str(path)))


def test_network_names_of_cities_and_files(settings):
    assert parse_network_name("city:500") == ("city", 500, None)
    assert parse_network_name("city:500:7") == ("city", 500, 7)
    assert parse_network_name("file:a/b.geojson") == ("file", None, None)
    assert parse_network_name("b.CSV") == ("file", None, None)
    for bad in ("city:1", f"city:{MAX_NODES + 1}", "city:x", "file:a.txt", "town:5"):
        with pytest.raises(ConfigError):
            parse_network_name(bad)
    with pytest.raises(ConfigError, match="city:N"):
        skyway_geometry("cbd7", settings.network)


# -- files ------------------------------------------------------------------------------------

@pytest.mark.parametrize("suffix", [".geojson", ".json", ".csv"])
def test_a_generated_city_written_and_read_back_is_the_same_network(tmp_path, settings, measurements, city,
                                                                    city200, suffix):
    _, sites, corridors = skyway_geometry("city:200:3", settings.network)
    path = write_skyway(tmp_path / f"city{suffix}", sites, corridors)
    assert read_skyway(path, city, settings.network) == (sites, corridors)
    loaded = _net(f"file:{path}", settings, measurements)
    assert loaded.name == f"file:{path}"
    assert list(loaded.graph.nodes(data=True)) == list(city200.graph.nodes(data=True))
    assert _edges(loaded) == _edges(city200)
    speed, rate = 0.06, city200.drone.recharge_rate_mah_per_s
    for name in PLANNERS:
        plan = planner(name)
        for src, dst in _pairs(city200):
            a = plan(city200, src, dst, speed=speed, recharge_rate=rate, payload_g=5.0)
            b = plan(loaded, src, dst, speed=speed, recharge_rate=rate, payload_g=5.0)
            assert (a.path, a.total_s, a.energy_mah) == (b.path, b.total_s, b.energy_mah)


def test_the_shipped_example_files_hold_the_same_city(settings, measurements):
    geojson = _net("file:" + str(resolve("assets/cities/city_example.geojson")), settings, measurements)
    table = _net(str(resolve("assets/cities/city_example.csv")), settings, measurements)
    generated = _net("city:40:1", settings, measurements)
    assert _edges(geojson) == _edges(table) == _edges(generated)


def test_geojson_edges_may_be_listed_on_the_points_from_either_end(tmp_path, settings, city):
    points = [{"type": "Feature", "geometry": {"type": "Point", "coordinates": [x, 0.0]},
               "properties": {"id": f"A{i}", "pads": 1, "height": 0.4, "edges": [f"A{i - 1}"] if i else []}}
              for i, x in enumerate((0.0, 0.8, 1.6))]
    points[0]["properties"]["edges"] = ["A1"]
    path = tmp_path / "line.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": points}))
    sites, corridors = read_skyway(path, city, settings.network)
    assert [s.position for s in sites] == [(0.0, 0.0, 0.4), (0.8, 0.0, 0.4), (1.6, 0.0, 0.4)]
    assert [(c.a, c.b) for c in corridors] == [("A0", "A1"), ("A1", "A2")]


HEADER = "id,x,y,z,pads,edges\n"
GOOD_ROWS = ["A,0,0,0.4,1,B", "B,0.8,0,0.4,2,C", "C,0.8,0.8,0.5,1,"]
CSV_ERRORS = {
    "missing: \\['pads'\\]": "id,x,y,z,edges\nA,0,0,0.4,B\nB,0.8,0,0.4,\n",
    "unknown: \\['colour'\\]": "id,x,y,z,pads,edges,colour\nA,0,0,0.4,1,B,red\nB,0.8,0,0.4,1,,red\n",
    "id B is given twice": HEADER + "A,0,0,0.4,1,B\nB,0.8,0,0.4,1,\nB,0.8,0.8,0.4,1,A\n",
    "not a finite number": HEADER + "A,nan,0,0.4,1,B\nB,0.8,0,0.4,1,\n",
    "x 'east' is not a number": HEADER + "A,east,0,0.4,1,B\nB,0.8,0,0.4,1,\n",
    "has pads 0": HEADER + "A,0,0,0.4,0,B\nB,0.8,0,0.4,1,\n",
    "has pads 'two'": HEADER + "A,0,0,0.4,two,B\nB,0.8,0,0.4,1,\n",
    "unknown node 'Q'": HEADER + "A,0,0,0.4,1,B Q\nB,0.8,0,0.4,1,\n",
    "joins A to itself": HEADER + "A,0,0,0.4,1,B A\nB,0.8,0,0.4,1,\n",
    "not connected: C, D cannot": HEADER + "A,0,0,0.4,1,B\nB,0.8,0,0.4,1,\nC,0,0.8,0.4,1,D\nD,0.8,0.8,0.4,1,\n",
    "more than max_segment_m": HEADER + "A,0,0,0.4,1,B\nB,150,0,0.4,1,\n",
    "same x, y": HEADER + "A,0,0,0.4,1,B\nB,0,0,0.5,1,\n",
    "beyond 1000 m": HEADER + "A,0,0,0.4,1,B\nB,1e9,0,0.4,1,\n",
    "holds no segment": HEADER + "A,0,0,0.4,1,\nB,0.8,0,0.4,1,\n",
    "at least 2": HEADER + "A,0,0,0.4,1,\n",
    "line 3 has 3 values": HEADER + "A,0,0,0.4,1,B\nB,0.8,0\n",
    "lists a neighbour twice": HEADER + "A,0,0,0.4,1,B B\nB,0.8,0,0.4,1,\n",
    "has id 'a b'": HEADER + "a b,0,0,0.4,1,B\nB,0.8,0,0.4,1,\n",
    "empty": "",
    f"more than {MAX_NODES} nodes": HEADER + "".join(f"N{i},{0.7 * i},0,0.4,1,\n" for i in range(MAX_NODES + 1)),
}
GEOJSON_ERRORS = {
    "FeatureCollection": {"type": "Feature"},
    "a 'Polygon'": {"type": "FeatureCollection", "features": [
        {"type": "Feature", "geometry": {"type": "Polygon", "coordinates": []}, "properties": {}}]},
    "unknown properties \\['colour'\\]": {"type": "FeatureCollection", "features": [
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [0, 0, 0.4]},
         "properties": {"id": "A", "pads": 1, "colour": "red"}}]},
    "roof height once": {"type": "FeatureCollection", "features": [
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [0, 0, 0.4]},
         "properties": {"id": "A", "pads": 1, "z": 0.4}}]},
    "needs the properties id and pads": {"type": "FeatureCollection", "features": [
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [0, 0, 0.4]}, "properties": {"id": "A"}}]},
}


def _points(*extra):
    return {"type": "FeatureCollection", "features": [
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [0.0, 0.0, 0.4]},
         "properties": {"id": "A", "pads": 1}},
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [0.8, 0.0, 0.4]},
         "properties": {"id": "B", "pads": 1}}, *extra]}


def _line(a, b, start, end):
    return {"type": "Feature", "geometry": {"type": "LineString", "coordinates": [start, end]},
            "properties": {"from": a, "to": b}}


GEOJSON_ERRORS.update({
    "not at node B": _points(_line("A", "B", [0.0, 0.0], [0.9, 0.0])),
    "is given twice": _points(_line("A", "B", [0.0, 0.0], [0.8, 0.0]), _line("B", "A", [0.8, 0.0], [0.0, 0.0])),
    "must be straight": _points({"type": "Feature", "geometry": {"type": "LineString", "coordinates": [
        [0.0, 0.0], [0.4, 0.1], [0.8, 0.0]]}, "properties": {"from": "A", "to": "B"}}),
    "unknown node 'Q'": _points(_line("A", "Q", [0.0, 0.0], [0.8, 0.0])),
})


@pytest.mark.parametrize("message", list(CSV_ERRORS))
def test_every_bad_csv_is_refused_with_one_clear_error(tmp_path, settings, city, message):
    path = tmp_path / "bad.csv"
    path.write_text(CSV_ERRORS[message])
    with pytest.raises(ConfigError, match=message):
        read_skyway(path, city, settings.network)


@pytest.mark.parametrize("message", list(GEOJSON_ERRORS))
def test_every_bad_geojson_is_refused_with_one_clear_error(tmp_path, settings, city, message):
    path = tmp_path / "bad.geojson"
    path.write_text(json.dumps(GEOJSON_ERRORS[message]))
    with pytest.raises(ConfigError, match=message):
        read_skyway(path, city, settings.network)


@pytest.mark.parametrize("text, message", [
    ('{"type": "FeatureCollection", "features": [NaN]}', "finite numbers"),
    ('{"type": "FeatureCollection", "features": [{"type": "Feature", "geometry": {"type": "Point", '
     '"coordinates": [1e999, 0, 0.4]}, "properties": {"id": "A", "pads": 1}}]}', "not a finite number"),
    ("{", "not valid JSON"),
])
def test_non_finite_and_broken_json_are_refused(tmp_path, settings, city, text, message):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        read_skyway(path, city, settings.network)


def test_unreadable_skyway_files_are_refused(tmp_path, settings, city):
    (tmp_path / "latin.csv").write_bytes(HEADER.encode() + "caf\u00e9,0,0,0.4,1,\n".encode("latin-1"))
    (tmp_path / "dir.csv").mkdir()
    for name, message in (("latin.csv", "not UTF-8"), ("dir.csv", "is a folder"), ("none.csv", "does not exist"),
                          ("x.txt", "must end in")):
        with pytest.raises(ConfigError, match=message):
            read_skyway(tmp_path / name, city, settings.network)
    good = tmp_path / "good.csv"
    good.write_text(HEADER + "\n".join(GOOD_ROWS) + "\n")
    sites, corridors = read_skyway(good, city, settings.network)
    assert [s.pad_count for s in sites] == [1, 2, 1] and [(c.a, c.b) for c in corridors] == [("A", "B"), ("B", "C")]


# -- Bellman-Ford and the benchmark -----------------------------------------------------------

def _every_segment_every_round(network, src, dst, *, speed, recharge_rate, payload_g, wait_at=None):
    """Bellman-Ford relaxing every segment in every round: the reference the planner must equal."""
    problem = Problem(network, src, dst, speed=speed, recharge_rate=recharge_rate, payload_g=payload_g,
                      capacity_mah=None, wait_at=wait_at)
    edges = list(problem.edges())
    best, previous = {src: 0.0}, {}
    for _ in range(len(problem.adjacency)):
        changed = False
        for u, v, flight, energy in edges:
            if u not in best or u == dst or v == src:
                continue
            label = problem.step(v, best[u], flight, energy)
            if better(label, best.get(v, math.inf), u, previous.get(v)):
                best[v], previous[v], changed = label, u, True
        problem.expanded += 1
        if not changed:
            break
    return problem.result(walk_back(previous, src, dst), 0.0, "bellman-ford")


def test_bellman_ford_returns_what_relaxing_every_segment_returns(city200, settings, measurements):
    plan = planner("bellman-ford")
    rate = city200.drone.recharge_rate_mah_per_s

    def busy(node, arrival):
        return 30.0 if int(node[1:]) % 3 == 0 and arrival < 400.0 else 0.0

    for network in (city200, _net("cbd36", settings, measurements)):
        for src, dst in _pairs(network, 15):
            for payload, wait in ((0.0, None), (7.0, busy)):
                if wait is busy and network is not city200:
                    continue
                got = plan(network, src, dst, speed=0.06, recharge_rate=rate, payload_g=payload, wait_at=wait)
                want = _every_segment_every_round(network, src, dst, speed=0.06, recharge_rate=rate,
                                                  payload_g=payload, wait_at=wait)
                assert (got.path, got.total_s, got.wait_s, got.expanded) == \
                    (want.path, want.total_s, want.wait_s, want.expanded)


def test_the_planning_benchmark_times_every_practical_planner(settings):
    result = run_planning_bench("city:80:2", 12, 1, ("dijkstra", "astar", "bellman-ford", "brute-force"))
    rows = {row["planner"]: row for row in result["planners"]}
    assert result["nodes"] == 80 and not rows["brute-force"]["run"]
    assert "exponentially" in rows["brute-force"]["reason"]
    for name in ("dijkstra", "astar", "bellman-ford"):
        row = rows[name]
        assert row["requests"] == 12 and row["feasible"] == 12
        assert 0 < row["median_ms"] <= row["p99_ms"] <= row["max_ms"]
    assert rows["bellman-ford"]["same_path_as_dijkstra"] == 12
    small = run_planning_bench("city:20:2", 4, 1, ("brute-force", "dijkstra"))
    assert all(row["run"] for row in small["planners"])


def test_the_commands_write_a_city_and_time_its_planning(tmp_path, capsys, settings, measurements):
    out = tmp_path / "city.csv"
    assert epds_main(["city", "--network", "city:30:5", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["nodes"] == 30 and out.is_file()
    assert _edges(_net(f"file:{out}", settings, measurements)) == _edges(_net("city:30:5", settings, measurements))
    assert epds_main(["bench-planning", "--network", f"file:{out}", "--requests", "3", "--planners",
                      "dijkstra,epds", "--json", "--quiet"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert [row["planner"] for row in result["planners"]] == ["dijkstra", "epds"]
    assert epds_main(["city", "--network", "cbd7", "--out", str(tmp_path / "x.csv")]) == 2
    assert not (tmp_path / "x.csv").exists()
    assert epds_main(["bench-planning", "--planners", "dijkstra,teleport"]) == 2
