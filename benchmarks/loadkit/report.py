"""Writing a benchmark's report and figures (matplotlib, imported only where a figure is made)."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any


def pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def write_report(report: dict[str, Any], path: Path, figures: Callable[[], list[str]] | None) -> dict[str, Any]:
    """Write ``report`` as JSON to ``path``; then, if ``figures`` is given, draw them and write it again with
    their paths (the numbers are on disk even if drawing fails). Returns ``report``."""
    path.write_text(json.dumps(report, indent=1) + "\n")
    if figures is not None:
        report["figures"] = figures()
        path.write_text(json.dumps(report, indent=1) + "\n")
    return report


def save_figure(fig: Any, path: str) -> str:
    """Lay out, write (110 dpi) and close one figure; returns its path."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    pyplot().close(fig)
    return path


# -------------------------------------------------------------------------------------------- CLI
def brief(report: dict[str, Any]) -> dict[str, Any]:
    """The report without its time series (what ``--json`` prints)."""
    return {k: v for k, v in report.items() if k not in ("rss_series", "status_series", "series")}


__all__ = ["brief", "pyplot", "save_figure", "write_report"]
