"""Writing figures: one way for every plot the project makes.

A figure is saved through a temporary file beside the target and renamed into place
(:func:`epds.core.atomic.atomic_path`), so a reader never sees half an image and a failed
save leaves the old file as it was. PNGs are written at :data:`PNG_DPI` (print resolution);
PDF and SVG are vector files for a paper.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from epds.core.atomic import atomic_path, check_writable
from epds.core.errors import ConfigError

FORMATS = (".png", ".pdf", ".svg")
"""File types the plots are written as; the first is the default."""

FORMAT_NAMES = tuple(suffix.lstrip(".") for suffix in FORMATS)
"""The same, as a ``--format`` option takes them."""

DEFAULT_FORMAT = FORMAT_NAMES[0]

PNG_DPI = 300
"""Resolution of every PNG, recorded in its pHYs chunk."""

FORMAT_HELP = f"figure file type: {', '.join(FORMAT_NAMES)} (default {DEFAULT_FORMAT}; PNG at {PNG_DPI} dpi)"
"""Help text of every ``--format`` option."""


def figure_suffix(fmt: str | None) -> str:
    """The file suffix of a figure format (``"pdf"`` or ``".pdf"`` -> ``".pdf"``; None: the default)."""
    name = DEFAULT_FORMAT if fmt is None else str(fmt).lower().lstrip(".")
    if name not in FORMAT_NAMES:
        raise ConfigError(f"figure format {fmt!r} is not one of {', '.join(FORMAT_NAMES)}")
    return f".{name}"


def add_format_option(parser) -> None:
    """Add ``--format png|pdf|svg`` to an ``argparse`` parser whose command writes figures into a folder."""
    parser.add_argument("--format", dest="figure_format", choices=FORMAT_NAMES, default=DEFAULT_FORMAT,
                        help=FORMAT_HELP)


def figure_path(path: str | Path, fmt: str | None = None) -> Path:
    """Where a one-file figure goes (``--out`` with ``--format``): ``path`` itself without a
    format, its suffix naming the file type; with one, ``path`` with that format's suffix added
    where it has none, and ConfigError where the two name different types."""
    path = Path(path)
    if fmt is None:
        return path
    suffix = figure_suffix(fmt)
    given = path.suffix.lower()
    if given not in FORMATS:
        return path.with_name(path.name + suffix)
    if given != suffix:
        raise ConfigError(f"--out {path} names a {given.lstrip('.')} file but --format is {suffix.lstrip('.')}; "
                          f"give an --out ending in {suffix}, or leave --format out")
    return path


def check_figure_path(path: str | Path, inputs: Iterable[str | Path] = ()) -> Path:
    """``path`` if a figure can be written there (a known suffix, none of the command's
    ``inputs``: :func:`epds.core.atomic.check_writable`), else ConfigError: checked before the
    work that draws it."""
    return check_writable(path, FORMATS, "plot file", inputs)


def save_figure(figure, path: str | Path, *, tight: bool = False) -> Path:
    """Write a matplotlib figure to ``path`` atomically, as the file type its suffix names."""
    path = check_figure_path(path)
    kind = path.suffix.lower().lstrip(".")
    with atomic_path(path) as tmp:
        figure.savefig(tmp, format=kind, dpi=PNG_DPI, bbox_inches="tight" if tight else None)
    return path


def plain_log(ax, axis: str = "y") -> None:
    """A log ``axis`` ("x" or "y") of ``ax`` labelled 0.5, 1, 2, 5, 10 ... instead of powers of ten."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    getattr(ax, f"set_{axis}scale")("log")
    scale = getattr(ax, f"{axis}axis")
    scale.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    scale.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    scale.set_minor_formatter(NullFormatter())


def text_colour_on(rgba) -> str:
    """Black or white, whichever reads on a cell of colour ``rgba`` (by its relative luminance)."""
    r, g, b = (c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4 for c in tuple(rgba)[:3])
    return "black" if 0.2126 * r + 0.7152 * g + 0.0722 * b > 0.179 else "white"
