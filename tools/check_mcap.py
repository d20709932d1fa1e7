#!/usr/bin/env python3
"""Check MCAP files written by afc's recorder with the official `mcap` Python package.

Usage: tools/check_mcap.py FILE.mcap [FILE.mcap ...]
       tools/check_mcap.py --partial FILE

For each file: every channel has a schema of encoding `jsonschema` (whose data is JSON) and
message encoding `json`, and every message decodes as JSON without NaN or Infinity (which
Python's json module would otherwise accept). Prints `path: N channels, M messages, ok` per
file; on the first problem in a file prints it to stderr, goes on with the next file and
exits 1 at the end. Needs `pip install mcap`.

--partial: FILE is the temporary file of a run killed outright (no summary, cut anywhere).
It is read the way a live stream is, in the reader's streaming mode (`make_reader` on a
non-seekable stream, and `StreamReader` for the chunk count), up to the cut, and a JSON
object is printed: `messages` (decoded, each strict JSON), `chunks` (complete Chunk records),
`last_log_time` per topic, and `stopped_by` (the error that ended the read at the cut).
"""

import json
import sys


def reject_constant(name):
    raise ValueError(f"non-finite number {name} in JSON")


def loads_strict(data):
    return json.loads(data, parse_constant=reject_constant)


def check(path, make_reader):
    channels = {}
    messages = 0
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            raise ValueError("no summary section (file not finished?)")
        for ch in summary.channels.values():
            schema = summary.schemas.get(ch.schema_id)
            if schema is None:
                raise ValueError(f"channel {ch.topic}: no schema")
            if schema.encoding != "jsonschema":
                raise ValueError(
                    f"channel {ch.topic}: schema encoding {schema.encoding!r}, expected 'jsonschema'"
                )
            if ch.message_encoding != "json":
                raise ValueError(
                    f"channel {ch.topic}: message encoding {ch.message_encoding!r}, expected 'json'"
                )
            try:
                loads_strict(schema.data)
            except ValueError as e:
                raise ValueError(f"channel {ch.topic}: schema {schema.name} is not JSON: {e}")
            channels[ch.id] = ch.topic
        for _schema, channel, message in reader.iter_messages():
            if channel.id not in channels:
                raise ValueError(f"message on channel {channel.id} missing from the summary")
            try:
                loads_strict(message.data)
            except (ValueError, UnicodeDecodeError) as e:
                raise ValueError(
                    f"{channel.topic} message at log_time {message.log_time}: not valid JSON: {e}"
                )
            messages += 1
    return len(channels), messages


class NonSeekable:
    """A file seen as a pipe: read only, no seek/tell."""

    def __init__(self, f):
        self.f = f

    def read(self, n=-1):
        return self.f.read(n)

    def readinto(self, b):
        return self.f.readinto(b)

    def seekable(self):
        return False

    def readable(self):
        return True


def partial(path):
    from mcap.reader import make_reader
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    result = {"messages": 0, "chunks": 0, "last_log_time": {}, "stopped_by": None}
    with open(path, "rb") as f:
        reader = make_reader(NonSeekable(f))
        try:
            for _schema, channel, message in reader.iter_messages(log_time_order=False):
                loads_strict(message.data)
                result["messages"] += 1
                result["last_log_time"][channel.topic] = message.log_time
        except Exception as e:  # the cut: a truncated record
            result["stopped_by"] = f"{type(e).__name__}: {e}"
    with open(path, "rb") as f:
        try:
            for record in StreamReader(NonSeekable(f), emit_chunks=True).records:
                if isinstance(record, Chunk):
                    result["chunks"] += 1
        except Exception:
            pass
    print(json.dumps(result))
    return 0


def main(argv):
    if len(argv) == 3 and argv[1] == "--partial":
        return partial(argv[2])
    if len(argv) < 2:
        print(f"usage: {argv[0]} FILE.mcap [FILE.mcap ...]", file=sys.stderr)
        return 2
    try:
        from mcap.reader import make_reader
    except ImportError:
        print("error: the `mcap` Python package is missing (pip install mcap)", file=sys.stderr)
        return 2
    failed = False
    for path in argv[1:]:
        try:
            n_channels, n_messages = check(path, make_reader)
        except Exception as e:  # any problem with one file is reported, then the next file
            print(f"{path}: FAILED: {e}", file=sys.stderr)
            failed = True
            continue
        print(f"{path}: {n_channels} channels, {n_messages} messages, ok")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
