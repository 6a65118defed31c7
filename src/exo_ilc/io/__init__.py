"""File I/O at the bottom of the package: durable atomic writes and exo-ilc's file formats.

* :mod:`exo_ilc.io.atomic` -- :func:`atomic_write_bytes` (temporary file, fsync, rename, fsync
  of the folder), :func:`fsync_directory`, :func:`captured_stderr_fd`;
* :mod:`exo_ilc.io.text` -- size limits and the checks that a table file is complete text;
* :mod:`exo_ilc.io.columns` -- a joint's columns, numbered (``q1..qN``) or named by joint
  (``q_<joint>``);
* :mod:`exo_ilc.io.tables` -- CSV and OpenSim ``.mot``/``.sto``: the one reader of references
  and trials (columns per joint, numbered or named by joint), and :func:`csv_bytes`;
* :mod:`exo_ilc.io.trajectories` -- a run's ``trajectories.npz``;
* :mod:`exo_ilc.io.run_folder` -- output folders (``--out``) owned by one command.

Every public name of these modules is importable from :mod:`exo_ilc.io` itself.
"""

from __future__ import annotations

from exo_ilc.io.atomic import atomic_write_bytes, captured_stderr_fd, fsync_directory
from exo_ilc.io.run_folder import (
    RUN_MARKER,
    SESSION_FILE,
    RunFolder,
    check_outside_session,
    open_run_folder,
    read_run_marker,
)
from exo_ilc.io.tables import (
    MAX_SAMPLES,
    MAX_TABLE_BYTES,
    PAPER_JOINTS,
    TRIAL_OPTIONAL,
    TRIAL_REQUIRED,
    TRIAL_SIGNALS,
    Table,
    check_sample_count,
    csv_bytes,
    joint_aliases,
    joint_columns,
    joint_spec,
    read_csv_table,
    read_opensim,
    read_reference_file,
    read_text_table,
    read_trial_csv,
    table_text,
    trial_columns,
)
from exo_ilc.io.trajectories import (
    TRAJECTORIES,
    PlantTrajectories,
    Trajectories,
    read_trajectories,
    write_trajectories,
)

__all__ = [
    "atomic_write_bytes",
    "fsync_directory",
    "captured_stderr_fd",
    "TRAJECTORIES",
    "PlantTrajectories",
    "Trajectories",
    "write_trajectories",
    "read_trajectories",
    "RUN_MARKER",
    "SESSION_FILE",
    "check_outside_session",
    "RunFolder",
    "open_run_folder",
    "read_run_marker",
    "MAX_TABLE_BYTES",
    "MAX_SAMPLES",
    "check_sample_count",
    "table_text",
    "Table",
    "read_text_table",
    "read_csv_table",
    "read_opensim",
    "read_reference_file",
    "read_trial_csv",
    "TRIAL_REQUIRED",
    "TRIAL_OPTIONAL",
    "TRIAL_SIGNALS",
    "PAPER_JOINTS",
    "joint_spec",
    "joint_columns",
    "joint_aliases",
    "trial_columns",
    "csv_bytes",
]
