"""QoS profiles of the slosh topics.

- State and command *writers* are RELIABLE: a reliable writer matches both reliable and
  best-effort readers, and ros2_control's forward-command controllers read reliably.
- State and command *readers* are BEST_EFFORT: a best-effort reader matches both kinds of
  writer, so a real driver of either kind can be swapped in.
- KEEP_LAST keeps a 1 kHz loop from blocking on a slow peer. Writers keep 1000 samples
  (1 s at 1 kHz, ~200 kB for JointState), so a reliable reader that falls behind for a
  moment (a recorder, a loaded machine) still gets every sample by retransmission; readers
  that want only the newest state (the controller) choose a small depth of their own.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

WRITER_DEPTH = 1000
READER_DEPTH = 10

STREAM_WRITER = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                           history=HistoryPolicy.KEEP_LAST, depth=WRITER_DEPTH,
                           durability=DurabilityPolicy.VOLATILE)
"""For /joint_states, /effort_controller/commands, status and monitoring topics."""

STREAM_READER = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                           history=HistoryPolicy.KEEP_LAST, depth=READER_DEPTH,
                           durability=DurabilityPolicy.VOLATILE)
"""For subscriptions that must accept both reliable and best-effort writers."""
