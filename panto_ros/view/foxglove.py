"""The server side of the Foxglove WebSocket protocol ``foxglove.websocket.v1``, read-only.

What the viewer needs of the protocol (spec: foxglove/ws-protocol ``docs/spec.md``) and nothing
more: Server Info (no capabilities: no client publishing, parameters or services -- there is no
command path to the bench), Advertise of one channel per ROS topic with the ROS 2 message
definition as schema (``schemaEncoding`` ``ros2msg``, ``encoding`` ``cdr``), Status, and the
binary Message Data frame (opcode 0x01, uint32 subscription id, uint64 log time [ns], payload =
the CDR bytes with their 4-byte encapsulation header, exactly as on the wire and in the bag).
Client ops understood: ``subscribe`` and ``unsubscribe``; anything else gets an error Status.

The functions here build and parse frames only; :mod:`panto_ros.view.server` owns the sockets.
"""
from __future__ import annotations

import json
import struct
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

__all__ = ['SUBPROTOCOL', 'Channel', 'make_channels', 'server_info', 'advertise', 'status',
           'message_data', 'parse_client', 'ClientError', 'STATUS_INFO', 'STATUS_WARNING',
           'STATUS_ERROR']

SUBPROTOCOL = 'foxglove.websocket.v1'
OP_MESSAGE_DATA = 0x01
STATUS_INFO, STATUS_WARNING, STATUS_ERROR = 0, 1, 2
_MESSAGE_HEADER = struct.Struct('<BIQ')      # opcode, subscription id, log time [ns]


class Channel(NamedTuple):
    """One advertised channel: a ROS topic with its ROS 2 message definition."""

    id: int
    topic: str
    schema_name: str
    schema: str

    def json(self) -> dict[str, Any]:
        """The channel object of an Advertise message."""
        return {'id': self.id, 'topic': self.topic, 'encoding': 'cdr',
                'schemaName': self.schema_name, 'schema': self.schema,
                'schemaEncoding': 'ros2msg'}


class ClientError(ValueError):
    """A client message the server does not accept (reported back as an error Status)."""


def make_channels(topics: Sequence[tuple[str, str]]) -> list[Channel]:
    """Channels (ids 1, 2, ...) for ``(topic, 'pkg/msg/Type')`` pairs.

    The schema text is the ROS 2 ``.msg`` definition with its dependencies appended in the
    ``MSG: pkg/Name`` format that rosbag2's MCAP storage and foxglove_bridge use, generated from
    the Jazzy type store of ``rosbags`` (the library the recorder writes the bags with).
    """
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    return [Channel(i, topic, msgtype, store.generate_msgdef(msgtype, ros_version=2)[0])
            for i, (topic, msgtype) in enumerate(topics, start=1)]


def server_info(name: str, session_id: str) -> str:
    """Server Info: no capabilities (read-only), CDR payloads."""
    return json.dumps({'op': 'serverInfo', 'name': name, 'capabilities': [],
                       'supportedEncodings': [], 'metadata': {}, 'sessionId': session_id})


def advertise(channels: Sequence[Channel]) -> str:
    """Advertise message of ``channels``."""
    return json.dumps({'op': 'advertise', 'channels': [c.json() for c in channels]})


def status(level: int, message: str) -> str:
    """Status message (level 0 info, 1 warning, 2 error)."""
    return json.dumps({'op': 'status', 'level': int(level), 'message': message})


def message_data(subscription_id: int, log_time_ns: int, payload: bytes) -> bytes:
    """Binary Message Data frame (opcode 0x01, little-endian header, then the payload)."""
    return _MESSAGE_HEADER.pack(OP_MESSAGE_DATA, subscription_id, log_time_ns) + payload


def parse_client(text: str | bytes, channel_ids: Mapping[int, Channel]) -> tuple[str, Any]:
    """Parse one client message.

    Returns
    -------
    ('subscribe', [(subscription_id, channel_id), ...]) or ('unsubscribe', [subscription_id, ...])

    Raises
    ------
    ClientError
        Binary frames (client publishing is not offered), bad JSON, unknown ops, unknown channel
        ids or malformed ids; the message names what is wrong.
    """
    if isinstance(text, bytes):
        raise ClientError('binary client messages are not accepted: this server is read-only '
                          '(no clientPublish, services or parameters)')
    try:
        msg = json.loads(text)
    except ValueError as err:
        raise ClientError(f'client message is not JSON: {err}') from None
    op = msg.get('op') if isinstance(msg, dict) else None
    if op == 'subscribe':
        subs = msg.get('subscriptions')
        if not isinstance(subs, list):
            raise ClientError('subscribe: "subscriptions" must be a list')
        out = []
        for sub in subs:
            sid = sub.get('id') if isinstance(sub, dict) else None
            cid = sub.get('channelId') if isinstance(sub, dict) else None
            if not (isinstance(sid, int) and isinstance(cid, int) and 0 <= sid < 2 ** 32):
                raise ClientError(f'subscribe: bad subscription {sub!r} (needs integer id, channelId)')
            if cid not in channel_ids:
                raise ClientError(f'subscribe: unknown channelId {cid}')
            out.append((sid, cid))
        return 'subscribe', out
    if op == 'unsubscribe':
        ids = msg.get('subscriptionIds')
        if not (isinstance(ids, list) and all(isinstance(i, int) for i in ids)):
            raise ClientError('unsubscribe: "subscriptionIds" must be a list of integers')
        return 'unsubscribe', ids
    raise ClientError(f'op {op!r} is not supported: this server is read-only and offers only '
                      'subscribe/unsubscribe')
