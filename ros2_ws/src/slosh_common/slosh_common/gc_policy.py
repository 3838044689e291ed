"""Python's cyclic garbage collector in a node: one policy object per process (ROS-free).

A full collection at 1 kHz scans every live object and stalls the process for 15-40 ms. Every
slosh node therefore collects once after start-up and ``gc.freeze()``s the survivors (they are
never scanned again). What happens afterwards is the *collection policy*:

- :meth:`GcPolicy.automatic` — Python keeps collecting by itself. For nodes without a
  deadline (the tuner: bursty numpy work in service callbacks).
- :meth:`GcPolicy.manual` — automatic collection is off while the node spins; the node calls
  :meth:`GcPolicy.after_cycle` at the end of each cycle of its hot path (a plant step, a
  JointState callback once the command is out), and that collects the young generations
  (``gc.collect(1)``, about 10-40 µs) at most once per ``period`` of wall time, in the slack
  after the cycle's output is out rather than at a random allocation inside it.

``slosh_common.spin.run_nodes(..., gc_policy=policy)`` calls :meth:`GcPolicy.start` after the
nodes are built and :meth:`GcPolicy.stop` when they are shut down; a node keeps a reference to
the same object to call :meth:`~GcPolicy.after_cycle` and to report :attr:`~GcPolicy.collections`
and :attr:`~GcPolicy.max_ns` on /diagnostics::

    policy = GcPolicy.manual(period=1.0)
    run_nodes(lambda: [MyNode(gc_policy=policy)], args, gc_policy=policy)
    # in MyNode's subscription callback, after publishing:  self._gc_policy.after_cycle()
"""

from __future__ import annotations

import gc
import time


class GcPolicy:
    """When the cyclic garbage collector runs in this process (see the module docstring).

    Parameters
    ----------
    period : float | None, s — manual collection: the shortest wall time between two
        young-generation collections from :meth:`after_cycle`. None: automatic collection.
    """

    def __init__(self, period: float | None = None) -> None:
        if period is not None and not period > 0.0:
            raise ValueError(f'period must be > 0 s or None (automatic), got {period!r}')
        self._period_ns = None if period is None else round(period * 1e9)
        self._next_ns = 0
        self._started = False
        self.collections = 0
        """Young-generation collections done by :meth:`after_cycle`."""
        self.max_ns = 0
        """The longest of them, ns."""

    @classmethod
    def automatic(cls) -> GcPolicy:
        """Freeze the start-up heap, then let Python collect as usual."""
        return cls(None)

    @classmethod
    def manual(cls, period: float = 1.0) -> GcPolicy:
        """Freeze the start-up heap, turn automatic GC off, collect in :meth:`after_cycle`."""
        return cls(period)

    @property
    def is_manual(self) -> bool:
        """True if automatic collection is off while started."""
        return self._period_ns is not None

    def start(self) -> None:
        """Collect everything once, freeze the survivors and (manual) disable automatic GC."""
        gc.collect()
        gc.freeze()
        if self._period_ns is not None:
            gc.disable()
            self._next_ns = time.monotonic_ns() + self._period_ns
        self._started = True

    def stop(self) -> None:
        """Give collection back to Python (manual: re-enable it); harmless if not started."""
        if self._started and self._period_ns is not None:
            gc.enable()
        self._started = False

    def after_cycle(self) -> bool:
        """End of one hot-path cycle: collect the young generations if one period is due.

        Returns True if it collected. A no-op (False) under the automatic policy or before
        :meth:`start`.
        """
        if not self._started or self._period_ns is None:
            return False
        begin = time.monotonic_ns()
        if begin < self._next_ns:
            return False
        gc.collect(1)
        end = time.monotonic_ns()
        self._next_ns = end + self._period_ns
        self.collections += 1
        self.max_ns = max(self.max_ns, end - begin)
        return True

    def __enter__(self) -> GcPolicy:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
