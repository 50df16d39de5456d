"""The independent reader of the integration tests: bags decoded by the `rosbags` library (pure
Python, its own CDR decoder) from the message definitions stored in the bag, nothing of ours."""
from __future__ import annotations

from pathlib import Path


def decode_with_rosbags(path: Path, topics: set[str]) -> dict[str, list]:
    """Decoded messages of `topics`, in the bag's order."""
    from rosbags.highlevel import AnyReader

    out = {t: [] for t in topics}
    with AnyReader([path]) as reader:
        for conn, _, raw in reader.messages():
            if conn.topic in out:
                out[conn.topic].append(reader.deserialize(raw, conn.msgtype))
    return out
