"""The run-file format: one self-contained Parquet file per tracking run.

This package is the single definition of the format and its only reader.  It imports
neither pygame nor the rest of :mod:`experiment` (only numpy, pyarrow and small
:mod:`hoid` helpers), so :mod:`analysis` reads runs without a display stack.  The
format is documented in ``docs/run-format.md``.

Modules: :mod:`~experiment.runfile.format` (columns, metadata keys, validation, data
checksum, file names), :mod:`~experiment.runfile.writer` (crash-safe, never-overwriting
writes; re-filing), :mod:`~experiment.runfile.reader` (the one reader),
:mod:`~experiment.runfile.journal` (crash journal of a run in progress),
:mod:`~experiment.runfile.manifest_reader` (strict reader of the session manifest's structure) and
:mod:`~experiment.runfile.recovery` (journals back to run files, temporary files removed).

Crash safety: :class:`Journal` appends batches of ~1 s to an Arrow IPC stream
(``<name>.journal.arrows``) and fsyncs each; :func:`write_run` writes the Parquet to a
temporary file, fsyncs it and links it into place without ever replacing an existing
file; :func:`recover_journal` turns a leftover journal into a run file.
"""

from hoid.atomic import atomic_write_bytes, fsync_dir  # re-exported: part of this API

from .format import (COLUMN_NAMES, COLUMNS, FORMAT_NAME, FORMAT_VERSION, JOURNAL_SUFFIX,
                     META_KEY, META_KEYS, PHASES, STATUSES, JournalWriteError, RunFileError,
                     data_checksum, journal_path, measurement_slice, parse_run_filename,
                     run_filename, run_path_of_journal, run_schema, timing_stats,
                     validate_meta)
from .journal import Journal, read_journal
from .manifest_reader import MANIFEST_NAME, ManifestError, read_manifest, validate_manifest
from .reader import Run, find_runs, read_meta, read_run
from .recovery import (Recovered, clean_temp_files, find_journals, find_temp_files,
                       recover_all, recover_journal)
from .writer import link_no_clobber, rephase_run, write_run

__all__ = [
    "FORMAT_NAME", "FORMAT_VERSION", "META_KEY", "META_KEYS", "COLUMNS", "COLUMN_NAMES",
    "PHASES", "STATUSES", "JOURNAL_SUFFIX", "Run", "Journal", "RunFileError",
    "JournalWriteError", "run_schema", "data_checksum", "validate_meta", "write_run",
    "read_run", "read_meta", "find_runs", "run_filename", "parse_run_filename",
    "journal_path", "run_path_of_journal", "read_journal", "recover_journal",
    "recover_all", "Recovered", "find_journals", "find_temp_files", "clean_temp_files",
    "timing_stats", "measurement_slice", "rephase_run", "fsync_dir",
    "atomic_write_bytes", "link_no_clobber", "MANIFEST_NAME", "ManifestError",
    "read_manifest", "validate_manifest",
]
