"""Dataset campaigns: the synthetic twin of the paper's multi-drone dataset.

A campaign shares its flights out among wind conditions; each condition is one *session*:
the campaign's drones (the same cells every session) fly their routes together in one
world under that wind, waiting first-come-first-served for pads and recharging at every
stop. Sessions do not depend on each other, so they run in parallel on one engine: in local processes, or
as Ray tasks (``engine="ray"``, :mod:`epds.core.engines`) on a local instance or a cluster.
Each is saved by this process as soon as it is done, which makes an interrupted campaign
resumable, whichever engine ran it: a rerun with the same arguments completes the missing
sessions only. A session is deterministic, so the engine changes no byte of the dataset.

Output directory:
- ``telemetry.parquet`` every flight's 100 ms telemetry (``epds.core.telemetry`` schema);
- ``flights.parquet`` one row per flight segment (see ``FLIGHT_COLUMNS``);
- ``manifest.json`` config (with the cell file flown instead of the build's, where one was
  given), seed, project version, row counts, checksums, energy by wind;
- with ``csv=True`` also ``telemetry.csv`` and ``flights.csv``.
"""

from __future__ import annotations

import multiprocessing
import os
import shutil
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from epds import __version__
from epds.core.atomic import atomic_path, write_json
from epds.core.drone import Build, checked_cell_file, load_build, with_cell
from epds.core.file_io import digest_of, sha256_file
from epds.core.dataset_files import FLIGHTS, MANIFEST, TELEMETRY, read_manifest, verified, verified_dataset
from epds.core.engines import ProcessEngine, RayEngine, check_engine
from epds.core.config import Field, check_value, field_values, read_json_object, read_toml, setting, spec_of
from epds.core.errors import ConfigError
from epds.core.interrupts import keeping
from epds.core.layout import CityLayout, load_layout
from epds.core.outputs import OutputFolder
from epds.core.paths import shipped
from epds.core.telemetry import concat_tables, read_table, write_table
from skysim.vehicle.airframe import load_airframe
from skysim.campaign.routes import RouteOrder, RouteResult, fly_routes
from epds.core.flight_plan import load_plan_settings
from epds.core.progress import ProgressBar
from skysim.world.wind_spec import wind_from_spec
from skysim.output.viewer import RecordingTarget
from epds.core.events import EventKind

FORMAT = "skysim-dataset/2"
STATE_DIR = ".campaign"
FLIGHT_COLUMNS = (
    ("flight_id", "int32"), ("drone_id", "int32"), ("session", "int32"), ("segment", "int32"),
    ("src", "str"), ("dst", "str"), ("route", "str"), ("wind", "str"), ("payload_g", "float64"),
    ("ready_s", "float64"), ("start_s", "float64"), ("end_s", "float64"),
    ("flight_s", "float64"), ("hold_s", "float64"), ("energy_mah", "float64"), ("wait_s", "float64"),
    ("recharge_s", "float64"), ("distance_m", "float64"), ("outcome", "str"), ("detail", "str"),
)
"""Columns of the flights table: one row per flight segment. Times in seconds since the
start of the session; ``wait_s`` is the time on the ground waiting for a free pad (and free
airspace); ``flight_s`` and ``energy_mah`` leave out ``hold_s``, the time spent holding on the
lane outside the destination's airspace."""


