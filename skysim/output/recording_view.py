"""A picture of a Rerun recording, drawn from the recording itself.

Rerun has no headless screenshot, so a run reviewed where no viewer opens is read back with
Rerun's own reader (:func:`skysim.output.recording.read_recording_chunks`) and drawn with
matplotlib: the city's buildings (the parts of the ``world/city`` mesh), the pads coloured by
their last status (the classes of the pads' annotation context), and each drone's whole trail
in its recording colour, seen obliquely from the blueprint's camera beside a top-down map.
Everything drawn is what the file holds, so the picture shows what the viewer would.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle
from matplotlib.ticker import MaxNLocator

from epds.core.errors import ConfigError
from epds.core.figures import save_figure
from skysim.output.recording import (
    RecordingChunks,
    last_values,
    read_recording_chunks,
    summarize_recording,
    unpack_rgb,
)

FIGURE_SIZE_IN = (9.4, 4.6)
"""Width and height of the picture: two panels that still read at a README's width."""

DEFAULT_VIEW = (35.0, -115.0)
"""Elevation and azimuth (degrees) of the oblique view of a recording without a blueprint
camera: from the south-west and above, as the blueprint's camera looks."""

LIGHT = np.array((-0.45, -0.75, 0.5)) / np.linalg.norm((-0.45, -0.75, 0.5))
"""Where the light comes from, so the walls of a building can be told apart."""

TRAIL_WIDTH = 0.9
SKYWAY_ALPHA = 0.35
PAD_SIZE = 26

_TRAILS = "world/trails/drone_"
_ROOF_NORMAL_Z = 0.9


@dataclass(frozen=True)
class Block:
    """One box of the city mesh (a building or the ground slab): its corners and colours."""

    lower: tuple[float, float, float]
    upper: tuple[float, float, float]
    roof_rgb: tuple[int, int, int]
    wall_rgb: tuple[int, int, int]


@dataclass(frozen=True)
class Pad:
    """A pad, its position and the status of its last row (the annotation class's label)."""

    label: str
    position: tuple[float, float, float]
    status: str
    rgb: tuple[int, int, int]


@dataclass(frozen=True)
class Trail:
    """A drone's trail: the end of each step's strip, in time order, and its colour."""

    drone_id: int
    time_ms: np.ndarray
    positions: np.ndarray
    rgb: tuple[int, int, int]


@dataclass(frozen=True)
class RecordingScene:
    """What the picture draws, as read from a recording."""

    name: str
    buildings: list[Block]
    ground: Block | None
    nodes: dict[str, tuple[float, float, float]]
    skyways: list[np.ndarray]
    skyway_rgb: tuple[int, int, int]
    pads: list[Pad]
    pad_classes: dict[int, tuple[str, tuple[int, int, int]]]
    trails: dict[int, Trail]
    eye: dict[str, list[float]]


def read_recording_scene(path: str | Path) -> RecordingScene:
    """The city, pads and trails of the ``.rrd`` at ``path``; ConfigError for a missing file, a
    file that is no Rerun recording, and a recording without drones or without a city."""
    recording = read_recording_chunks(path)
    summary = summarize_recording(recording)
    static, timed = _values_by_entity(recording)
    trails = _trails(static, timed)
    if not trails:
        raise ConfigError(f"{recording.path} holds no drone trails ({_TRAILS}N); record a run that flies "
                          "drones, e.g. skysim run demo --record FILE.rrd")
    if "Mesh3D:vertex_positions" not in static.get("world/city", {}):
        raise ConfigError(f"{recording.path} holds no city mesh (world/city); draw a recording that "
                          "skysim wrote (skysim run, fly, demo or dataset with --record)")
    city = static["world/city"]
    blocks = _blocks(np.asarray(city["Mesh3D:vertex_positions"], dtype=np.float64),
                     np.asarray(city["Mesh3D:triangle_indices"], dtype=np.int64).reshape(-1, 3),
                     np.asarray(city["Mesh3D:vertex_normals"], dtype=np.float64),
                     [unpack_rgb(packed) for packed in city["Mesh3D:vertex_colors"]])
    ground = [block for block in blocks if block.upper[2] <= 1e-9]
    nodes = static.get("world/nodes", {})
    skyways = static.get("world/skyways", {})
    pad_classes = summary["annotations"].get("world/pads", {})
    return RecordingScene(
        name=summary["recording_name"] or recording.path.stem,
        buildings=[block for block in blocks if block.upper[2] > 1e-9],
        ground=ground[0] if ground else None,
        nodes={label: tuple(position) for label, position in
               zip(nodes.get("Points3D:labels", []), nodes.get("Points3D:positions", []))},
        skyways=[np.asarray(strip, dtype=np.float64) for strip in skyways.get("LineStrips3D:strips", [])],
        skyway_rgb=unpack_rgb(skyways["LineStrips3D:colors"][0]) if skyways.get("LineStrips3D:colors")
        else (120, 200, 255),
        pads=_pads(static.get("world/pads", {}), timed.get("world/pads", []), pad_classes),
        pad_classes=pad_classes,
        trails=trails,
        eye=summary["eye"],
    )


