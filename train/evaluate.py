"""Every policy on the same held-out worlds: ``csc evaluate`` (aliases of the experiment layer).

The runner, tables, files and plot are those of :mod:`csc_env.experiment` (the same as
``csc compare``); this module keeps the names ``train.evaluate`` has always exported.
"""

from __future__ import annotations

from functools import partial

from csc_env.experiment import EVALUATE_TABLE, METRICS, evaluate_policies
from csc_env.experiment import markdown_table as _markdown_table
from csc_env.experiment import write_evaluation as write_results

__all__ = ["METRICS", "evaluate_policies", "write_results", "markdown_table"]

#: Mean ± sd per policy as a Markdown table (the ``csc evaluate`` style).
markdown_table = partial(_markdown_table, **EVALUATE_TABLE)
