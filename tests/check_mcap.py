#!/usr/bin/env python3
"""Checks a gps-cli run log (run.mcap) with an independent reader: the PyPI `mcap` package
and the `jsonschema` validator (both installed into .venv by scripts/setup.sh).

    check_mcap.py RUN.mcap --conditions train_cw,train_ccw,train_elsewhere --iterations N \
        [--rollouts-every K] [--foxglove-schemas tests/foxglove/jsonschema]

Checks:
- the file reads both through its summary/index (CRCs validated) and as a plain record
  stream, and both give the same messages;
- the channels are exactly /metrics, /log and /correspondence/<c>, /samples/<c>, /scene/<c>
  for every condition c, each with message encoding `json`;
- each channel's schema has the expected name (gps.IterationMetrics,
  gps.CorrespondenceWeights, gps.SampleTrajectory, foxglove.SceneUpdate, foxglove.Log),
  encoding `jsonschema`, and is itself a valid JSON Schema;
- every message decodes as JSON and is valid against its channel's schema;
- with --foxglove-schemas DIR (Foxglove's published JSON Schemas, one DIR/<name>.json per
  schema, from the npm package @foxglove/schemas; scripts/setup.sh writes them to
  tests/foxglove/jsonschema): every message on a channel whose schema is named foxglove.* is
  also valid against Foxglove's own schema of that name, not only against the copy the log
  carries;
- /metrics, /log and each /correspondence/<c> hold one message per iteration, in order;
  /samples/<c> and /scene/<c> hold at least one message per iteration that keeps its rollouts
  (with --rollouts-every K, the run's `[log] rollouts_every`: the multiples of K and the last;
  default 1, every iteration);
- per channel, sequence numbers count up from 0 and log times never decrease.

Prints one JSON line with the message count per topic; exits 1 with a message naming the
topic and message on the first failure.
"""

import argparse
import json
import sys

import jsonschema
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.records import Channel, Message, Schema

SCHEMA_OF_TOPIC_PREFIX = {
    "/metrics": "gps.IterationMetrics",
    "/log": "foxglove.Log",
    "/correspondence/": "gps.CorrespondenceWeights",
    "/samples/": "gps.SampleTrajectory",
    "/scene/": "foxglove.SceneUpdate",
}


class CheckFailed(Exception):
    pass


def expected_schema(topic):
    for prefix, name in SCHEMA_OF_TOPIC_PREFIX.items():
        if topic == prefix or (prefix.endswith("/") and topic.startswith(prefix)):
            return name
    raise CheckFailed(f"unexpected channel {topic!r}")


def indexed_messages(path):
    """(topic, sequence, log_time, data) through the summary and chunk indexes."""
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        if summary is None:
            raise CheckFailed("no summary section (the file was not finished)")
        out = [
            (channel.topic, message.sequence, message.log_time, bytes(message.data))
            for _, channel, message in reader.iter_messages(log_time_order=False)
        ]
        return summary, out


def streamed(path):
    """Schemas, channels and messages read record by record, without the index."""
    schemas, channels, messages = {}, {}, []
    with open(path, "rb") as f:
        for record in StreamReader(f, skip_magic=False, emit_chunks=False, validate_crcs=True).records:
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                if record.channel_id not in channels:
                    raise CheckFailed(f"message on unknown channel id {record.channel_id}")
                messages.append(
                    (channels[record.channel_id].topic, record.sequence, record.log_time, bytes(record.data))
                )
    return schemas, channels, messages


def foxglove_validators(folder, names):
    """A validator of Foxglove's published schema for each foxglove.* name in `names`.

    Foxglove's generated schemas name no $schema draft and use only keywords that mean the same
    in draft 7 and 2020-12 (type, properties, required, items, oneOf, const, minimum,
    maximum); they are self-contained (no $ref). They are checked and applied as 2020-12."""
    try:
        version = open(f"{folder}/VERSION").read().strip()
    except OSError as e:
        raise CheckFailed(f"Foxglove's schemas: {e} (run scripts/setup.sh)")
    out = {}
    for name in sorted(n for n in names if n.startswith("foxglove.")):
        file = f"{folder}/{name}.json"
        try:
            with open(file) as f:
                document = json.load(f)
        except (OSError, ValueError) as e:
            raise CheckFailed(f"Foxglove's schema {name} ({file}): {e}")
        if document.get("title") != name:
            raise CheckFailed(f"{file}: title {document.get('title')!r}, expected {name!r}")
        out[name] = validator(document, f"Foxglove's schema {name}")
    return version, out


def validator(document, what):
    """A validator of the JSON Schema `document` (draft 2020-12 unless it names its draft),
    after checking that the document is itself a valid schema."""
    cls = jsonschema.validators.validator_for(document, default=jsonschema.Draft202012Validator)
    try:
        cls.check_schema(document)
    except jsonschema.SchemaError as e:
        raise CheckFailed(f"{what}: not a valid JSON Schema: {e.message}")
    return cls(document)


def first_error(v, body):
    errors = sorted(v.iter_errors(body), key=lambda e: list(e.path))
    return errors[0] if errors else None


