"""A live Foxglove view: a WebSocket server (foxglove-sdk) streaming the scene and signals.

:class:`LiveView` starts the SDK's server (protocol ``foxglove.websocket.v1``) on
``127.0.0.1`` unless another host is given explicitly, advertises ``/slosh/scene`` and
``/slosh/signals`` (:mod:`slosh_analysis.scene`), and takes samples through :meth:`submit`,
which never blocks: a worker thread decodes (a sample may come as a function that makes
it), encodes and sends them, and when it falls behind the oldest waiting samples are
dropped. So the caller's loop keeps its pace whatever the
clients do. It runs in the pour's process, never in the plant or the controller.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Sequence

import foxglove
from foxglove.messages import SceneUpdate

from slosh_analysis.scene import SCENE_TOPIC, SIGNALS_SCHEMA, SIGNALS_TOPIC, encode
from slosh_analysis.track import Sample
from slosh_model.parameters import PouringSystem

__all__ = ['DEFAULT_HOST', 'DEFAULT_PORT', 'LiveView']

DEFAULT_HOST = '127.0.0.1'
DEFAULT_PORT = 8765
QUEUE_SIZE = 256
"""Samples waiting for the worker at most (5 s of plant time at 50 Hz)."""


class LiveView:
    """The server and its channels; a context manager (``with LiveView(...) as view:``).

    Parameters
    ----------
    system : PouringSystem
        Geometry of the description.
    critical_angle : float
        eta_c, rad.
    torque_limits : sequence of 3 float
        u_p,i, N m.
    host : str
        Address to bind; anything but loopback is the caller's explicit choice.
    port : int
        TCP port; 0 picks a free one (see :attr:`port`).

    Raises
    ------
    RuntimeError
        If the server cannot bind (e.g. the port is taken).
    """

    def __init__(self, system: PouringSystem, critical_angle: float,
                 torque_limits: Sequence[float], host: str = DEFAULT_HOST,
                 port: int = DEFAULT_PORT) -> None:
        if not 0 <= port <= 65535:
            raise ValueError(f'port must lie in [0, 65535], got {port}')
        self.system = system
        self.critical_angle = float(critical_angle)
        self.torque_limits = tuple(float(v) for v in torque_limits)
        self.host = host
        self.context = foxglove.Context()
        self.scene = foxglove.Channel(SCENE_TOPIC, schema=SceneUpdate.get_schema(),
                                      message_encoding='protobuf', context=self.context)
        self.signals = foxglove.Channel(SIGNALS_TOPIC, schema=SIGNALS_SCHEMA,
                                        context=self.context)
        try:
            self.server = foxglove.start_server(name='slosh', host=host, port=port,
                                                context=self.context)
        except Exception as error:  # the SDK raises its own error type
            raise RuntimeError(f'cannot start the Foxglove server on {host}:{port}: {error}'
                               ) from error
        self.sent = 0
        """Samples sent so far."""
        self.dropped = 0
        """Samples dropped because the worker was behind."""
        self.errors = 0
        """Samples that failed to decode or encode (:attr:`last_error` says why)."""
        self.last_error = ''
        self._queue: queue.Queue[Sample | Callable[[], Sample | None] | None] = queue.Queue(
            QUEUE_SIZE)
        self._worker = threading.Thread(target=self._run, name='slosh-live', daemon=True)
        self._worker.start()

    @property
    def port(self) -> int:
        """The TCP port the server listens on."""
        return self.server.port

    @property
    def url(self) -> str:
        """``ws://host:port``, what Foxglove's "Open connection" takes."""
        host = f'[{self.host}]' if ':' in self.host else self.host
        return f'ws://{host}:{self.port}'

    def submit(self, sample: Sample | Callable[[], Sample | None]) -> None:
        """Queue one instant for the clients; never blocks (drops the oldest when full).

        ``sample`` may be a function returning the Sample (or None to skip it): it runs on
        the worker's thread, so the caller does not pay for the decoding.
        """
        while True:
            try:
                self._queue.put_nowait(sample)
                return
            except queue.Full:
                try:
                    self._queue.get_nowait()
                    self.dropped += 1
                except queue.Empty:
                    pass

    def _run(self) -> None:
        while True:
            sample = self._queue.get()
            if sample is None:
                return
            try:
                self._send(sample)
            except Exception as error:  # noqa: BLE001 - one bad sample must not end the view
                self.errors += 1
                self.last_error = repr(error)

    def _send(self, sample: Sample | Callable[[], Sample | None]) -> None:
        if callable(sample):
            sample = sample()
            if sample is None:
                return
        encoded = encode(sample, self.system, self.critical_angle, self.torque_limits)
        if encoded is None:
            return
        self.scene.log(encoded.scene, log_time=encoded.plant_time_ns)
        self.signals.log(encoded.signals, log_time=encoded.plant_time_ns)
        self.sent += 1

    def close(self) -> None:
        """Send what is queued, stop the worker and the server."""
        if self._worker.is_alive():
            self.submit(None)  # type: ignore[arg-type] - the worker's stop mark
            self._worker.join(timeout=5.0)
        self.server.stop()

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
