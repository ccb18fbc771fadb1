"""What the DDS backend needs of the Cyclone DDS Python binding that 0.10.x lacks.

The backend is written for the PyPI wheel (cyclonedds >= 0.11, here 11.0.1). The 0.10.2 binding,
built from its sdist against Debian's security-enabled Cyclone DDS 0.10.2 (README "Security of a
HIL setup"), has no matched-status or matched-publication methods on readers and writers; this
module gives them through the C library the binding itself loaded (ctypes on the same
``libddsc``, the declarations of ``dds/ddsc/dds_public_status.h`` and ``dds.h`` 0.10):

* :func:`publication_matched_count`, :func:`subscription_matched_count` -- ``current_count``;
* :func:`matched_publications` -- instance handles of the writers matched with a reader;
* :func:`matched_publication_guid` -- a matched writer's GUID as 32 hex digits;
* :func:`binding_version` (the raw take's signature differs too: ``ddspy_take(reader, N)``).

With the binding's own methods present (0.11 and later) those are used.
"""
from __future__ import annotations

import ctypes
from typing import Any


class _MatchedStatus(ctypes.Structure):
    # dds_publication_matched_status_t / dds_subscription_matched_status_t (same layout)
    _fields_ = [('total_count', ctypes.c_uint32), ('total_count_change', ctypes.c_int32),
                ('current_count', ctypes.c_uint32), ('current_count_change', ctypes.c_int32),
                ('last_handle', ctypes.c_uint64)]


class _Endpoint(ctypes.Structure):
    # dds_builtintopic_endpoint_t
    _fields_ = [('key', ctypes.c_uint8 * 16), ('participant_key', ctypes.c_uint8 * 16),
                ('participant_instance_handle', ctypes.c_uint64), ('topic_name', ctypes.c_char_p),
                ('type_name', ctypes.c_char_p), ('qos', ctypes.c_void_p)]


_LIB: Any = None


def binding_version() -> tuple[int, int]:
    """(major, minor) of the installed cyclonedds binding ((0, 0) if unknown)."""
    try:
        from importlib.metadata import version
        return tuple(int(x) for x in version('cyclonedds').split('.')[:2])  # type: ignore
    except Exception:       # noqa: BLE001 - not installed, or an odd version string
        return (0, 0)


def _lib() -> Any:
    global _LIB
    if _LIB is None:
        from cyclonedds.internal import load_cyclonedds
        lib = load_cyclonedds()
        for name in ('dds_get_publication_matched_status', 'dds_get_subscription_matched_status'):
            getattr(lib, name).argtypes = [ctypes.c_int32, ctypes.POINTER(_MatchedStatus)]
            getattr(lib, name).restype = ctypes.c_int32
        lib.dds_get_matched_publications.argtypes = [ctypes.c_int32,
                                                     ctypes.POINTER(ctypes.c_uint64), ctypes.c_size_t]
        lib.dds_get_matched_publications.restype = ctypes.c_int32
        lib.dds_get_matched_publication_data.argtypes = [ctypes.c_int32, ctypes.c_uint64]
        lib.dds_get_matched_publication_data.restype = ctypes.POINTER(_Endpoint)
        lib.dds_builtintopic_free_endpoint.argtypes = [ctypes.POINTER(_Endpoint)]
        lib.dds_builtintopic_free_endpoint.restype = None
        _LIB = lib
    return _LIB


def _count(entity: Any, method: str, c_name: str) -> int:
    own = getattr(entity, method, None)
    if own is not None:
        return int(own().current_count)
    status = _MatchedStatus()
    if getattr(_lib(), c_name)(entity._ref, ctypes.byref(status)) < 0:
        return 0
    return int(status.current_count)


def publication_matched_count(writer: Any) -> int:
    """Readers matched with ``writer`` now."""
    return _count(writer, 'get_publication_matched_status', 'dds_get_publication_matched_status')


def subscription_matched_count(reader: Any) -> int:
    """Writers matched with ``reader`` now."""
    return _count(reader, 'get_subscription_matched_status', 'dds_get_subscription_matched_status')


def matched_publications(reader: Any) -> list[int]:
    """Instance handles of the writers matched with ``reader``."""
    own = getattr(reader, 'get_matched_publications', None)
    if own is not None:
        return list(own())
    lib = _lib()
    n = lib.dds_get_matched_publications(reader._ref, None, 0)
    if n <= 0:
        return []
    handles = (ctypes.c_uint64 * (n + 8))()
    n = lib.dds_get_matched_publications(reader._ref, handles, n + 8)
    return [int(h) for h in handles[:max(n, 0)]]


def matched_publication_guid(reader: Any, handle: int) -> str:
    """GUID (32 hex digits) of the matched writer ``handle`` ('' if it is gone)."""
    own = getattr(reader, 'get_matched_publication_data', None)
    if own is not None:
        data = own(handle)
        return data.key.hex if data is not None else ''
    lib = _lib()
    ep = lib.dds_get_matched_publication_data(reader._ref, ctypes.c_uint64(handle))
    if not ep:
        return ''
    try:
        return bytes(ep.contents.key).hex()
    finally:
        lib.dds_builtintopic_free_endpoint(ep)
