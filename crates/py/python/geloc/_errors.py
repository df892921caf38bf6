"""The geloc exception hierarchy (raised by the native module and the Python layer)."""


class GelocError(Exception):
    """Base class of every geloc error."""


class ShardError(GelocError, OSError):
    """A shard set or manifest cannot be opened or read; the message names the file."""


class CorruptRecordError(ShardError):
    """A record failed its checksum or decode; the message names shard and record."""


class KeyNotFoundError(GelocError, KeyError):
    """A view key named by a pair table is not in the shard set."""


class PlanError(GelocError, ValueError):
    """A mixture spec, pair table or resume state is invalid."""


class SolverError(GelocError, ValueError):
    """A geometry input was rejected by the solver (NaN, bad weights, degenerate points)."""