def _values_by_entity(recording: RecordingChunks) -> tuple[dict[str, dict], dict[str, list]]:
    """Static values per entity (component -> last value) and the record batches of its rows on
    the timeline."""
    static: dict[str, dict] = {}
    timed: dict[str, list] = {}
    for chunk in recording.chunks:
        entity = chunk.entity_path.lstrip("/")
        if entity.startswith("__") or not chunk.num_rows:
            continue
        if chunk.is_static:
            names = [name for name in chunk.to_record_batch().schema.names if ":" in name]
            static.setdefault(entity, {}).update(last_values(chunk, names))
        else:
            timed.setdefault(entity, []).append(chunk.to_record_batch())
    return static, timed


def _times_ms(batch) -> np.ndarray:
    """``sim_time`` of each row in milliseconds."""
    return batch.column("sim_time").cast(pa.int64()).to_numpy() // 1_000_000


def _offsets(array) -> np.ndarray:
    offsets = array.offsets.to_numpy()
    return offsets - offsets[0]


def _trails(static: dict[str, dict], timed: dict[str, list]) -> dict[int, Trail]:
    """Each drone's trail: the last point of each row's strip (a row is one telemetry step)."""
    trails = {}
    for entity, batches in timed.items():
        if not entity.startswith(_TRAILS) or not entity[len(_TRAILS):].isdigit():
            continue
        times, points = [], []
        for batch in batches:
            if "LineStrips3D:strips" not in batch.schema.names:
                continue
            rows = batch.column("LineStrips3D:strips")
            strips = rows.flatten()
            ends = _offsets(strips)[_offsets(rows)[1:]] - 1
            corners = strips.flatten().flatten().to_numpy(zero_copy_only=False).reshape(-1, 3)
            times.append(_times_ms(batch))
            points.append(corners[ends])
        if not times:
            continue
        time_ms = np.concatenate(times)
        order = np.argsort(time_ms, kind="stable")
        colors = static.get(entity, {}).get("LineStrips3D:colors")
        drone_id = int(entity[len(_TRAILS):])
        trails[drone_id] = Trail(drone_id, time_ms[order], np.concatenate(points)[order].astype(np.float64),
                                 unpack_rgb(colors[0]) if colors else (0, 0, 0))
    return dict(sorted(trails.items()))


def _pads(static: dict, batches: list, classes: dict[int, tuple[str, tuple[int, int, int]]]) -> list[Pad]:
    """The pads with the class of their latest status row (class 0 before any row)."""
    labels = static.get("Points3D:labels", [])
    positions = static.get("Points3D:positions", [])
    latest, last_classes = None, np.zeros(len(labels), dtype=np.int64)
    for batch in batches:
        if "Points3D:class_ids" not in batch.schema.names:
            continue
        column = batch.column("Points3D:class_ids")
        for row, time_ms in enumerate(_times_ms(batch)):
            if latest is None or time_ms >= latest:
                latest, last_classes = time_ms, np.asarray(column[row].as_py(), dtype=np.int64)
    pads = []
    for label, position, class_id in zip(labels, positions, last_classes):
        status, rgb = classes.get(int(class_id), (f"class {class_id}", (128, 128, 128)))
        pads.append(Pad(label, tuple(position), status, rgb))
    return pads