@dataclass(frozen=True)
class CampaignConfig:
    """A validated campaign file."""

    seed: int = setting(int, minimum=0)
    layout: str = setting(str)
    drones: int = setting(int, minimum=1, maximum=100)
    flights: int = setting(int, minimum=1, maximum=100_000)
    winds: tuple[str, ...] = setting(list)
    intermediate_stops: tuple[int, ...] = setting(list)
    speed_mps: float = setting(float)
    """Within the flight plan's cruise limits, default its speed (:func:`_campaign_spec`)."""
    payload_g: float = setting(float, minimum=0.0)
    start_nodes: tuple[str, ...] = setting(list)
    initial_voltage_v: float = setting(float, minimum=3.0, maximum=4.2)
    cell: str | None = None
    """A cell parameter file the drones carry instead of their build's (``skysim dataset --cell``,
    :meth:`with_cell_file`); not read from the campaign file."""

    def to_dict(self) -> dict:
        """The fields as plain values; ``cell`` only where given, so that a campaign of the
        build's own cell keeps its digest."""
        values = {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}
        if values["cell"] is None:
            del values["cell"]
        return values

    def with_cell_file(self, path: str | Path | None) -> CampaignConfig:
        """The campaign flown with the cell parameter file ``path`` (checked now); None keeps the build's."""
        return self if path is None else replace(self, cell=str(checked_cell_file(path)))

    def build(self) -> Build:
        """The drone every session flies: the default build, with :attr:`cell` where given."""
        return with_cell(load_build(), self.cell)

    def digest(self) -> str:
        return digest_of(self.to_dict())

    def load_layout(self) -> CityLayout:
        return load_layout(resolve_layout(self.layout))


def resolve_layout(name_or_path: str) -> Path:
    """A layout named like ``cbd7`` lives in ``assets/cities``; anything else is a path."""
    path = Path(name_or_path)
    if path.suffix == ".toml":
        return path
    return shipped("assets", "cities", f"{name_or_path}.toml")


def _campaign_spec() -> dict[str, Field]:
    """The campaign's checks, the cruise speed's those of the flight plan (its default and limits)."""
    spec = spec_of(CampaignConfig)
    spec["speed_mps"] = load_plan_settings().speed_field(required=False)
    return spec


def load_campaign(path: str | Path) -> CampaignConfig:
    """Read and validate a campaign file; every field is checked, errors name the field."""
    path = Path(path)
    where = str(path)
    values = field_values(CampaignConfig, read_toml(path), where, _campaign_spec())
    winds = tuple(check_value(w, Field(str), f"{where}: winds[{i}]")
                  for i, w in enumerate(values["winds"]))
    stops = tuple(check_value(s, Field(int, minimum=0, maximum=10),
                              f"{where}: intermediate_stops[{i}]")
                  for i, s in enumerate(values["intermediate_stops"]))
    starts = tuple(check_value(n, Field(str), f"{where}: start_nodes[{i}]")
                   for i, n in enumerate(values["start_nodes"]))
    if not winds or not stops:
        raise ConfigError(f"{where}: 'winds' and 'intermediate_stops' need at least one entry")
    for name, listed in (("winds", winds), ("intermediate_stops", stops)):
        twice = sorted({str(v) for v in listed if listed.count(v) > 1})
        if twice:
            raise ConfigError(f"{where}: {name} lists {', '.join(twice)} more than once; give each once")
    config = CampaignConfig(**{**values, "winds": winds, "intermediate_stops": stops,
                               "start_nodes": starts})
    _check_against_world(config, where)
    return config


def _check_against_world(config: CampaignConfig, where: str) -> None:
    layout = config.load_layout()
    if len(config.start_nodes) != config.drones:
        raise ConfigError(f"{where}: field 'start_nodes' lists {len(config.start_nodes)} "
                          f"nodes for {config.drones} drones; give one node per drone")
    for node in config.start_nodes:
        layout.node(node)
    for node in set(config.start_nodes):
        if config.start_nodes.count(node) > layout.node(node).pad_count:
            raise ConfigError(f"{where}: field 'start_nodes' puts more drones on {node} "
                              f"than it has pads")
    for wind in config.winds:
        wind_from_spec(wind, layout.bounds(), 0, buildings=layout.buildings.values())
    try:
        load_airframe().check_payload(config.payload_g)
    except ConfigError as exc:
        raise ConfigError(f"{where}: field 'payload_g': {exc}") from exc


@dataclass(frozen=True)
class Session:
    index: int
    wind: str
    orders: tuple[RouteOrder, ...]


