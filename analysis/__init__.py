"""analysis — run files → frequency data → describing functions, remnant, crossover,
fits, reports, cohorts.

Imports :mod:`hoid` and :mod:`experiment.runfile` only.  User guide: ``docs/analysis.md``;
the command line is ``python -m analysis {run,subject,batch,demo,import,export,bench}``.

The public names below are importable from ``analysis`` directly (loaded on first use);
everything else is reached through its module, and names that start with ``_`` are
internal.

Index
-----
Run files (:mod:`analysis.loading`)
    ``load_run``, ``select_runs``, ``MeasurementRun``.
One condition, one subject (:mod:`analysis.subject`)
    ``analyse_condition``, ``analyse_subject``, ``ConditionResult``, ``SubjectResult``.
Remnant (:mod:`analysis.remnant`; the describing functions are
``hoid.describing_functions``)
    ``variance_decomposition``, ``noise_ratio``.
Outputs (:mod:`analysis.output`, :mod:`analysis.tables`)
    ``write_outputs``, ``subject_tables``.
Cohorts on Dask (:mod:`analysis.batch`, :mod:`analysis.stats`)
    ``run_batch``, ``compare_conditions``.
Other labs' recordings in, results out (:mod:`analysis.importing`, :mod:`analysis.export`)
    ``import_recordings``, ``plan_import``, ``export_subject``.
"""

from __future__ import annotations

from hoid._lazy import lazy_names

_PUBLIC: dict[str, str] = {
    "load_run": "analysis.loading",
    "select_runs": "analysis.loading",
    "MeasurementRun": "analysis.loading",
    "analyse_condition": "analysis.subject",
    "analyse_subject": "analysis.subject",
    "ConditionResult": "analysis.subject",
    "SubjectResult": "analysis.subject",
    "variance_decomposition": "analysis.remnant",
    "noise_ratio": "analysis.remnant",
    "write_outputs": "analysis.output",
    "subject_tables": "analysis.tables",
    "run_batch": "analysis.batch",
    "compare_conditions": "analysis.stats",
    "import_recordings": "analysis.importing",
    "plan_import": "analysis.importing",
    "export_subject": "analysis.export",
}

__all__ = list(_PUBLIC)

__getattr__, __dir__ = lazy_names("analysis", globals(), _PUBLIC)