def check(path, conditions, iterations, foxglove_schemas=None, rollouts_every=1):
    summary, messages = indexed_messages(path)
    schemas, channels, stream_messages = streamed(path)
    if sorted(messages) != sorted(stream_messages):
        raise CheckFailed(
            f"indexed read gives {len(messages)} messages, streamed read {len(stream_messages)}, or they differ"
        )
    expected_topics = {"/metrics", "/log"}
    for c in conditions:
        expected_topics |= {f"/correspondence/{c}", f"/samples/{c}", f"/scene/{c}"}
    topics = {ch.topic for ch in channels.values()}
    if topics != expected_topics:
        raise CheckFailed(
            f"channels differ: missing {sorted(expected_topics - topics)}, unexpected {sorted(topics - expected_topics)}"
        )
    if {ch.topic for ch in summary.channels.values()} != topics:
        raise CheckFailed("the summary's channels differ from the file's")
    validators = {}
    for ch in channels.values():
        if ch.message_encoding != "json":
            raise CheckFailed(f"{ch.topic}: message encoding {ch.message_encoding!r}, expected 'json'")
        schema = schemas.get(ch.schema_id)
        if schema is None:
            raise CheckFailed(f"{ch.topic}: schema id {ch.schema_id} not in the file")
        want = expected_schema(ch.topic)
        if schema.name != want:
            raise CheckFailed(f"{ch.topic}: schema {schema.name!r}, expected {want!r}")
        if schema.encoding != "jsonschema":
            raise CheckFailed(f"{ch.topic}: schema encoding {schema.encoding!r}, expected 'jsonschema'")
        try:
            document = json.loads(schema.data)
        except ValueError as e:
            raise CheckFailed(f"schema {schema.name}: not JSON: {e}")
        validators[ch.topic] = validator(document, f"schema {schema.name}")
    # Foxglove's own schema of each foxglove.* channel, by topic.
    foxglove = {}
    foxglove_version = None
    if foxglove_schemas is not None:
        names = {schemas[ch.schema_id].name for ch in channels.values()}
        foxglove_version, by_name = foxglove_validators(foxglove_schemas, names)
        foxglove = {
            ch.topic: by_name[schemas[ch.schema_id].name]
            for ch in channels.values()
            if schemas[ch.schema_id].name in by_name
        }

    counts = {t: 0 for t in sorted(topics)}
    last = {}
    per_iteration = {t: [] for t in topics}
    for topic, sequence, log_time, data in messages:
        where = f"{topic} message {sequence}"
        try:
            body = json.loads(data)
        except ValueError as e:
            raise CheckFailed(f"{where}: not JSON: {e}")
        e = first_error(validators[topic], body)
        if e is not None:
            raise CheckFailed(f"{where}: does not match its schema at {list(e.path)}: {e.message}")
        if topic in foxglove:
            e = first_error(foxglove[topic], body)
            if e is not None:
                raise CheckFailed(
                    f"{where}: does not match Foxglove's published schema "
                    f"(@foxglove/schemas {foxglove_version}) at {list(e.path)}: {e.message}"
                )
        expected_sequence, previous_time = last.get(topic, (0, 0))
        if sequence != expected_sequence:
            raise CheckFailed(f"{where}: sequence {sequence}, expected {expected_sequence}")
        if log_time < previous_time:
            raise CheckFailed(f"{where}: log time {log_time} before the previous {previous_time}")
        last[topic] = (sequence + 1, log_time)
        counts[topic] += 1
        if "iteration" in body:
            per_iteration[topic].append(body["iteration"])
    # The iterations whose rollout topics the run kept (`[log] rollouts_every`).
    kept = [k for k in range(iterations) if k % rollouts_every == 0 or k == iterations - 1]
    for topic in topics:
        seen = per_iteration[topic]
        if topic in ("/metrics",) or topic.startswith("/correspondence/"):
            if seen != list(range(iterations)):
                raise CheckFailed(f"{topic}: iterations {seen}, expected 0..{iterations - 1} once each")
        elif topic.startswith("/samples/") and sorted(set(seen)) != kept:
            raise CheckFailed(f"{topic}: messages for iterations {sorted(set(seen))}, expected {kept}")
        if topic in ("/log",) and counts[topic] != iterations:
            raise CheckFailed(f"{topic}: {counts[topic]} messages, expected one per iteration ({iterations})")
        if topic.startswith("/scene/") and counts[topic] < len(kept):
            raise CheckFailed(f"{topic}: {counts[topic]} messages, expected at least {len(kept)}")
    return counts, foxglove_version, sorted(set(foxglove) & topics)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("mcap")
    parser.add_argument("--conditions", required=True, help="comma-separated training conditions")
    parser.add_argument("--iterations", required=True, type=int)
    parser.add_argument("--rollouts-every", type=int, default=1)
    parser.add_argument(
        "--foxglove-schemas",
        metavar="DIR",
        help="also validate foxglove.* messages against Foxglove's published schemas in DIR",
    )
    args = parser.parse_args()
    try:
        counts, foxglove_version, foxglove_topics = check(
            args.mcap, [c for c in args.conditions.split(",") if c], args.iterations, args.foxglove_schemas,
            args.rollouts_every
        )
    except CheckFailed as e:
        print(f"check_mcap: {args.mcap}: {e}", file=sys.stderr)
        sys.exit(1)
    except Exception as e:  # the reader's own errors: truncated or corrupt files
        print(f"check_mcap: {args.mcap}: unreadable: {type(e).__name__}: {e}", file=sys.stderr)
        sys.exit(1)
    report = {"file": args.mcap, "messages": counts}
    if args.foxglove_schemas is not None:
        report["foxglove_schemas"] = {"version": foxglove_version, "topics": foxglove_topics}
    print(json.dumps(report))


if __name__ == "__main__":
    main()
