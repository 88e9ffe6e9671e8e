"""The one telemetry schema, shared by the simulator, the dataset, and the predictor.

Rows are sampled every 100 ms per drone, with the attributes of the paper's dataset table
(time, position, attitude, vbat, wind speed and direction, distance, location role, drone id,
location) plus the battery's true terminal voltage, current and state of charge.

Conventions: x points East, y North, z up (metres). Angles are radians for attitude and
compass degrees for wind: ``wind_dir_deg`` is where the wind comes *from* (0 = North,
90 = East), and ``wind_rel_deg`` is that direction relative to the drone's course
(0 = head wind, 180 = tail wind).

Tables are columnar: a ``dict[str, numpy.ndarray]`` with one entry per column below.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from epds.core.atomic import atomic_path
from epds.core.errors import ConfigError
from epds.core.logs import check_log_file, check_width

TELEMETRY_PERIOD_S = 0.1
"""Sampling interval of telemetry (the paper's 100 ms)."""

LOC_ROLES = ("start", "fly", "destination")
PHASES = ("takeoff", "hover", "cruise", "descend", "landed", "charging", "crashed")


@dataclass(frozen=True)
class Column:
    name: str
    dtype: str
    unit: str
    description: str


SCHEMA: tuple[Column, ...] = (
    Column("time_ms", "int64", "ms", "simulated time since the start of the run"),
    Column("drone_id", "int32", "", "drone identifier"),
    Column("flight_id", "int32", "", "flight (route) identifier, unique within a run"),
    Column("segment", "int32", "", "index of the segment within the flight's route"),
    Column("x", "float64", "m", "position, East"),
    Column("y", "float64", "m", "position, North"),
    Column("z", "float64", "m", "position, up"),
    Column("vx", "float64", "m/s", "velocity, East"),
    Column("vy", "float64", "m/s", "velocity, North"),
    Column("vz", "float64", "m/s", "velocity, up"),
    Column("roll", "float64", "rad", "attitude, roll"),
    Column("pitch", "float64", "rad", "attitude, pitch"),
    Column("yaw", "float64", "rad", "attitude, yaw"),
    Column("vbat", "float64", "V", "battery voltage as the firmware reports it (10-bit ADC)"),
    Column("v_terminal", "float64", "V", "true terminal voltage of the cell"),
    Column("current_a", "float64", "A", "current drawn from the cell; negative while charging"),
    Column("soc", "float64", "", "state of charge, 0..1"),
    Column("charging", "bool", "", "the drone is on a pad that is charging it"),
    Column("payload_g", "float64", "g", "package mass carried"),
    Column("wind_speed_kmh", "float64", "km/h", "wind speed at the drone"),
    Column("wind_dir_deg", "float64", "deg", "global direction the wind comes from (0 = N)"),
    Column("wind_rel_deg", "float64", "deg", "wind direction relative to course (0 = head)"),
    Column("distance_m", "float64", "m", "distance travelled since the segment's take-off"),
    Column("loc_role", "str", "", "role of the current location: start, fly, destination"),
    Column("location", "str", "", "node id while on a node, 'A-B' while on segment A->B"),
    Column("phase", "str", "", "flight phase: " + ", ".join(PHASES)),
)

COLUMN_NAMES = tuple(c.name for c in SCHEMA)
_BY_NAME = {c.name: c for c in SCHEMA}


def empty_table() -> dict[str, np.ndarray]:
    """A table with every column and no rows."""
    return {c.name: np.empty(0, dtype=_numpy_dtype(c.dtype)) for c in SCHEMA}


def _numpy_dtype(dtype: str):
    return object if dtype == "str" else np.dtype(dtype)


def validate_table(table: dict[str, np.ndarray]) -> int:
    """Check that a table has exactly the schema's columns of equal length; return its rows."""
    missing = [n for n in COLUMN_NAMES if n not in table]
    extra = [n for n in table if n not in _BY_NAME]
    if missing or extra:
        raise ConfigError(
            f"telemetry table does not match the schema: missing {missing}, unexpected {extra}; "
            "build tables with epds.core.telemetry.empty_table() or concat_tables()"
        )
    lengths = {n: len(table[n]) for n in COLUMN_NAMES}
    if len(set(lengths.values())) > 1:
        raise ConfigError(f"telemetry columns have unequal lengths: {lengths}")
    return next(iter(lengths.values()))


def concat_tables(tables: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Concatenate tables column by column, in order."""
    if not tables:
        return empty_table()
    out = {}
    for c in SCHEMA:
        parts = [t[c.name] for t in tables]
        out[c.name] = np.concatenate(parts).astype(_numpy_dtype(c.dtype), copy=False)
    return out


def to_arrow(table: dict[str, np.ndarray]):
    import pyarrow as pa

    validate_table(table)
    arrays, fields = [], []
    for c in SCHEMA:
        if c.dtype == "str":
            arr = pa.array([str(v) for v in table[c.name]], type=pa.string())
        else:
            arr = pa.array(np.asarray(table[c.name], dtype=c.dtype))
        arrays.append(arr)
        fields.append(pa.field(c.name, arr.type, metadata={"unit": c.unit, "doc": c.description}))
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields))


def check_table_path(path: str | Path) -> Path:
    """Fail early (before a run) on a telemetry path this module cannot write."""
    path = Path(path)
    if path.suffix.lower() not in (".parquet", ".csv"):
        raise ConfigError(f"telemetry file {path} must end in .parquet or .csv")
    return path


def write_table(table: dict[str, np.ndarray], path: str | Path) -> Path:
    """Write a telemetry table to ``.parquet`` or ``.csv`` atomically (temp file + rename)."""
    path = check_table_path(path)
    with atomic_path(path) as tmp:
        if path.suffix.lower() == ".parquet":
            import pyarrow.parquet as pq

            pq.write_table(to_arrow(table), tmp, compression="zstd")
        else:
            rows = validate_table(table)
            with open(tmp, "w", newline="") as fh:
                writer = csv.writer(fh)
                writer.writerow(COLUMN_NAMES)
                cols = [_format_column(c, table[c.name]) for c in SCHEMA]
                for i in range(rows):
                    writer.writerow([col[i] for col in cols])
    return path


def _format_column(column: Column, values: np.ndarray) -> list[str]:
    if column.dtype == "float64":
        return [repr(float(v)) for v in values]
    if column.dtype == "bool":
        return ["1" if v else "0" for v in values]
    return [str(v) for v in values]


def read_table(path: str | Path) -> dict[str, np.ndarray]:
    """Read a telemetry table written by :func:`write_table`; a file that is not one (missing,
    truncated, binary, malformed rows) is a ConfigError naming it."""
    path = Path(path)
    check_log_file(path)
    suffix = path.suffix.lower()
    if suffix not in (".parquet", ".csv"):
        raise ConfigError(f"telemetry file {path} must end in .parquet or .csv")
    try:
        table = _read_parquet(path) if suffix == ".parquet" else _read_csv(path)
        for c in SCHEMA:
            if c.name in table:
                table[c.name] = np.asarray(table[c.name]).astype(_numpy_dtype(c.dtype), copy=False)
    except ConfigError:
        raise
    except (OSError, ValueError, IndexError, csv.Error) as exc:
        raise ConfigError(f"telemetry file {path} cannot be read ({' '.join(str(exc).split())[:200]}); "
                          "it is damaged or not a telemetry table") from exc
    validate_table(table)
    return table


def _read_parquet(path: Path) -> dict[str, np.ndarray]:
    import pyarrow.parquet as pq

    check_width(pq.read_schema(path).names, f"telemetry file {path}")
    arrow = pq.read_table(path)
    return {n: arrow.column(n).to_numpy(zero_copy_only=False) for n in arrow.column_names}


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None:
            raise ConfigError(f"telemetry file {path} is empty")
        check_width(header, f"telemetry file {path}")
        rows = list(reader)
    table = {}
    for j, name in enumerate(header):
        raw = [r[j] for r in rows]
        col = _BY_NAME.get(name)
        if col is None or col.dtype == "str":
            table[name] = np.array(raw, dtype=object)
        elif col.dtype == "bool":
            table[name] = np.array([v in ("1", "True", "true") for v in raw], dtype=bool)
        else:
            table[name] = np.array(raw, dtype=col.dtype) if raw else np.empty(0, col.dtype)
    return table
