"""gear_stream.take.BatchTaker: batched takes hand messages on in arrival order across topics."""
from __future__ import annotations

import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros


def _setup(ros_context, spinner, n_topics: int = 2, max_per_topic: int = 1000):  # noqa: ANN001, ANN202
    import rclpy
    from gear_msgs.msg import SampleBlock

    from gear_stream import qos
    from gear_stream.take import BatchTaker

    src = spinner.add(rclpy.create_node("take_src", context=ros_context))
    sink = rclpy.create_node("take_sink", context=ros_context)  # not spun: the taker takes
    taker = BatchTaker(max_per_topic)
    pubs = []
    for k in range(n_topics):
        topic = f"/take/t{k}"
        pubs.append(src.create_publisher(SampleBlock, topic, qos.DAQ))
        taker.add(sink.create_subscription(SampleBlock, topic, lambda _m: None, qos.DAQ_SUBSCRIBER, raw=True), k)
    for p in pubs:
        assert spinner.spin_until(lambda p=p: p.get_subscription_count() > 0, 10)
    return sink, taker, pubs


def _publish_interleaved(pubs, n: int, first_topic_burst: int = 1) -> list[tuple[int, int]]:  # noqa: ANN001
    """n rounds: topic 0 publishes ``first_topic_burst`` messages, the others one each; every
    first_sample is the message's global index."""
    from gear_msgs.msg import SampleBlock

    order = []
    for _ in range(n):
        for k, p in enumerate(pubs):
            for _ in range(first_topic_burst if k == 0 else 1):
                g = len(order)
                p.publish(SampleBlock(first_sample=g, sample_rate=1.0, samples=np.zeros(1, np.float32).tolist()))
                order.append((k, g))
                time.sleep(0.0002)  # distinct reception stamps
    return order


def _firsts(batch) -> list[tuple[int, int]]:  # noqa: ANN001
    from gear_stream.cdr import decode_sample_block

    return [(key, decode_sample_block(m).first_sample) for _, key, m in batch]


def test_messages_come_in_arrival_order_across_topics(ros_context, spinner):
    sink, taker, pubs = _setup(ros_context, spinner, n_topics=3)
    order = _publish_interleaved(pubs, 40)
    time.sleep(0.1)
    batch = taker.take()
    got = _firsts(batch)
    assert got == order, "one batch, sorted by reception time = publication order"
    assert [r for r, _, _ in batch] == sorted(r for r, _, _ in batch)
    assert taker.take() == []
    sink.destroy_node()


def test_a_topic_capped_per_take_holds_back_the_later_messages_of_the_others(ros_context, spinner):
    """With at most 5 messages per topic per take, every take hands on a prefix of the arrival
    order: no topic runs ahead of another (what a replay at --rate 0 would otherwise cause)."""
    sink, taker, pubs = _setup(ros_context, spinner, n_topics=2, max_per_topic=5)
    order = _publish_interleaved(pubs, 15, first_topic_burst=3)  # topic 0 three times as dense
    time.sleep(0.1)
    got: list[tuple[int, int]] = []
    for _ in range(60):
        batch = _firsts(taker.take())
        assert 0 < len(batch) <= 10 or len(got) == len(order)
        got += batch
        assert got == order[:len(got)]
        if len(got) == len(order):
            break
    assert got == order
    sink.destroy_node()


def test_final_take_returns_what_arrived_just_now(ros_context, spinner):
    """A normal take leaves the last CUT_MARGIN_NS of arrivals for the next one; final=True (the
    recorder's close) takes everything."""
    from gear_stream.take import BatchTaker

    sink, taker, pubs = _setup(ros_context, spinner, n_topics=2)
    order = _publish_interleaved(pubs, 5)
    got: list[tuple[int, int]] = []
    t0 = time.monotonic()
    while len(got) < len(order) and time.monotonic() - t0 < 5.0:
        got += _firsts(taker.take(final=True))
    assert got == order
    with pytest.raises(ValueError, match="max_per_topic"):
        BatchTaker(0)
    sink.destroy_node()
