"""The exception tree of panto_ros.

Every error the project raises on purpose derives from :class:`PantoError`, so a caller can catch
them all; each one also derives from the builtin that fits (``ValueError``, ``TimeoutError``) so
ordinary code handles it too.  Driver exceptions are translated at the seam with ``raise … from``.
"""
from __future__ import annotations


class PantoError(Exception):
    """Base of every panto_ros error."""


class ParameterError(PantoError, ValueError):
    """A parameter is missing, unknown, not finite or out of its physical range.

    The message always names the key (dotted path) and the offending value.
    """

    def __init__(self, key: str, value: object, reason: str) -> None:
        self.key = key
        self.value = value
        self.reason = reason
        super().__init__(f'{key} = {value!r}: {reason}')


class ModelError(PantoError):
    """The model cannot be evaluated (e.g. the four-bar does not close at this angle)."""


class ScenarioError(PantoError, ValueError):
    """An unknown scenario, case or damper name, or a malformed scenario file."""


class DataError(PantoError, ValueError):
    """Measured data are unusable: a missing column, NaNs, non-monotonic time, bad units."""


class RecordingError(PantoError):
    """A bag or CSV recording cannot be written or read."""


class MiddlewareError(PantoError):
    """The pub/sub backend failed to start or to deliver."""


class BenchInitializationError(PantoError):
    """The damper bench (or its CAN bus) could not be opened or configured."""


class BenchOperationError(PantoError):
    """The damper bench reported a fault, or a frame was malformed."""


class BenchTimeoutError(PantoError, TimeoutError):
    """The damper bench stopped answering within its watchdog time."""