def _blocks(corners: np.ndarray, triangles: np.ndarray, normals: np.ndarray,
            colors: list[tuple[int, int, int]]) -> list[Block]:
    """The mesh's connected parts (the city mesh is one box per building and the ground slab),
    each as its bounds with the colour of its upward faces (roof) and of the others (walls)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    points, vertex = np.unique(np.round(corners, 6), axis=0, return_inverse=True)
    faces = vertex.ravel()[triangles]
    edges = np.concatenate((faces[:, [0, 1]], faces[:, [1, 2]]))
    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(len(points),) * 2)
    _, part_of_point = connected_components(graph, directed=False)
    part_of_face = part_of_point[faces[:, 0]]
    roof = normals[triangles[:, 0], 2] > _ROOF_NORMAL_Z
    blocks = []
    for part in np.unique(part_of_face):
        members = np.flatnonzero(part_of_face == part)
        where = points[np.unique(faces[members])]
        roofs, walls = members[roof[members]], members[~roof[members]]
        roof_rgb = colors[triangles[roofs[0], 0]] if len(roofs) else colors[triangles[members[0], 0]]
        wall_rgb = colors[triangles[walls[0], 0]] if len(walls) else roof_rgb
        blocks.append(Block(tuple(where.min(axis=0)), tuple(where.max(axis=0)), roof_rgb, wall_rgb))
    return sorted(blocks, key=lambda block: (block.lower, block.upper))


def draw_recording(scene: RecordingScene, path: str | Path) -> Path:
    """The scene as an oblique 3D view beside a top-down map, written to ``path`` (PNG, PDF or
    SVG by its suffix: :func:`epds.core.figures.save_figure`)."""
    figure = Figure(figsize=FIGURE_SIZE_IN, layout="constrained")
    FigureCanvasAgg(figure)
    grid = figure.add_gridspec(1, 2, width_ratios=(1.25, 1.0))
    oblique = figure.add_subplot(grid[0], projection="3d", computed_zorder=False)
    top = figure.add_subplot(grid[1])
    _draw_oblique(oblique, scene)
    _draw_top(top, scene)
    start_ms = min(int(trail.time_ms[0]) for trail in scene.trails.values())
    end_ms = max(int(trail.time_ms[-1]) for trail in scene.trails.values())
    figure.suptitle(f"{scene.name} · {len(scene.trails)} drones, {(end_ms - start_ms) / 1000:.0f} s simulated"
                    " · pads at their last status", fontsize=10)
    pads = [Line2D([], [], ls="", marker="o", ms=6, mfc=_colour(rgb), mec="black", mew=0.5, label=label)
            for _, (label, rgb) in sorted(scene.pad_classes.items())]
    drones = [Line2D([], [], color=_colour(trail.rgb), lw=1.5, label=f"drone {drone_id}")
              for drone_id, trail in scene.trails.items()]
    if pads:
        figure.legend(handles=pads, loc="outside lower center", ncol=len(pads), fontsize=7, frameon=False,
                      title="pads", title_fontsize=7)
    top.legend(handles=drones, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7, frameon=False,
               handlelength=1.5, title="trails", title_fontsize=7)
    return save_figure(figure, path)


def _colour(rgb: tuple[int, int, int], shade: float = 1.0) -> tuple[float, float, float]:
    return tuple(min(1.0, shade * channel / 255) for channel in rgb)


def _extent(scene: RecordingScene) -> tuple[np.ndarray, np.ndarray]:
    """The lower and upper corners of everything drawn."""
    boxes = [block for block in (*scene.buildings, scene.ground) if block is not None]
    points = [np.array([block.lower, block.upper]) for block in boxes]
    points += [trail.positions for trail in scene.trails.values()]
    points += [np.array([pad.position for pad in scene.pads]).reshape(-1, 3)]
    stacked = np.vstack(points)
    lower, upper = stacked.min(axis=0), stacked.max(axis=0)
    lower[2] = 0.0
    return lower, upper


def _box_faces(block: Block) -> list[tuple[np.ndarray, np.ndarray]]:
    """(corners, outward normal) of the roof and the four walls of a box."""
    (x0, y0, z0), (x1, y1, z1) = block.lower, block.upper
    return [
        (np.array([(x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)]), np.array((0, 0, 1))),
        (np.array([(x0, y0, z0), (x1, y0, z0), (x1, y0, z1), (x0, y0, z1)]), np.array((0, -1, 0))),
        (np.array([(x1, y0, z0), (x1, y1, z0), (x1, y1, z1), (x1, y0, z1)]), np.array((1, 0, 0))),
        (np.array([(x1, y1, z0), (x0, y1, z0), (x0, y1, z1), (x1, y1, z1)]), np.array((0, 1, 0))),
        (np.array([(x0, y1, z0), (x0, y0, z0), (x0, y0, z1), (x0, y1, z1)]), np.array((-1, 0, 0))),
    ]


def _view_angles(eye: dict[str, list[float]]) -> tuple[float, float]:
    """Elevation and azimuth (degrees) of the camera looking from ``position`` at ``look_target``."""
    if not {"position", "look_target"} <= set(eye):
        return DEFAULT_VIEW
    dx, dy, dz = np.subtract(eye["position"], eye["look_target"])
    return math.degrees(math.atan2(dz, math.hypot(dx, dy))), math.degrees(math.atan2(dy, dx))


def _draw_oblique(ax, scene: RecordingScene) -> None:
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    lower, upper = _extent(scene)
    if scene.ground is not None:
        (x0, y0, _), (x1, y1, z1) = scene.ground.lower, scene.ground.upper
        ax.add_collection3d(Poly3DCollection([[(x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)]],
                                             facecolors=[_colour(scene.ground.roof_rgb, 1.6)], alpha=0.35,
                                             edgecolors="none"))
    faces, shades = [], []
    for block in scene.buildings:
        for corners, normal in _box_faces(block):
            faces.append(corners)
            rgb = block.roof_rgb if normal[2] > 0 else block.wall_rgb
            shades.append((*_colour(rgb, 0.6 + 0.55 * max(0.0, float(normal @ LIGHT))), 1.0))
    ax.add_collection3d(Poly3DCollection(faces, facecolors=shades, edgecolors=(0.2, 0.2, 0.2, 0.5),
                                         linewidths=0.3))
    for strip in scene.skyways:
        ax.plot(strip[:, 0], strip[:, 1], strip[:, 2], color=_colour(scene.skyway_rgb), lw=0.6,
                alpha=SKYWAY_ALPHA)
    for trail in scene.trails.values():
        ax.plot(*trail.positions.T, color=_colour(trail.rgb), lw=TRAIL_WIDTH)
    _draw_pads(ax, scene, three_d=True)
    elevation, azimuth = _view_angles(scene.eye)
    ax.view_init(elev=elevation, azim=azimuth)
    ax.set(xlim=(lower[0], upper[0]), ylim=(lower[1], upper[1]), zlim=(0.0, upper[2]))
    ax.set_box_aspect(tuple(np.maximum(upper - lower, 1e-6)), zoom=1.0)
    ax.set_xlabel("x, east (m)", fontsize=7, labelpad=-4)
    ax.set_ylabel("y, north (m)", fontsize=7, labelpad=-4)
    ax.set_zlabel("z (m)", fontsize=7, labelpad=0)
    ax.tick_params(labelsize=6, pad=-2)
    ax.zaxis.set_major_locator(MaxNLocator(4))
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_pane_color((1.0, 1.0, 1.0, 0.0))
        axis._axinfo["grid"].update(color=(0.85, 0.85, 0.85, 1.0), linewidth=0.4)
    ax.set_title("oblique view (the recording's camera)", fontsize=8)


def _draw_top(ax, scene: RecordingScene) -> None:
    lower, upper = _extent(scene)
    if scene.ground is not None:
        (x0, y0, _), (x1, y1, _) = scene.ground.lower, scene.ground.upper
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color=_colour(scene.ground.roof_rgb, 1.6),
                               alpha=0.35, lw=0))
    for block in sorted(scene.buildings, key=lambda block: block.upper[2]):
        (x0, y0, _), (x1, y1, _) = block.lower, block.upper
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, facecolor=_colour(block.roof_rgb),
                               edgecolor=_colour(block.wall_rgb, 0.6), lw=0.4))
    for strip in scene.skyways:
        ax.plot(strip[:, 0], strip[:, 1], color=_colour(scene.skyway_rgb), lw=0.6, alpha=SKYWAY_ALPHA)
    for trail in scene.trails.values():
        ax.plot(trail.positions[:, 0], trail.positions[:, 1], color=_colour(trail.rgb), lw=TRAIL_WIDTH)
    _draw_pads(ax, scene, three_d=False)
    for label, (x, y, _) in scene.nodes.items():
        ax.annotate(label, (x, y), xytext=(5, 5), textcoords="offset points", fontsize=7, weight="bold")
    ax.set(xlim=(lower[0], upper[0]), ylim=(lower[1], upper[1]), aspect="equal")
    ax.set_xlabel("x, east (m)", fontsize=7)
    ax.set_ylabel("y, north (m)", fontsize=7)
    ax.tick_params(labelsize=6)
    ax.set_title("top view", fontsize=8)


def _draw_pads(ax, scene: RecordingScene, three_d: bool) -> None:
    if not scene.pads:
        return
    where = np.array([pad.position for pad in scene.pads])
    colours = [_colour(pad.rgb) for pad in scene.pads]
    style = dict(s=PAD_SIZE, c=colours, edgecolors="black", linewidths=0.5, zorder=5)
    if three_d:
        ax.scatter(where[:, 0], where[:, 1], where[:, 2], depthshade=False, **style)
    else:
        ax.scatter(where[:, 0], where[:, 1], **style)
