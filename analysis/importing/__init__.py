"""Bring your own data: other labs' recordings to run files, from a TOML mapping.

``python -m analysis import MAPPING.toml --out DATA_DIR`` writes (or adds to)
``DATA_DIR/<subject>/``: one run file per trial (docs/run-format.md) and the session
manifest, so that ``analysis subject`` and ``analysis batch`` read them like recorded
runs.  ``--dry-run`` prints what would be written and writes nothing.  The mapping keys
and a worked example are in docs/analysis.md ("Bring your own data").

Modules
-------
:mod:`~analysis.importing.mapping`   the mapping, read and checked
:mod:`~analysis.importing.readers`   CSV/text tables, NPZ, .mat v5 and v7.3, paths into them
:mod:`~analysis.importing.signals`   columns to inch, stream shifts, the time column
:mod:`~analysis.importing.forcing`   each run's forcing (mapping table, named set, file, signal)
:mod:`~analysis.importing.importer`  plan (all checks, the forcing check included), write, merge
:mod:`~analysis.importing.plants`    a num/den equal to K, K/s, K/s² stored as that kind

Every fault is one :class:`hoid.errors.DataError` naming the file, the key and the value
(exit status 3 on the command line); nothing is written unless every trial passes.
"""

from analysis.importing.importer import ImportResult, PlannedRun, import_recordings, plan_import
from analysis.importing.mapping import OPERATOR_MODELS, read_mapping
from analysis.importing.plants import canonical_plant
from analysis.importing.readers import read_recording

__all__ = ["canonical_plant", "import_recordings", "plan_import", "read_mapping", "read_recording",
           "ImportResult", "PlannedRun", "OPERATOR_MODELS"]
