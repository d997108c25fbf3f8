"""BlockMcapWriter writes files the mcap package reads with and without the summary."""
import io

import numpy as np
import pytest
from mcap.reader import NonSeekingReader, make_reader

from recorder.mcap_file import BlockMcapWriter, McapFileError


def _write(stream, compression="zstd"):
    w = BlockMcapWriter(stream, profile="ros2", library="test", compression=compression)
    sid = w.register_schema("test/Block", "ros2msg", b"uint8[4] data")
    a = w.register_channel("/a", "cdr", sid, {"k": "v"})
    b = w.register_channel("/b", "json", 0)
    w.add_metadata("episode", {"task": "x"})
    payloads = np.arange(40, dtype=np.uint8).reshape(10, 4)
    w.add_message_block(a, np.arange(10) * 1000 + 5000, np.arange(10), payloads)
    w.add_message(b, 4000, b'{"n": 1}', 7)  # earlier than the block: the index must sort it
    w.flush()
    w.add_message_block(a, np.arange(10, 20) * 1000 + 5000, np.arange(10, 20) + 2**32, payloads)
    w.finish()
    return payloads


@pytest.mark.parametrize("compression", ["zstd", ""])
def test_indexed_file_reads_back_in_time_order(compression):
    stream = io.BytesIO()
    payloads = _write(stream, compression)
    reader = make_reader(io.BytesIO(stream.getvalue()))
    summary = reader.get_summary()
    assert summary.statistics.message_count == 21
    assert summary.statistics.chunk_count == 2
    assert summary.statistics.channel_message_counts == {1: 20, 2: 1}
    assert summary.statistics.message_start_time == 4000 and summary.statistics.message_end_time == 24000
    messages = list(reader.iter_messages())
    assert [m.log_time for _, _, m in messages] == [4000] + [5000 + 1000 * i for i in range(20)]
    assert messages[0][1].topic == "/b" and messages[0][2].data == b'{"n": 1}' and messages[0][2].sequence == 7
    block = [m for _, c, m in messages if c.topic == "/a"]
    assert [m.sequence for m in block] == list(range(20))  # wrapped modulo 2**32
    assert all(m.data == bytes(payloads[i % 10]) for i, m in enumerate(block))
    assert block[0].publish_time == block[0].log_time
    assert messages[1][1].metadata == {"k": "v"}
    assert [(m.name, m.metadata) for m in reader.iter_metadata()] == [("episode", {"task": "x"})]
    # Time-window reads go through chunk and message indexes.
    window = list(reader.iter_messages(starting_at=9000, ending_before=12000))
    assert [m.log_time for _, _, m in window] == [9000, 10000, 11000]


def test_stream_reader_sees_the_same_messages():
    stream = io.BytesIO()
    _write(stream)
    seq = [m.sequence for _, _, m in NonSeekingReader(io.BytesIO(stream.getvalue())).iter_messages(log_time_order=False)]
    assert sorted(seq) == sorted(list(range(20)) + [7])


def test_bad_block_shapes_and_unknown_channels_are_refused():
    w = BlockMcapWriter(io.BytesIO(), profile="", library="test")
    with pytest.raises(McapFileError, match="unknown channel"):
        w.add_message(3, 0, b"")
    cid = w.register_channel("/a", "json", 0)
    with pytest.raises(McapFileError, match="payloads"):
        w.add_message_block(cid, np.arange(2), np.arange(3), np.zeros((2, 4), np.uint8))
    with pytest.raises(McapFileError, match="unknown schema"):
        w.register_channel("/b", "cdr", 9)
    w.finish()
    with pytest.raises(McapFileError, match="finished"):
        w.add_message(cid, 0, b"{}")
