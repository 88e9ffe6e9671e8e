"""Logs that claim what they do not hold are refused by the one reader (epds.core.logs), naming what
is wrong; a replay's outcome and detail come from one judgement; a flight given twice counts once."""

from __future__ import annotations

import json
import os
import re

import numpy as np
import pytest

from epds.cli import main as epds_main
from epds.core.errors import ConfigError
from epds.core.events import EventKind
from epds.core.logs import read_columns, standardise_columns
from epds.core.paths import shipped
from epds.ecp.data import load_config, load_logs
from skysim.campaign.log_replay import FlightPhases, LoggedFlight, read_log, replay_outcome

MODEL = shipped("data", "models", "default")


def _rows(count: int = 50) -> list[list[float]]:
    """A short mission: t (s), x, y, z, vbat every 100 ms, up between rows 11 and 39."""
    return [[round(0.1 * i, 1), 0.0, 0.01 * min(i, 30), 0.3 if 10 < i < 40 else 0.0, round(4.1 - 0.002 * i, 4)]
            for i in range(count)]


def _mission(count_ground: int = 20, count_up: int = 200, count_landed: int = 30) -> list[list[float]]:
    """A mission long enough to be scored: on the floor, 200 rows at 0.5 m sagging 3.9 to 3.8 V, landed."""
    up = [round(3.9 - 0.1 * i / (count_up - 1), 5) for i in range(count_up)]
    rows = [[round(0.1 * i, 2), 0.0, 0.0, 0.0, 3.95] for i in range(count_ground)]
    rows += [[round(0.1 * (count_ground + i), 2), 0.01 * i, 0.0, 0.5, v] for i, v in enumerate(up)]
    rows += [[round(0.1 * (count_ground + count_up + i), 2), 2.0, 0.0, 0.02, 3.85] for i in range(count_landed)]
    return rows


def _write(path, header: str, rows) -> str:
    path.write_text(header + "\n" + "".join(",".join(str(v) for v in row) + "\n" for row in rows))
    return str(path)


def _standard(path) -> dict:
    return standardise_columns(read_columns(path), str(path), required=("x", "y", "z"))


@pytest.mark.parametrize("header, named", [
    ("time_s,x,y,z,vbat,vbat", "column 'vbat' appears 2 times in the header"),
    ("time_s,x,y,z,vbat,pm.vbat", "columns 'vbat' and 'pm.vbat' both give vbat"),
    ("time_s,x,y,z,vbat,battery_voltage (V)", "columns 'vbat' and 'battery_voltage (V)' both give vbat"),
    ("time_s,x,y,z_m,vbat,z", "columns 'z_m' and 'z' both give z"),
])
def test_a_column_given_twice_is_refused_by_name(tmp_path, header, named):
    path = _write(tmp_path / "twice.csv", header, [row + [3.0] for row in _rows()])
    with pytest.raises(ConfigError, match=re.escape(named)):
        _standard(path)


def test_two_clocks_are_refused_by_name(tmp_path):
    rows = [[row[0], row[0] * 1000 + 5000, *row[1:]] for row in _rows()]
    path = _write(tmp_path / "clocks.csv", "time_s,timestamp,x,y,z,vbat", rows)
    with pytest.raises(ConfigError, match="columns 'time_s' and 'timestamp' both give the time"):
        _standard(path)


@pytest.mark.parametrize("change, said", [
    (lambda rows: rows.__setitem__(21, [2.0, *rows[21][1:]]), r"repeats 2 s at row 22 \(line 23 of a CSV\) after 2 s"),
    (lambda rows: rows.__setitem__(21, [1.5, *rows[21][1:]]),
     r"runs back to 1\.5 s at row 22 \(line 23 of a CSV\) after 2 s at row 21"),
    (lambda rows: [row.__setitem__(0, round(row[0] - 2.0, 1)) for row in rows[25:]],
     r"runs back to 0\.5 s at row 26 \(line 27 of a CSV\) after 2\.4 s at row 25"),
])
def test_time_that_stands_still_or_runs_back_is_refused_at_its_first_row(tmp_path, change, said):
    rows = _rows()
    change(rows)
    path = _write(tmp_path / "clock.csv", "time_s,x,y,z,vbat", rows)
    with pytest.raises(ConfigError, match=said):
        _standard(path)
    with pytest.raises(ConfigError, match=said):
        read_log(path)


def test_a_clock_that_restarts_for_the_next_flight_is_that_flights_own(tmp_path):
    rows = [[0, *row] for row in _rows()] + [[1, *row] for row in _rows()]
    table = _standard(_write(tmp_path / "two.csv", "flight_id,time_s,x,y,z,vbat", rows))
    assert len(table["time_s"]) == 100 and table["time_s"][50] == 0.0
    with pytest.raises(ConfigError, match="holds 2 flights .*a replay flies one"):
        read_log(tmp_path / "two.csv")