def plan_sessions(config: CampaignConfig, layout: CityLayout) -> list[Session]:
    """Share the flights out among the wind conditions and draw each drone's routes.

    A drone's next route starts where its previous one ended; routes are simple paths with
    the configured numbers of intermediate stops, drawn from a generator seeded per session.
    """
    n = len(config.winds)
    counts = [config.flights // n + (i < config.flights % n) for i in range(n)]
    sessions, flight_id = [], 0
    for index, (wind, count) in enumerate(zip(config.winds, counts)):
        rng = np.random.default_rng([config.seed, index])
        at = list(config.start_nodes)
        orders = []
        for k in range(count):
            drone = k % config.drones
            stops = int(rng.choice(config.intermediate_stops))
            route = _random_route(layout, at[drone], stops + 1, rng)
            at[drone] = route[-1]
            orders.append(RouteOrder(drone, route, speed=config.speed_mps,
                                     payload_g=config.payload_g, flight_id=flight_id))
            flight_id += 1
        sessions.append(Session(index, wind, tuple(orders)))
    return sessions


def _random_route(layout: CityLayout, start: str, hops: int, rng) -> tuple[str, ...]:
    for _ in range(200):
        route = [start]
        while len(route) <= hops:
            options = [n for n in layout.neighbours(route[-1]) if n not in route]
            if not options:
                break
            route.append(options[int(rng.integers(len(options)))])
        if len(route) == hops + 1:
            return tuple(route)
    raise ConfigError(f"no simple route of {hops} segments starts at {start}; "
                      "lower 'intermediate_stops'")


def run_session(config: CampaignConfig, session: Session, progress=None) -> dict:
    """Fly one session; return its telemetry, flight rows and end time."""
    from skysim.flight.fleet import Fleet
    from skysim.flight.fleet_spec import FleetSpec

    layout = config.load_layout()
    wind_seed = int(np.random.SeedSequence([config.seed, session.index, 1]).generate_state(1)[0])
    field = wind_from_spec(session.wind, layout.bounds(), wind_seed, buildings=layout.buildings.values())
    with Fleet(FleetSpec(layout, config.drones, seed=wind_seed, cell_seed=config.seed, wind=field,
                         initial_voltage=config.initial_voltage_v, build=config.build())) as fleet:
        results = fly_routes(fleet, list(session.orders), on_route_done=progress)
        telemetry = fleet.telemetry()
        end_s = fleet.now
    rows = [row for r in results for row in _flight_rows(r, session)]
    return {"telemetry": telemetry, "flights": rows, "end_s": end_s}


def _flight_rows(result: RouteResult, session: Session) -> list[dict]:
    o = result.order
    rows = []
    for s in result.segments:
        rows.append({
            "flight_id": o.flight_id, "drone_id": o.drone, "session": session.index,
            "segment": s.segment, "src": s.src, "dst": s.dst, "route": "-".join(o.route),
            "wind": session.wind, "payload_g": o.payload_g, "ready_s": s.ready_s,
            "start_s": s.takeoff_s, "end_s": np.nan if s.landing_s is None else s.landing_s,
            "flight_s": np.nan if s.flight_s is None else s.flight_s, "hold_s": s.hold_s,
            "energy_mah": s.energy_mah, "wait_s": max(s.wait_s, 0.0), "recharge_s": s.charge_s,
            "distance_m": s.distance_m, "outcome": s.outcome, "detail": s.detail,
        })
    return rows


# -- storage -------------------------------------------------------------------------------


def flights_to_arrow(rows: list[dict]):
    import pyarrow as pa

    arrays = []
    for name, dtype in FLIGHT_COLUMNS:
        values = [r[name] for r in rows]
        arrays.append(pa.array(values, type=pa.string()) if dtype == "str"
                      else pa.array(np.asarray(values, dtype=dtype)))
    return pa.Table.from_arrays(arrays, names=[n for n, _ in FLIGHT_COLUMNS])


def write_flights(rows: list[dict], path: Path) -> Path:
    """Write the flights table as Parquet or CSV, atomically."""
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    table = flights_to_arrow(rows)
    with atomic_path(path) as tmp:
        if path.suffix == ".parquet":
            pq.write_table(table, tmp, compression="zstd")
        else:
            pcsv.write_csv(table, tmp)
    return path


def read_flights(path: str | Path) -> dict[str, np.ndarray]:
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    return {n: table.column(n).to_numpy(zero_copy_only=False) for n in table.column_names}


class CampaignStore:
    """The output directory: refuses foreign or damaged folders, keeps finished sessions."""

    def __init__(self, out: Path, config: CampaignConfig):
        self.out = Path(out)
        self.config = config
        self.state_dir = self.out / STATE_DIR
        self.saved: set[int] = set()
        """The sessions saved in the folder, finished before this run or by it."""

    def open(self) -> set[int] | None:
        """Prepare the folder (claimed and locked by the caller); return the finished sessions,
        or None if all is written."""
        out = self.out
        if (out / MANIFEST).exists():
            self._check_complete()
            return None
        if self.state_dir.exists():
            state = self._read_json(self.state_dir / "state.json")
            if state.get("config_digest") != self.config.digest():
                raise ConfigError(f"{out} holds a campaign made with another configuration; "
                                  "rerun with that configuration or choose a new --out")
            self.saved = {k for k in range(len(self.config.winds)) if self._part_ok(k)}
            return set(self.saved)
        self.state_dir.mkdir(parents=True, exist_ok=True)
        write_json(self.state_dir / "state.json",
                   {"format": FORMAT, "config_digest": self.config.digest()})
        return set()

    def _read_json(self, path: Path) -> dict:
        return read_json_object(path, "campaign state")

    def _part_paths(self, index: int) -> tuple[Path, Path]:
        base = self.state_dir / f"session_{index:03d}"
        return base.with_suffix(".parquet"), base.with_suffix(".json")

    def _part_ok(self, index: int) -> bool:
        """Session ``index`` is saved and whole. A table left without its description (the
        run stopped between the two writes) is an unfinished session: it is removed."""
        table, meta = self._part_paths(index)
        if not meta.exists():
            table.unlink(missing_ok=True)
            return False
        info = self._read_json(meta)
        if not table.exists() or sha256_file(table) != info.get("telemetry_sha256"):
            raise ConfigError(f"session {index} in {self.state_dir} is damaged (checksum "
                              f"mismatch); delete {meta.name} and {table.name} to fly it again")
        return True

    def save_session(self, index: int, result: dict) -> None:
        table, meta = self._part_paths(index)
        write_table(result["telemetry"], table)
        write_json(meta, {"flights": result["flights"], "end_s": result["end_s"],
                           "telemetry_sha256": sha256_file(table)})
        self.saved.add(index)

    def load_session(self, index: int) -> dict:
        table, meta = self._part_paths(index)
        info = self._read_json(meta)
        return {**info, "telemetry": read_table(table)}

    def finalize(self, sessions: list[Session], csv: bool) -> dict:
        parts = [self.load_session(s.index) for s in sessions]
        telemetry = concat_tables([p["telemetry"] for p in parts])
        flights = [row for p in parts for row in p["flights"]]
        out = self.out
        files = {TELEMETRY: write_table(telemetry, out / TELEMETRY), FLIGHTS: write_flights(flights, out / FLIGHTS)}
        if csv:
            files["telemetry.csv"] = write_table(telemetry, out / "telemetry.csv")
            files["flights.csv"] = write_flights(flights, out / "flights.csv")
        manifest = {
            "format": FORMAT, "project_version": __version__, "config": self.config.to_dict(),
            "config_digest": self.config.digest(), "seed": self.config.seed,
            "rows": {"telemetry": len(telemetry["time_ms"]), "flights": len(flights)},
            "sessions": [{"index": s.index, "wind": s.wind, "flights": len(s.orders),
                          "end_s": round(p["end_s"], 3)} for s, p in zip(sessions, parts)],
            "checksums": {name: sha256_file(path) for name, path in files.items()},
            "energy_by_wind": energy_by_wind(flights),
        }
        write_json(out / MANIFEST, manifest)
        shutil.rmtree(self.state_dir, ignore_errors=True)
        return manifest

    def _check_complete(self) -> None:
        manifest = read_manifest(self.out)
        if manifest.get("format") != FORMAT or manifest.get("config_digest") != \
                self.config.digest():
            raise ConfigError(f"{self.out} holds a dataset made with another configuration; "
                              "choose a new --out")
        verified_dataset(self.out)


def energy_by_wind(flights: list[dict]) -> dict:
    """Distribution of the energy per completed segment, per wind condition (mAh)."""
    out = {}
    for wind in sorted({r["wind"] for r in flights}):
        values = np.array([r["energy_mah"] for r in flights
                           if r["wind"] == wind and r["outcome"] == "ok"])
        if values.size == 0:
            continue
        out[wind] = {"segments": int(values.size), "mean": round(float(values.mean()), 4),
                     "std": round(float(values.std()), 4),
                     "min": round(float(values.min()), 4),
                     "p50": round(float(np.median(values)), 4),
                     "max": round(float(values.max()), 4)}
    return out


# -- running -------------------------------------------------------------------------------


_progress_queue = None


def _start_session_worker(queue) -> None:
    """Pool initializer: report finished flights on ``queue``."""
    global _progress_queue
    _progress_queue = queue


def _session_job(config: CampaignConfig, session: Session) -> tuple[int, dict]:
    """A session in a worker: each finished flight is reported on the progress queue where the
    worker has one (local processes); a Ray task's flights show when its session is done."""
    queue = _progress_queue
    return session.index, run_session(config, session, progress=None if queue is None else lambda _r: queue.put(1))


def run_campaign(config: CampaignConfig, out: Path, *, csv: bool = False,
                 workers: int | None = None, show_progress: bool = True,
                 stop_after: int | None = None, engine: str = "process", address: str | None = None) -> dict:
    """Run (or finish) a campaign into ``out``; return its manifest.

    The folder is claimed for ``skysim dataset`` and locked while the campaign runs
    (:class:`epds.core.outputs.OutputFolder`): another command aimed at it is refused at once.
    ``stop_after`` ends the run after that many sessions have been saved, as an
    interruption would (the campaign is then incomplete and resumable). ``engine`` flies the
    sessions in local processes or as Ray tasks (at ``address``, or on a local instance
    started for the run); the dataset is the same.
    """
    check_engine(engine, address)
    with OutputFolder(out, "skysim dataset", config.digest()):
        return _run_claimed(config, Path(out), csv, workers, show_progress, stop_after, engine, address)


def _run_claimed(config: CampaignConfig, out: Path, csv: bool, workers: int | None, show_progress: bool,
                 stop_after: int | None, engine: str = "process", address: str | None = None) -> dict:
    layout = config.load_layout()
    sessions = plan_sessions(config, layout)
    store = CampaignStore(out, config)

    def kept() -> str:
        flown = sum(len(s.orders) for s in sessions if s.index in store.saved)
        total = sum(len(s.orders) for s in sessions)
        return f"{flown} of {total} flights kept in {out}, rerun the same command to resume"

    with keeping(kept):
        return _run_sessions(config, out, csv, workers, show_progress, stop_after, engine, address, sessions, store)


def _run_sessions(config: CampaignConfig, out: Path, csv: bool, workers: int | None, show_progress: bool,
                  stop_after: int | None, engine: str, address: str | None, sessions: list[Session],
                  store: CampaignStore) -> dict:
    done = store.open()
    if done is None:
        return read_manifest(out)
    todo = [s for s in sessions if s.index not in done]
    total = sum(len(s.orders) for s in sessions)
    bar = ProgressBar(total, "flights", enabled=show_progress)
    bar.advance(sum(len(s.orders) for s in sessions if s.index in done))
    saved = 0
    workers = max(1, min(workers or os.cpu_count() or 1, len(todo) or 1))
    start = time.perf_counter()
    if workers == 1 and engine == "process":
        for session in todo:
            result = run_session(config, session, progress=lambda _r: bar.advance(1))
            store.save_session(session.index, result)
            saved += 1
            if stop_after is not None and saved >= stop_after:
                bar.close()
                return {"complete": False, "sessions_saved": saved}
    elif todo:
        saved = _run_on_engine(config, todo, store, workers, engine, address, bar, stop_after)
        if stop_after is not None and saved >= stop_after:
            bar.close()
            return {"complete": False, "sessions_saved": saved}
    bar.close()
    manifest = store.finalize(sessions, csv)
    manifest["wall_s"] = round(time.perf_counter() - start, 2)
    return manifest


PROGRESS_POLL_S = 0.2
"""How often the progress bar takes the flights that local workers report while sessions run."""


def _run_on_engine(config: CampaignConfig, todo: list[Session], store: CampaignStore, workers: int, engine: str,
                   address: str | None, bar: ProgressBar, stop_after: int | None) -> int:
    """The sessions on ``engine`` (:mod:`epds.core.engines`), at most ``workers`` + 1 in
    flight, each saved here as it arrives; how many were saved. Local processes report each
    finished flight, Ray tasks each finished session."""
    queue = None
    if engine == "ray":
        pool = RayEngine(workers, address, _session_job)
    else:
        queue = multiprocessing.get_context("spawn").Queue()
        pool = ProcessEngine(workers, _session_job, _start_session_worker, (queue,))
    flights = {s.index: len(s.orders) for s in todo}
    waiting = list(reversed(todo))
    running: list = []
    saved = 0

    def take_reports() -> None:
        while queue is not None and not queue.empty():
            bar.advance(queue.get())

    with pool:
        while waiting or running:
            while waiting and len(running) < workers + 1:
                running.append(pool.submit(config, waiting.pop()))
            done = pool.first_done(running, PROGRESS_POLL_S)
            take_reports()
            for handle in done:
                running.remove(handle)
                index, result = pool.result(handle)
                store.save_session(index, result)
                if queue is None:
                    bar.advance(flights[index])
                saved += 1
                if stop_after is not None and saved >= stop_after:
                    return saved
        take_reports()
    return saved


def campaign_recording(out: Path, record: Path | RecordingTarget, config: CampaignConfig) -> Path | None:
    """A recording of the whole campaign: sessions one after another on one timeline, to an
    ``.rrd`` file or a :class:`~skysim.output.viewer.RecordingTarget`; the file written, if any."""
    from skysim.output.recording import Event, write_recording

    manifest = read_manifest(out)
    telemetry = read_table(verified(out, TELEMETRY, manifest))
    flights = read_flights(verified(out, FLIGHTS, manifest))
    offsets, t = {}, 0.0
    for s in manifest["sessions"]:
        offsets[s["index"]] = t
        t += s["end_s"] + 1.0
    session_of_flight = dict(zip(flights["flight_id"].tolist(), flights["session"].tolist()))
    shift = np.array([offsets[session_of_flight[f]] for f in telemetry["flight_id"].tolist()])
    shifted = dict(telemetry)
    shifted["time_ms"] = telemetry["time_ms"] + np.round(shift * 1000).astype(np.int64)
    events = []
    for i in range(len(flights["flight_id"])):
        base = offsets[int(flights["session"][i])]
        drone = int(flights["drone_id"][i])
        label = f"flight {flights['flight_id'][i]} {flights['src'][i]}->{flights['dst'][i]}"
        events.append(Event(round((base + flights["start_s"][i]) * 1000), drone, "takeoff",
                            f"{label} ({flights['wind'][i]})"))
        if np.isfinite(flights["end_s"][i]):
            kind = EventKind.LANDED if flights["outcome"][i] == "ok" else EventKind.CRASHED
            end = base + flights["end_s"][i]
            events.append(Event(round(end * 1000), drone, kind, f"{label}: {flights['detail'][i]}"))
            if kind == EventKind.LANDED and flights["recharge_s"][i] > 0:
                events.append(Event(round((end + flights["recharge_s"][i]) * 1000), drone,
                                    EventKind.CHARGED, f"{label}: recharged on {flights['dst'][i]}"))
    order = np.lexsort((shifted["drone_id"], shifted["time_ms"]))
    shifted = {k: v[order] for k, v in shifted.items()}
    return write_recording(record, config.load_layout(), shifted,
                           events=sorted(events, key=lambda e: e.time_ms), app_id="skysim-dataset",
                           name=f"dataset {Path(out).name}")
