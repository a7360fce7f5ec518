"""rclpy QoS profiles built from the settings in :mod:`gear_stream.topics`."""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from gear_stream import topics


def profile(settings: dict) -> QoSProfile:
    """An rclpy QoSProfile from a rosbag2-style settings dict (see :func:`topics.qos_settings`)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST if settings["history"] == "keep_last" else HistoryPolicy.KEEP_ALL,
        depth=int(settings["depth"]),
        reliability={"reliable": ReliabilityPolicy.RELIABLE, "best_effort": ReliabilityPolicy.BEST_EFFORT}[
            settings["reliability"]
        ],
        durability={"volatile": DurabilityPolicy.VOLATILE, "transient_local": DurabilityPolicy.TRANSIENT_LOCAL}[
            settings["durability"]
        ],
    )


def settings_of(p: QoSProfile) -> dict:
    """The rosbag2-style settings dict of an rclpy profile (for offered_qos_profiles)."""
    rel = {ReliabilityPolicy.RELIABLE: "reliable", ReliabilityPolicy.BEST_EFFORT: "best_effort"}.get(
        p.reliability, "reliable"
    )
    dur = {DurabilityPolicy.VOLATILE: "volatile", DurabilityPolicy.TRANSIENT_LOCAL: "transient_local"}.get(
        p.durability, "volatile"
    )
    return topics.qos_settings(reliability=rel, depth=int(p.depth), durability=dur)


DAQ = profile(topics.DAQ_QOS)
#: What the project's own DAQ subscribers use (gear_diag_node, gear-bag record): reliable KEEP_ALL.
#: DDS acknowledges a message when it is received, not when it is taken, so a publisher pacing on
#: acknowledgements (gear-bag play --rate 0, gear_sim_node realtime:=false) can run ahead of a
#: keep-last reader busy with an analysis, and the reader's queue then overwrites samples. A
#: KEEP_ALL reader keeps them (compatible with any publisher's history; bounded by Fast DDS's
#: resource limits, beyond which it stops acknowledging: a publisher pacing on acknowledgements
#: then waits, a keep-last writer running in real time overwrites its oldest unacknowledged).
DAQ_SUBSCRIBER = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.VOLATILE)
HEALTH = profile(topics.HEALTH_QOS)
DIAGNOSTICS = profile(topics.DIAGNOSTICS_QOS)
VIEW = profile(topics.VIEW_QOS)
