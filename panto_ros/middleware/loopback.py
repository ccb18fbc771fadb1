"""Loopback-only Cyclone DDS configuration: no DDS traffic ever leaves the machine.

Every Cyclone DDS participant of this project is created after :func:`apply_loopback_config`
has put the loopback-only configuration into ``CYCLONEDDS_URI``.  The configuration is the one
ROS 2 Jazzy generates for ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: interface ``lo`` only,
no multicast, unicast discovery to 127.0.0.1 with automatic participant indices.

The only way around it is an explicit opt-in by the user: ``PANTO_DDS_ALLOW_NETWORK=1`` in the
environment, in which case the user's own ``CYCLONEDDS_URI`` (or Cyclone's default) is honoured.

Usage
-----
1. Call :func:`apply_loopback_config` before creating any ``DomainParticipant`` (the DDS backend
   does so itself).
2. Tests assert :func:`is_loopback_config` on ``os.environ['CYCLONEDDS_URI']`` before they
   create a participant.

Environment
-----------
PANTO_DDS_ALLOW_NETWORK
    ``1`` to keep the user's ``CYCLONEDDS_URI`` (network allowed).  Anything else: loopback.
PANTO_DDS_DISCOVERY_TRACE
    A file: Cyclone writes its ``discovery`` trace there (what DDS Security refused, which the
    secured bridge reports: :class:`panto_ros.security.RejectionLog`). Unset: no trace.
PANTO_DDS_MAX_PARTICIPANTS
    ``MaxAutoParticipantIndex`` (default 64).  Jazzy's LOCALHOST profile uses 32; this project
    doubles it because a HIL graph (sim, damper/bridge, catenary, emulator, recorder, ``ros2``
    CLI tools) plus test runs of several developers share one machine, and a participant that
    finds no free index fails to start.  Participants of both settings discover each other.
"""
from __future__ import annotations

import logging
import os
import xml.etree.ElementTree as ET
from xml.sax.saxutils import escape

from panto_ros.errors import MiddlewareError

__all__ = [
    'ALLOW_NETWORK_ENV', 'MAX_PARTICIPANTS_ENV', 'DEFAULT_MAX_PARTICIPANTS', 'TRACE_ENV',
    'loopback_config_xml', 'is_loopback_config', 'network_allowed', 'apply_loopback_config',
    'ensure_loopback_before_participant',
]

_LOG = logging.getLogger(__name__)

#: Environment variable that, set to ``1``, lets the user's CYCLONEDDS_URI through.
ALLOW_NETWORK_ENV = 'PANTO_DDS_ALLOW_NETWORK'
#: Environment variable overriding MaxAutoParticipantIndex.
MAX_PARTICIPANTS_ENV = 'PANTO_DDS_MAX_PARTICIPANTS'
#: Environment variable naming a file for Cyclone's discovery trace (none when unset).
TRACE_ENV = 'PANTO_DDS_DISCOVERY_TRACE'
#: MaxAutoParticipantIndex (Jazzy's LOCALHOST profile: 32; see the module docstring).
DEFAULT_MAX_PARTICIPANTS = 64
#: Upper bound of MaxAutoParticipantIndex: Cyclone's port mapping allows 120 indices per domain.
_MAX_PARTICIPANTS_LIMIT = 120

_NS = 'https://cdds.io/config'


def loopback_config_xml(max_participants: int = DEFAULT_MAX_PARTICIPANTS,
                        trace_file: str = '', security_xml: str = '') -> str:
    """Return the loopback-only Cyclone DDS configuration.

    Parameters
    ----------
    max_participants : int, optional
        ``MaxAutoParticipantIndex``: how many participants (processes) of one domain can run on
        this machine at once.
    trace_file : str, optional
        Cyclone's ``discovery`` trace goes to this file ('' = no trace).
    security_xml : str, optional
        A ``<Security>`` element (:func:`panto_ros.security.cyclone_security_xml`) or ''.

    Returns
    -------
    str
        An XML document suitable for ``CYCLONEDDS_URI``.

    Raises
    ------
    ValueError
        ``max_participants`` is outside 1..120.
    """
    if not 1 <= int(max_participants) <= _MAX_PARTICIPANTS_LIMIT:
        raise ValueError(f'max_participants = {max_participants}: must be in '
                         f'1..{_MAX_PARTICIPANTS_LIMIT}')
    return (
        f'<CycloneDDS xmlns="{_NS}"><Domain id="any">'
        '<General><Interfaces><NetworkInterface name="lo"/></Interfaces>'
        '<AllowMulticast>false</AllowMulticast></General>'
        '<Discovery><ParticipantIndex>auto</ParticipantIndex>'
        f'<MaxAutoParticipantIndex>{int(max_participants)}</MaxAutoParticipantIndex>'
        '<Peers><Peer address="127.0.0.1"/></Peers></Discovery>'
        + (f'<Tracing><Category>discovery</Category><OutputFile>{escape(trace_file)}</OutputFile>'
           '</Tracing>' if trace_file else '') + security_xml +
        '</Domain></CycloneDDS>'
    )


