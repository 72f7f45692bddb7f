"""Figures, drawn and saved one way: matplotlib on its file-only backend (imported on first use, so
that commands which draw nothing do not pay for it), tight layout, PNG at :data:`DPI`, figure closed."""

from __future__ import annotations

import base64
import io
import os

#: resolution of every saved figure
DPI = 110


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: str | os.PathLike):
    """Lay ``fig`` out tightly, write it to ``path`` as PNG and close it; returns ``path``."""
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    pyplot().close(fig)
    return path


def figure_data_uri(fig) -> str:
    """Lay ``fig`` out tightly and close it; returns it as a ``data:image/png;base64,…`` URI (for a page)."""
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    pyplot().close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")
