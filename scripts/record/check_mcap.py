#!/usr/bin/env python3
"""Opens an MCAP file with the independent reader (the `mcap` package and its ROS 2 decoder) and
prints, as JSON, every channel with its schema, encoding and message count, and one decoded
message per ROS 2 channel. A file cut off by a kill is read linearly up to where it ends: the
output says how it ended. Set up with `bash scripts/setup-mcap-env.sh`, run with
`.venv-mcap/bin/python scripts/record/check_mcap.py FILE.mcap`.
"""
import json
import sys
from collections import Counter

from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2.decoder import DecoderFactory


def summary_counts(path):
    """Channel counts from the summary section, or None when the file has none (cut off)."""
    with open(path, "rb") as f:
        try:
            summary = make_reader(f).get_summary()
        except Exception:  # no footer: the file was cut off
            return None
    if summary is None or summary.statistics is None:
        return None
    return {summary.channels[cid].topic: n for cid, n in summary.statistics.channel_message_counts.items()}


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: check_mcap.py FILE.mcap")
    path = sys.argv[1]
    decoder = DecoderFactory()
    counts, channels, samples = Counter(), {}, {}
    ended = "complete"
    with open(path, "rb") as f:
        reader = NonSeekingReader(f, validate_crcs=True)
        try:
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                counts[channel.topic] += 1
                channels[channel.topic] = {
                    "schema": schema.name if schema else None,
                    "schema_encoding": schema.encoding if schema else None,
                    "message_encoding": channel.message_encoding,
                }
                if channel.topic in samples:
                    continue
                if channel.message_encoding == "cdr":
                    decoded = decoder.decoder_for("cdr", schema)(message.data)
                    samples[channel.topic] = describe(decoded)
                elif channel.message_encoding == "json":
                    samples[channel.topic] = sorted(json.loads(message.data))
        except Exception as e:  # the end of a cut-off file
            ended = f"cut off: {type(e).__name__}: {e}"
    for topic, c in channels.items():
        c["messages"] = counts[topic]
        c["sample"] = samples.get(topic)
    out = {"file": path, "ended": ended, "summary_counts": summary_counts(path), "channels": channels}
    print(json.dumps(out, indent=1, default=str))


def describe(m):
    """The fields a reader checks of a decoded ROS 2 message."""
    name = type(m).__name__
    if hasattr(m, "encoding"):
        return {"type": name, "width": m.width, "height": m.height, "encoding": m.encoding,
                "step": m.step, "bytes": len(m.data), "frame_id": m.header.frame_id}
    if hasattr(m, "child_frame_id"):
        p, q = m.pose.pose.position, m.pose.pose.orientation
        return {"type": name, "x": p.x, "y": p.y, "qz": q.z, "qw": q.w, "v": m.twist.twist.linear.x}
    if hasattr(m, "twist"):
        return {"type": name, "v": m.twist.linear.x, "w": m.twist.angular.z}
    return {"type": name}


if __name__ == "__main__":
    main()
