"""The outputs of ``pamcts reproduce``: CSV files, markdown tables and matplotlib figures.

Everything here is computed from the finished chunks; nothing is run. Kept apart from the driver
so that a report can be rewritten from a results folder without re-running a cell.

The package, by job: :mod:`~agent.experiments.reproduce_report.common`,
:mod:`~agent.experiments.reproduce_report.table1`, :mod:`~agent.experiments.reproduce_report.extras`,
:mod:`~agent.experiments.reproduce_report.figures`, :mod:`~agent.experiments.reproduce_report.outputs`.
"""

from agent.experiments.reproduce_report.common import (  # noqa: F401
    METHOD_NAMES,
    _alpha_of,
    _episodes_csv,
    _fmt,
    _paper_mean,
    _sweeps_csv,
    optimum,
)
from agent.experiments.reproduce_report.extras import _noisy, _runtime  # noqa: F401
from agent.experiments.reproduce_report.figures import _figures, _plt, _save  # noqa: F401
from agent.experiments.reproduce_report.outputs import write_outputs  # noqa: F401
from agent.experiments.reproduce_report.table1 import (  # noqa: F401
    _bell_text,
    _selection_quality,
    _stat,
    _table1,
    _table_pamcts,
    _tabular_extra,
    _verdict,
)

__all__ = ["METHOD_NAMES", "optimum", "write_outputs"]
