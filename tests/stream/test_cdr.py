"""gear_stream.cdr against rclpy's serializer and rosbags' deserializer (independent implementations)."""
import numpy as np
import pytest

from gear_stream import bag
from gear_stream.blocks import ChannelBlock
from gear_stream.cdr import CdrError, decode_sample_block, encode_sample_blocks

pytestmark = pytest.mark.ros


def _cdr(block: ChannelBlock) -> bytes:
    from rclpy.serialization import serialize_message

    from gear_stream.codec import block_to_msg

    return serialize_message(block_to_msg(block))


@pytest.mark.parametrize("frame_id", ["", "a", "accel", "abcdefg"])
@pytest.mark.parametrize("quantity", ["", "x", "acceleration"])
@pytest.mark.parametrize("n", [0, 1, 256])
def test_decoding_equals_rosbags_for_every_string_alignment(frame_id, quantity, n):
    x = np.random.default_rng(n).standard_normal(n).astype(np.float32)
    data = _cdr(ChannelBlock(x, 12_345_678_901, 25600.0, 1_797_275_760_364_162_625, quantity, "m/s^2", frame_id))
    got, ref = decode_sample_block(data), bag.deserialize_block(data)
    assert (got.first_sample, got.sample_rate, got.stamp_ns, got.quantity, got.unit, got.frame_id) == \
        (ref.first_sample, ref.sample_rate, ref.stamp_ns, ref.quantity, ref.unit, ref.frame_id)
    assert np.array_equal(got.samples, x) and got.samples.dtype == np.float32


def test_big_endian_cdr_is_read_too():

    store = bag.typestore()
    msg = store.deserialize_cdr(_cdr(ChannelBlock(np.arange(4, dtype=np.float32), 7, 1000.0, 5, "q", "V", "f")),
                                "gear_msgs/msg/SampleBlock")
    be = store.serialize_cdr(msg, "gear_msgs/msg/SampleBlock", little_endian=False)
    got = decode_sample_block(be)
    assert got.first_sample == 7 and got.unit == "V" and np.array_equal(got.samples, np.arange(4, dtype=np.float32))


@pytest.mark.parametrize("cut", [0, 3, 10, 30, 60, 87])
def test_truncated_bytes_raise_a_cdr_error(cut):
    data = _cdr(ChannelBlock(np.ones(8, np.float32), 0, 25600.0, 0, "acceleration", "m/s^2", "accel"))
    with pytest.raises(CdrError):
        decode_sample_block(data[:cut])


def test_wrong_encapsulation_is_named():
    with pytest.raises(CdrError, match="encapsulation"):
        decode_sample_block(b"\x00\x03\x00\x00" + bytes(80))


@pytest.mark.parametrize("frame_id", ["", "a", "accel", "abcdefg"])
@pytest.mark.parametrize("quantity,unit", [("", ""), ("x", "V"), ("acceleration", "m/s^2"), ("torque", "N.m")])
@pytest.mark.parametrize("count", [0, 1, 3, 256])
def test_encoding_equals_rclpy_serialization(frame_id, quantity, unit, count):
    x = np.random.default_rng(count).standard_normal((4, count)).astype(np.float32)
    first, fs = 12_345_678_901, 25600.0
    stamps = [1_797_275_760_364_162_625 + k * 10_000_000 for k in range(4)]
    got = encode_sample_blocks(x, first, fs, stamps, quantity, unit, frame_id)
    want = [_cdr(ChannelBlock(x[k], first + k * count, fs, stamps[k], quantity, unit, frame_id)) for k in range(4)]
    # rclpy leaves its alignment padding uninitialised; rosbags' serializer writes it as zeros, as
    # the encoder does: every other byte must be rclpy's
    store, t = bag.typestore(), "gear_msgs/msg/SampleBlock"
    canonical = [bytes(store.serialize_cdr(store.deserialize_cdr(w, t), t)) for w in want]
    assert [len(g) for g in got] == [len(w) for w in want]
    assert got == canonical


def test_encoding_round_trips_through_the_decoder_and_rejects_bad_shapes():
    x = np.arange(12, dtype=np.float64).reshape(3, 4)  # float64 in: float32 on the wire
    msgs = encode_sample_blocks(x, 0, 1000.0, [0, 4_000_000, 8_000_000], "voltage", "V", "tacho")
    blocks = [decode_sample_block(m) for m in msgs]
    assert [b.first_sample for b in blocks] == [0, 4, 8] and [b.stamp_ns for b in blocks] == [0, 4_000_000, 8_000_000]
    assert np.array_equal(np.concatenate([b.samples for b in blocks]), np.arange(12, dtype=np.float32))
    with pytest.raises(ValueError, match="2-D"):
        encode_sample_blocks(np.zeros(4), 0, 1000.0, [0], "q", "V")
    with pytest.raises(ValueError, match="one stamp per message"):
        encode_sample_blocks(np.zeros((2, 4)), 0, 1000.0, [0], "q", "V")