def _strip(tag: str) -> str:
    return tag.split('}', 1)[-1]


def is_loopback_config(uri: str | None) -> bool:
    """Tell whether a CYCLONEDDS_URI value is a loopback-only configuration.

    The check is structural: exactly one network interface, named ``lo``; multicast off; every
    discovery peer on 127.0.0.1 (or ``localhost``); and nothing else that could open a socket on
    another interface (no ``NetworkInterfaceAddress``, no external addresses).

    Parameters
    ----------
    uri : str or None
        The value of ``CYCLONEDDS_URI`` (inline XML).

    Returns
    -------
    bool
        True if the configuration keeps all DDS traffic on the loopback interface.
    """
    if not uri or not uri.lstrip().startswith('<'):
        return False
    try:
        root = ET.fromstring(uri)
    except ET.ParseError:
        return False
    tags: dict[str, list[ET.Element]] = {}
    for element in root.iter():
        tags.setdefault(_strip(element.tag), []).append(element)
    interfaces = tags.get('NetworkInterface', [])
    if len(interfaces) != 1 or interfaces[0].get('name') != 'lo' or interfaces[0].get('address'):
        return False
    forbidden = ('NetworkInterfaceAddress', 'ExternalNetworkAddress', 'ExternalNetworkMask',
                 'MulticastRecvNetworkInterfaceAddresses', 'SPDPMulticastAddress')
    if any(name in tags for name in forbidden):
        return False
    multicast = tags.get('AllowMulticast', [])
    if len(multicast) != 1 or (multicast[0].text or '').strip().lower() != 'false':
        return False
    peers = tags.get('Peer', [])
    if not peers:
        return False
    for peer in peers:
        host = (peer.get('address') or peer.get('Address') or '').strip()
        host = host.rsplit(':', 1)[0] if host.count(':') == 1 else host
        if host not in ('127.0.0.1', 'localhost'):
            return False
    return True


def network_allowed() -> bool:
    """Tell whether the user explicitly allowed DDS on the network (``PANTO_DDS_ALLOW_NETWORK=1``).

    Returns
    -------
    bool
        True only for the exact value ``1``.
    """
    return os.environ.get(ALLOW_NETWORK_ENV, '') == '1'


def _max_participants_from_env() -> int:
    text = os.environ.get(MAX_PARTICIPANTS_ENV, '')
    if not text:
        return DEFAULT_MAX_PARTICIPANTS
    try:
        value = int(text)
    except ValueError:
        raise MiddlewareError(f'{MAX_PARTICIPANTS_ENV}={text!r} is not an integer') from None
    if not 1 <= value <= _MAX_PARTICIPANTS_LIMIT:
        raise MiddlewareError(f'{MAX_PARTICIPANTS_ENV}={value} outside 1..'
                              f'{_MAX_PARTICIPANTS_LIMIT}')
    return value


def apply_loopback_config(max_participants: int | None = None,
                          security_xml: str = '') -> str | None:
    """Put the loopback-only configuration into ``CYCLONEDDS_URI`` (unless network is allowed).

    Call this before the first ``DomainParticipant`` of the process is created; Cyclone reads
    ``CYCLONEDDS_URI`` when it creates a domain.

    Parameters
    ----------
    max_participants : int, optional
        ``MaxAutoParticipantIndex``; default from ``PANTO_DDS_MAX_PARTICIPANTS`` or 64.

    Returns
    -------
    str or None
        The configuration now in effect (None: Cyclone's defaults, network allowed).

    Raises
    ------
    MiddlewareError
        ``PANTO_DDS_MAX_PARTICIPANTS`` is malformed.
    """
    if network_allowed():
        uri = os.environ.get('CYCLONEDDS_URI')
        _LOG.warning('%s=1: DDS may use the network (CYCLONEDDS_URI=%r)', ALLOW_NETWORK_ENV, uri)
        return uri
    if max_participants is None:
        max_participants = _max_participants_from_env()
    xml = loopback_config_xml(max_participants, os.environ.get(TRACE_ENV, ''), security_xml)
    previous = os.environ.get('CYCLONEDDS_URI')
    if previous is not None and previous != xml:
        _LOG.info('replacing CYCLONEDDS_URI with the loopback-only configuration '
                  '(set %s=1 to keep your own)', ALLOW_NETWORK_ENV)
    os.environ['CYCLONEDDS_URI'] = xml
    return xml


def ensure_loopback_before_participant(security_xml: str = '') -> None:
    """Apply the configuration (with ``security_xml``, see :func:`loopback_config_xml`) and
    refuse to continue if it is not loopback-only.

    Raises
    ------
    MiddlewareError
        ``CYCLONEDDS_URI`` is not a loopback-only configuration and the user did not allow the
        network.
    """
    uri = apply_loopback_config(security_xml=security_xml)
    if not network_allowed() and not is_loopback_config(uri):
        raise MiddlewareError(f'CYCLONEDDS_URI is not loopback-only: {uri!r}')
