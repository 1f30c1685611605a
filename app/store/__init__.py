"""Storage of the console in SQLite: uploaded profiles, runs, and their full-rate telemetry.

- `Store(path)` opens or creates the database (`default_db_path()` unless the CLI says otherwise).
- Profiles: `add_profile`, `list_profiles`, `get_profile`, `delete_profile`; ids "u-<n>".
- Runs: `create_run` -> id, `finish_run` with an `Outcome`, `set_notes`, `list_runs`, `get_run`,
  and `mark_interrupted` once at start-up for runs a dead server left open.
- Telemetry: `store.recorder(run_id)` gives a `Recorder` whose `append(frame)` the real-time thread
  calls every 5 ms (O(1), never blocks, never raises); `telemetry_csv` exports the trajectory CSV,
  `run_series` reads arrays back (decimated on request), `run_alarms` the alarm changes.

Modules: `_schema` (file, connections, tables), `_codec` (frames <-> stored batches), `_recorder`
(the writer thread), `_readback` (export, series, alarms from stored batches), `_records` (returned
records and errors), `_checks` (input checks), `_store` (the Store).
"""

from ._codec import NO_PHASE, RUN_STATES, frame_dtype
from ._recorder import Recorder, RecorderStatus
from ._records import (
    G_THRESHOLDS,
    AlarmChange,
    Outcome,
    ProfileKind,
    RunAlreadyEnded,
    RunInfo,
    RunRecord,
    RunSeries,
    RunSummary,
    SeriesPick,
    StoredProfile,
    StoreError,
    StoreWriteError,
    UnknownProfile,
    UnknownRun,
    utc_now,
)
from ._schema import SCHEMA_VERSION, default_db_path
from ._store import UPLOADED_ID_PREFIX, Store, is_uploaded_profile_id

__all__ = [
    "G_THRESHOLDS",
    "NO_PHASE",
    "RUN_STATES",
    "SCHEMA_VERSION",
    "UPLOADED_ID_PREFIX",
    "AlarmChange",
    "Outcome",
    "ProfileKind",
    "Recorder",
    "RecorderStatus",
    "RunAlreadyEnded",
    "RunInfo",
    "RunRecord",
    "RunSeries",
    "RunSummary",
    "SeriesPick",
    "Store",
    "StoreError",
    "StoreWriteError",
    "StoredProfile",
    "UnknownProfile",
    "UnknownRun",
    "default_db_path",
    "frame_dtype",
    "is_uploaded_profile_id",
    "utc_now",
]
