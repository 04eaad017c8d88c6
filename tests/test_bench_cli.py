"""`seedtool bench sim`: its figures, and the one that is the same by construction reported as such."""

from __future__ import annotations

import json

from inproc import cli


def test_one_worker_reports_the_per_core_figure_as_its_all_cores_one():
    """`--workers 1` measured the same thing twice at different moments of a loaded machine's day and
    reported a parallel efficiency of 1.38-1.48, an all-cores speed above the per-core one."""
    outcome = cli("bench", "sim", "--workers", "1", "--episodes", "1", "--seconds", "5", "--engine", "compiled",
                  "--json")
    assert outcome.code == 0, outcome
    (m,) = json.loads(outcome.out)["engines"]
    assert m["workers"] == 1 and m["speed_factor_all_cores"] == m["speed_factor_per_core"] > 0
    assert m["parallel_efficiency"] == 1.0
