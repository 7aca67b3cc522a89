"""Input and output: Gadget-style HDF5 snapshots, the scalar series, restart checkpoints."""

from jaxsph.io.atomic import atomic_path as atomic_path
from jaxsph.io.atomic import atomic_write_bytes as atomic_write_bytes
from jaxsph.io.checkpoints import Checkpoint as Checkpoint
from jaxsph.io.checkpoints import CheckpointError as CheckpointError
from jaxsph.io.checkpoints import load_checkpoint as load_checkpoint
from jaxsph.io.checkpoints import save_checkpoint as save_checkpoint
from jaxsph.io.series import REQUIRED_COLUMNS as REQUIRED_COLUMNS
from jaxsph.io.series import SeriesError as SeriesError
from jaxsph.io.series import SeriesWriter as SeriesWriter
from jaxsph.io.series import append_row as append_row
from jaxsph.io.series import read_series as read_series
from jaxsph.io.series import series_path as series_path
from jaxsph.io.series import truncate_after as truncate_after
from jaxsph.io.snapshots import Snapshot as Snapshot
from jaxsph.io.snapshots import SnapshotError as SnapshotError
from jaxsph.io.snapshots import list_snapshots as list_snapshots
from jaxsph.io.snapshots import read_snapshot as read_snapshot
from jaxsph.io.snapshots import snapshot_path as snapshot_path
from jaxsph.io.snapshots import write_snapshot as write_snapshot

__all__ = [
    "REQUIRED_COLUMNS",
    "Checkpoint",
    "CheckpointError",
    "SeriesError",
    "SeriesWriter",
    "Snapshot",
    "SnapshotError",
    "append_row",
    "atomic_path",
    "atomic_write_bytes",
    "list_snapshots",
    "load_checkpoint",
    "read_series",
    "read_snapshot",
    "save_checkpoint",
    "series_path",
    "snapshot_path",
    "truncate_after",
    "write_snapshot",
]

from jaxsph.core.lazy import lazy_attributes  # noqa: E402 (submodules not imported above)

__getattr__ = lazy_attributes(__name__)
