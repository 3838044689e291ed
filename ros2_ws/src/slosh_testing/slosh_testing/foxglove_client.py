"""A minimal Foxglove WebSocket client, to check a live server without the Foxglove app.

It speaks the Foxglove WebSocket protocol with the ``websockets`` package: it offers the
subprotocols ``foxglove.sdk.v1`` (what foxglove-sdk servers call the protocol) and
``foxglove.websocket.v1`` (its earlier name, same messages), reads the server's JSON
``advertise`` messages, subscribes to one topic and counts the binary Message Data frames
(opcode 1: subscription id, timestamp, payload) of that subscription.
"""

from __future__ import annotations

import asyncio
import json
import struct
from collections.abc import Callable
from dataclasses import dataclass, field

__all__ = ['SUBPROTOCOLS', 'Reception', 'receive']

SUBPROTOCOLS = ('foxglove.sdk.v1', 'foxglove.websocket.v1')
MESSAGE_DATA = 0x01
SUBSCRIPTION_ID = 1


@dataclass
class Reception:
    """What a client saw."""

    subprotocol: str = ''
    channels: dict[str, dict] = field(default_factory=dict)
    """Advertised channels by topic."""
    received: int = 0
    """Message Data frames of the subscribed topic."""
    payloads: list[bytes] = field(default_factory=list)
    """Their payloads (the first ``keep``)."""


async def _receive(url: str, topic: str, wanted: int, timeout: float, keep: int,
                   poll: Callable[[], None] | None) -> Reception:
    import websockets
    seen = Reception()
    async with websockets.connect(url, subprotocols=list(SUBPROTOCOLS),
                                  open_timeout=timeout, max_size=None) as client:
        seen.subprotocol = client.subprotocol or ''
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        subscribed = False
        while seen.received < wanted and loop.time() < deadline:
            if subscribed and poll is not None:
                poll()
            try:
                frame = await asyncio.wait_for(client.recv(), timeout=0.05)
            except asyncio.TimeoutError:
                continue
            if isinstance(frame, str):
                message = json.loads(frame)
                if message.get('op') == 'advertise':
                    seen.channels.update({c['topic']: c for c in message['channels']})
                if topic in seen.channels and not subscribed:
                    await client.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                        {'id': SUBSCRIPTION_ID, 'channelId': seen.channels[topic]['id']}]}))
                    subscribed = True
            elif frame[0] == MESSAGE_DATA:
                subscription, _ = struct.unpack_from('<IQ', frame, 1)
                if subscription == SUBSCRIPTION_ID:
                    seen.received += 1
                    if len(seen.payloads) < keep:
                        seen.payloads.append(bytes(frame[13:]))
    return seen


def receive(url: str, topic: str, wanted: int, timeout: float, keep: int = 1,
            poll: Callable[[], None] | None = None) -> Reception:
    """Connect to ``url``, subscribe to ``topic`` and count its messages.

    Parameters
    ----------
    url : str
        ``ws://host:port``.
    topic : str
        The topic to subscribe to once it is advertised.
    wanted : int
        Stop after this many messages (0: right after connecting and reading what comes).
    timeout : float
        s for the connection and for the whole reception.
    keep : int
        Payloads to keep.
    poll : callable, optional
        Called between reads once subscribed (a test's way to feed the server).

    Raises
    ------
    OSError
        If the server cannot be reached (refused, unreachable, timed out).
    """
    return asyncio.run(_receive(url, topic, wanted, timeout, keep, poll))
