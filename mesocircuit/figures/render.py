"""Matplotlib figures as file bytes (PNG, SVG: the same data give the same bytes) and user text made safe
for them. Every module that draws (figures/draw.py, experiments/plots.py, experiments/compare.py)
renders through this one, which imports nothing of the package."""

from __future__ import annotations

import io
import sys

import matplotlib

# headless by default; a session that already chose a backend (pyplot imported) keeps it, since
# switching would close its figures. The drawing uses Figure + the Agg canvas either way.
if "matplotlib.pyplot" not in sys.modules:
    matplotlib.use("Agg")

from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402

__all__ = ["render", "plain_text"]


def render(fig, fmt: str, dpi: int) -> bytes:
    """`fig` (a matplotlib Figure) as `fmt` ("png", "svg") bytes at `dpi`."""
    buf = io.BytesIO()
    # text stays text in the SVG (searchable, smaller); no date, so equal data give equal bytes
    with matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": "mesocircuit"}):
        FigureCanvasAgg(fig)
        fig.savefig(buf, format=fmt, dpi=dpi, metadata={"Date": None} if fmt == "svg" else None)
    return buf.getvalue()


def plain_text(text) -> str:
    """A user's string (a plant name is a file's stem) as matplotlib text shown as typed: every `$`
    escaped, so that no part of it is parsed as mathtext (an unknown TeX command there is an error
    when the figure is drawn). Matplotlib reads a backslash literally outside math, except before `$`."""
    return str(text).replace("$", r"\$")
