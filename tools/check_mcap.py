#!/usr/bin/env python3
"""Check MCAP files written by afc's recorder with the official `mcap` Python package.

Usage: tools/check_mcap.py FILE.mcap [FILE.mcap ...]

For each file: every channel has a schema of encoding `jsonschema` (whose data is JSON) and
message encoding `json`, and every message decodes as JSON without NaN or Infinity (which
Python's json module would otherwise accept). Prints `path: N channels, M messages, ok` per
file; on the first problem in a file prints it to stderr, goes on with the next file and
exits 1 at the end. Needs `pip install mcap`.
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


def main(argv):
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
