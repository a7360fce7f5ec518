"""One block of consecutive samples of one DAQ channel, in numpy form (ROS-free).

This is the in-memory twin of ``gear_msgs/msg/SampleBlock``: the simulator produces these, the
bag reader yields them, and the diagnostics core consumes them. Codecs to and from the ROS message
live in :mod:`gear_stream.codec`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(slots=True)
class ChannelBlock:
    """Consecutive samples of one channel, as an NI DAQ delivers them.

    Treat it as immutable (nothing here changes a block after it is made). It is a slotted, not
    a frozen, dataclass: a frozen one's ``__init__`` costs 3x more, and the live nodes make one
    per received message (300 per second per gearbox).

    Attributes
    ----------
    samples:
        1-D float32 array of sample values in ``unit``.
    first_sample:
        Index of ``samples[0]`` since the stream started (gaps/repeats are detectable).
    sample_rate:
        Sampling rate in Hz.
    stamp_ns:
        Acquisition time of ``samples[0]`` in nanoseconds (ROS time: since the epoch or sim time).
    quantity:
        What is measured, e.g. ``"acceleration"``, ``"angular_velocity"``, ``"torque"``, ``"voltage"``.
    unit:
        SI unit string: ``"m/s^2"``, ``"rad/s"``, ``"N.m"`` or ``"V"``.
    frame_id:
        The sensor's name (the message header's frame_id).
    """

    samples: np.ndarray
    first_sample: int
    sample_rate: float
    stamp_ns: int
    quantity: str
    unit: str
    frame_id: str = ""

    def __post_init__(self) -> None:
        a = self.samples
        if type(a) is not np.ndarray or a.dtype != np.float32:  # noqa: E721 - the exact type is the fast path
            a = np.asarray(a).astype(np.float32, copy=False)
            self.samples = a
        if a.ndim != 1:
            raise ValueError(f"ChannelBlock.samples must be 1-D, got shape {a.shape}")
        # math, not numpy: this runs for every received message (300/s per gearbox)
        if not (self.sample_rate > 0 and math.isfinite(self.sample_rate)):
            raise ValueError(f"ChannelBlock.sample_rate must be a positive finite Hz value, got {self.sample_rate!r}")
        if self.first_sample < 0:
            raise ValueError(f"ChannelBlock.first_sample must be >= 0, got {self.first_sample}")

    def __repr__(self) -> str:
        return (
            f"ChannelBlock({self.quantity} [{self.unit}] {self.frame_id!r}, samples {self.first_sample}"
            f"..{self.end_sample} at {self.sample_rate:g} Hz, stamp {self.stamp_ns} ns)"
        )

    def __len__(self) -> int:
        return int(self.samples.shape[0])

    @property
    def end_sample(self) -> int:
        """Index one past the last sample."""
        return self.first_sample + len(self)

    @property
    def duration_s(self) -> float:
        """Time span covered by the block in seconds (len / sample_rate)."""
        return len(self) / self.sample_rate


def continues(prev: ChannelBlock, nxt: ChannelBlock) -> bool:
    """Whether ``nxt`` starts exactly where ``prev`` ends (next first_sample), with the same rate,
    quantity, unit and frame: only such blocks may be joined without hiding a gap or a change."""
    return (nxt.first_sample == prev.end_sample and nxt.sample_rate == prev.sample_rate
            and nxt.quantity == prev.quantity and nxt.unit == prev.unit and nxt.frame_id == prev.frame_id)


def join_blocks(blocks: list[ChannelBlock]) -> ChannelBlock:
    """One block of consecutive ``blocks`` (each :func:`continues` the previous one); stamp and
    labels of the first."""
    if len(blocks) == 1:
        return blocks[0]
    b0 = blocks[0]
    return ChannelBlock(np.concatenate([b.samples for b in blocks]), b0.first_sample, b0.sample_rate, b0.stamp_ns,
                        b0.quantity, b0.unit, b0.frame_id)
