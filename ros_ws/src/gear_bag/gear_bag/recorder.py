"""Recorder node: subscribes with ``raw=True`` (serialized bytes, no decoding) and writes a bag.

Like ``ros2 bag record``: log time is the receive time on the node's clock (so ``use_sim_time``
works); topics are discovered as they appear (named ones, or ``--all``); each subscription's QoS
matches what the publishers offer (reliable when they all are; then KEEP_ALL, so nothing queued is
overwritten while the recorder writes). Beyond it: ``custom_data`` gets
each SampleBlock topic's sample rate, quantity and unit, and the gearbox ids (namespaces).
"""
from __future__ import annotations

import importlib
from collections.abc import Iterable

from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from gear_stream import qos as qos_mod
from gear_stream import topics as topics_mod
from gear_stream.bag import BagError, BagWriter, deserialize_block, typestore

# Hidden/infrastructure topics that --all leaves out (like `ros2 bag record --all` without --include-hidden-topics,
# plus the parameter-event and log chatter, which no analysis here reads).
EXCLUDED_BY_ALL = ("/rosout", "/parameter_events")


def message_class(msgtype: str) -> type:
    """Python class of a ROS message type name such as ``gear_msgs/msg/SampleBlock``."""
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


class BagRecorder(Node):
    """Record topics into a :class:`gear_stream.bag.BagWriter`.

    Parameters
    ----------
    writer:
        An open BagWriter; the recorder closes it in :meth:`close`.
    topics:
        Absolute topic names to record (recorded once they appear); ignored when ``all_topics``.
    all_topics:
        Record every topic that appears (except :data:`EXCLUDED_BY_ALL`).
    discovery_period_s:
        How often the ROS graph is scanned for new topics.
    """

    def __init__(
        self,
        writer: BagWriter,
        topics: Iterable[str] = (),
        *,
        all_topics: bool = False,
        discovery_period_s: float = 0.5,
        node_name: str = "gear_bag_recorder",
        **node_kwargs: object,
    ) -> None:
        super().__init__(node_name, **node_kwargs)
        self.writer = writer
        self.wanted = {t if t.startswith("/") else "/" + t for t in topics}
        self.all_topics = all_topics
        self.counts: dict[str, int] = {}
        self.failed: str | None = None
        self._subs: dict[str, object] = {}
        self._skipped: set[str] = set()
        self._described: set[str] = set()
        self._gearboxes: set[str] = set()
        self._discover()
        self._timer = self.create_timer(discovery_period_s, self._discover)

    # -- discovery -------------------------------------------------------------------------------
    def _wants(self, name: str) -> bool:
        if self.all_topics:
            return name not in EXCLUDED_BY_ALL
        return name in self.wanted

    def _subscription_qos(self, name: str) -> tuple[QoSProfile, list[dict]]:
        infos = self.get_publishers_info_by_topic(name)
        offered = [qos_mod.settings_of(i.qos_profile) for i in infos]
        reliable = bool(infos) and all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
        depth = max([100] + [int(i.qos_profile.depth) for i in infos])
        settings = topics_mod.qos_settings(reliability="reliable" if reliable else "best_effort", depth=depth)
        # reliable: KEEP_ALL, so a publisher pacing on acknowledgements (gear-bag play --rate 0) cannot
        # overwrite messages queued while the recorder writes (see gear_stream.qos.DAQ_SUBSCRIBER)
        profile = qos_mod.DAQ_SUBSCRIBER if reliable else qos_mod.profile(settings)
        return profile, offered or [settings]

    def _discover(self) -> None:
        if self.failed:
            return
        for name, types in self.get_topic_names_and_types():
            if name in self._subs or name in self._skipped or not self._wants(name):
                continue
            msgtype = types[0]
            if msgtype not in typestore().fielddefs:
                self.get_logger().warning(
                    f"not recording {name}: its type {msgtype} is neither a Jazzy standard type nor gear_msgs"
                )
                self._skipped.add(name)
                continue
            try:
                cls = message_class(msgtype)
            except (ImportError, AttributeError, ValueError) as exc:
                self.get_logger().warning(f"not recording {name}: cannot import {msgtype} ({exc})")
                self._skipped.add(name)
                continue
            profile, offered = self._subscription_qos(name)
            self.writer.add_topic(name, msgtype, offered)
            self.counts[name] = 0
            self._subs[name] = self.create_subscription(
                cls, name, lambda data, _n=name, _t=msgtype: self._on_message(_n, _t, data), profile, raw=True
            )
            self.get_logger().info(f"recording {name} [{msgtype}]")

    # -- writing ---------------------------------------------------------------------------------
    def _on_message(self, name: str, msgtype: str, data: bytes) -> None:
        if self.failed:
            return
        try:
            self.writer.write_raw(name, data, self.get_clock().now().nanoseconds)
        except BagError as exc:
            self.failed = str(exc)
            self.get_logger().error(f"recording stopped: {exc}")
            return
        self.counts[name] += 1
        if msgtype == topics_mod.SAMPLE_BLOCK_TYPE and name not in self._described:
            self._described.add(name)
            self._describe_stream(name, data)

    def _describe_stream(self, name: str, data: bytes) -> None:
        try:
            block = deserialize_block(data)
        except Exception as exc:  # a malformed first message: record it anyway, describe nothing
            self.get_logger().warning(f"{name}: first SampleBlock does not decode ({exc}); recorded as is")
            return
        self.writer.set_custom_data(f"{name}.sample_rate_hz", f"{block.sample_rate:g}")
        self.writer.set_custom_data(f"{name}.quantity", block.quantity)
        self.writer.set_custom_data(f"{name}.unit", block.unit)
        if "/daq/" in name:
            self._gearboxes.add(name.split("/daq/")[0] or "/")
            self.writer.set_custom_data("gearbox_ids", ",".join(sorted(self._gearboxes)))

    def close(self) -> None:
        """Stop recording and finalise the bag (metadata.yaml). Idempotent."""
        for timer in list(self.timers):
            self.destroy_timer(timer)
        self.writer.close()