def test_a_vbat_column_without_readings_is_refused_saying_how_many(tmp_path):
    empty = _write(tmp_path / "nan.csv", "time_s,x,y,z,vbat", [row[:4] + ["nan"] for row in _rows()])
    with pytest.raises(ConfigError, match=r"vbat has 0 finite reading\(s\) in 50 rows"):
        _standard(empty)
    one = [row[:4] + ["nan"] for row in _rows()]
    one[7][4] = 4.0
    with pytest.raises(ConfigError, match=r"vbat has 1 finite reading\(s\) in 50 rows; comparing it with the "
                                          r"simulated vbat needs at least 2"):
        read_log(_write(tmp_path / "one.csv", "time_s,x,y,z,vbat", one))


def test_missing_readings_are_counted_and_an_infinite_one_refused(tmp_path):
    rows = _rows()
    rows[30][4] = ""
    rows[31][3] = ""
    flight = read_log(_write(tmp_path / "gaps.csv", "time_s,x,y,z,vbat", rows))
    assert flight.missing_rows == {"position": 1, "vbat": 1}
    rows[30][4] = "-inf"
    with pytest.raises(ConfigError, match=r"column 'vbat' holds -inf at row 31 \(line 32 of a CSV\), one of 1"):
        read_log(_write(tmp_path / "inf.csv", "time_s,x,y,z,vbat", rows))


def test_a_position_no_positioning_system_gives_is_refused(tmp_path):
    rows = [row[:3] + [1e6 + row[3], row[4]] for row in _rows()]
    with pytest.raises(ConfigError, match="column 'z' reads 1e\\+06 m, more than the 1000 m"):
        read_log(_write(tmp_path / "far.csv", "time_s,x,y,z,vbat", rows))


def _flight(z_end: float) -> LoggedFlight:
    times = np.arange(40) * 0.1
    z = np.where(times > 1.0, 0.5, 0.0)
    z[-10:] = z_end
    return LoggedFlight(times, np.column_stack([np.zeros(40), np.zeros(40), z]), None, "test")


class _Event:
    def __init__(self, kind, detail=""):
        self.kind, self.detail = kind, detail


@pytest.mark.parametrize("ends_on_floor, events, sim_end, outcome, detail", [
    (True, [EventKind.LANDED], 0.0, "ok", "landed on the floor, where the log lands"),
    (True, [], 0.5, "crash", "did not come down"),
    (False, [EventKind.LANDED], 0.48, "ok", "in the air at the log's end"),
    (False, [EventKind.LANDED], 0.0, "crash", "ends 0.00 m above the floor, where the logged drone ends 0.50 m"),
    (False, [EventKind.CRASHED], 0.5, "crash", "hit the marker"),
])
def test_a_replays_outcome_and_detail_come_from_one_judgement(ends_on_floor, events, sim_end, outcome, detail):
    """The end of a plan in the air is no landing: the detail says what the outcome judged."""
    flight = _flight(0.0 if ends_on_floor else 0.5)
    phases = FlightPhases(5, 35 if ends_on_floor else None, "take-off", ends_on_floor)
    sim_z = np.full(40, 0.03)
    sim_z[-5:] = 0.03 + sim_end
    got = replay_outcome(flight, phases, [_Event(k, "hit the marker") for k in events], sim_z)
    assert got[0] == outcome and detail in got[1]


def test_the_same_log_given_twice_counts_as_one_flight(tmp_path, capsys):
    path = _write(tmp_path / "mission.csv", "t,x,y,z,vbat", _mission())
    copy = tmp_path / "copy.csv"
    copy.write_bytes(open(path, "rb").read())
    dataset = load_logs([path, str(copy), path], load_config())
    assert dataset.report["flights"] == 1 and dataset.report["flights_repeated"] == 2
    assert epds_main(["evaluate", "--model", str(MODEL), "--csv", path, path, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["flights"] == 1 and "1 flight(s) given again in another file counted once" in out["evaluated_on"]


def test_a_folder_or_a_pipe_given_as_a_log_is_named_for_what_it_is(tmp_path, capsys):
    os.mkfifo(tmp_path / "pipe.csv")
    for given, said in ((tmp_path, "is a folder, not a file"), (tmp_path / "pipe.csv", "is a named pipe (FIFO)")):
        assert epds_main(["predict", "--model", str(MODEL), "--telemetry", str(given), "--segment-s", "20"]) == 2
        assert epds_main(["evaluate", "--model", str(MODEL), "--csv", str(given)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 2 and "does not exist" not in err
    assert err.count("is a named pipe (FIFO), not a regular file") == 2
