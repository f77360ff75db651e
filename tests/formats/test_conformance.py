"""The MCAP format's own conformance suite, read by ``formats`` in three ways.

The suite (``shared/mcap-conformance/``, beside the repository: ``<clone>/../shared``;
``SHEARER_MCAP_CONFORMANCE`` names another place) holds one ``.mcap`` per variant and
the ``.json`` of the records a reader must produce from it. Every variant is read

* streamed: :func:`formats.read_records` must give the records of the ``.json``, in
  file order (chunks expanded, message indexes left out, as the suite lists them);
* indexed: :class:`formats.LogReader` must find the schemas, channels and metadata of
  the ``.json`` and give its messages by channel and time (:meth:`raw_messages`), with
  the message counts and time range they imply, and report no damage;
* recovered: :func:`formats.recover` must report no damage and write a copy that the
  ``mcap`` package reads back with the same schemas, channels, messages, metadata and
  attachments (byte for byte).

``formats`` has no attachment read API: attachments are checked in the streamed
records and in the recovered copy only.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from formats import LogReader, read_records, recover
from formats import records as rec

_REPO = Path(__file__).resolve().parents[2]
_SUITE = Path(
    os.environ.get("SHEARER_MCAP_CONFORMANCE", _REPO.parent / "shared" / "mcap-conformance")
)
_VARIANTS = sorted(_SUITE.glob("*/*.mcap")) if _SUITE.is_dir() else []

pytestmark = pytest.mark.skipif(
    not _VARIANTS,
    reason=f"the MCAP conformance suite is not at {_SUITE} (CI has it beside the clone)",
)

Fields = dict[str, Any]


def _s(value: Any) -> Any:
    """A field as the suite writes it: numbers as strings, bytes as lists of strings."""
    if isinstance(value, bytes | bytearray | memoryview):
        return [str(b) for b in bytes(value)]
    if isinstance(value, dict):
        return {str(k): _s(v) for k, v in value.items()}
    if isinstance(value, bool):
        raise TypeError("no booleans in MCAP records")
    return str(value) if isinstance(value, int) else value


def _fields(**kw: Any) -> Fields:
    return {k: _s(v) for k, v in sorted(kw.items())}


def _schema(s: rec.SchemaRecord) -> Fields:
    return _fields(id=s.id, name=s.name, encoding=s.encoding, data=s.data)


def _channel(c: rec.ChannelRecord) -> Fields:
    return _fields(
        id=c.id,
        schema_id=c.schema_id,
        topic=c.topic,
        message_encoding=c.message_encoding,
        metadata=c.metadata,
    )


def _message(channel_id: int, sequence: int, log_time: int, publish_time: int,
             data: bytes) -> Fields:
    return _fields(channel_id=channel_id, sequence=sequence, log_time=log_time,
                   publish_time=publish_time, data=data)


def _record(r: rec.Record) -> tuple[str, Fields]:
    """``(type, fields)`` of a streamed record, named as the suite names them."""
    if isinstance(r, rec.HeaderRecord):
        return "Header", _fields(profile=r.profile, library=r.library)
    if isinstance(r, rec.FooterRecord):
        return "Footer", _fields(summary_start=r.summary_start,
                                 summary_offset_start=r.summary_offset_start,
                                 summary_crc=r.summary_crc)
    if isinstance(r, rec.SchemaRecord):
        return "Schema", _schema(r)
    if isinstance(r, rec.ChannelRecord):
        return "Channel", _channel(r)
    if isinstance(r, rec.MessageRecord):
        return "Message", _message(r.channel_id, r.sequence, r.log_time, r.publish_time,
                                   r.data)
    if isinstance(r, rec.ChunkIndexRecord):
        return "ChunkIndex", _fields(
            message_start_time=r.start_ns, message_end_time=r.end_ns,
            chunk_start_offset=r.chunk_offset, chunk_length=r.chunk_length,
            message_index_offsets=r.message_index_offsets,
            message_index_length=r.message_index_length, compression=r.compression,
            compressed_size=r.compressed_size, uncompressed_size=r.uncompressed_size)
    if isinstance(r, rec.AttachmentRecord):
        return "Attachment", _fields(log_time=r.log_time, create_time=r.create_time,
                                     name=r.name, media_type=r.media_type, data=r.data)
    if isinstance(r, rec.AttachmentIndexRecord):
        return "AttachmentIndex", _fields(
            offset=r.offset, length=r.length, log_time=r.log_time,
            create_time=r.create_time, data_size=r.data_size, name=r.name,
            media_type=r.media_type)
    if isinstance(r, rec.StatisticsRecord):
        return "Statistics", _fields(
            message_count=r.message_count, schema_count=r.schema_count,
            channel_count=r.channel_count, attachment_count=r.attachment_count,
            metadata_count=r.metadata_count, chunk_count=r.chunk_count,
            message_start_time=r.start_ns, message_end_time=r.end_ns,
            channel_message_counts=r.channel_message_counts)
    if isinstance(r, rec.MetadataRecord):
        return "Metadata", _fields(name=r.name, metadata=r.metadata)
    if isinstance(r, rec.MetadataIndexRecord):
        return "MetadataIndex", _fields(offset=r.offset, length=r.length, name=r.name)
    if isinstance(r, rec.SummaryOffsetRecord):
        return "SummaryOffset", _fields(group_opcode=r.group_opcode,
                                        group_start=r.group_start,
                                        group_length=r.group_length)
    if isinstance(r, rec.DataEndRecord):
        return "DataEnd", _fields(data_section_crc=r.data_section_crc)
    raise AssertionError(f"unexpected record {r!r}")


def _expected(path: Path) -> list[tuple[str, Fields]]:
    data = json.loads(path.with_suffix(".json").read_text())
    return [(r["type"], dict(r["fields"])) for r in data["records"]]


def _of(records: list[tuple[str, Fields]], kind: str) -> list[Fields]:
    return [f for t, f in records if t == kind]


def _unique(records: list[Fields]) -> list[Fields]:
    """One of each record by ``id`` (schemas and channels may be repeated), by id."""
    return [f for _id, f in sorted({int(f["id"]): f for f in records}.items())]


def _in_time_order(messages: list[Fields]) -> list[Fields]:
    return sorted(messages, key=lambda m: int(m["log_time"]))  # stable: file order


@pytest.mark.parametrize("path", _VARIANTS, ids=lambda p: p.stem)
def test_streamed_records(path: Path) -> None:
    got = [_record(r) for r in read_records(path) if not isinstance(r, rec.MessageIndexRecord)]
    assert got == _expected(path)


def test_message_indexes_are_streamed(tmp_path: Path) -> None:
    """The suite leaves message indexes out; they are records all the same."""
    mx = [p for p in _VARIANTS if "-mx" in p.stem]
    assert mx
    kinds = {type(r) for r in read_records(mx[0])}
    assert rec.MessageIndexRecord in kinds


@pytest.mark.parametrize("path", _VARIANTS, ids=lambda p: p.stem)
def test_indexed_messages(path: Path) -> None:
    want = _expected(path)
    messages = _in_time_order(_of(want, "Message"))
    r = LogReader(path)
    assert r.damage is None
    assert [_schema(s) for s in r.schema_records.values()] == _unique(_of(want, "Schema"))
    assert [_channel(c) for c in r.channel_records.values()] == _unique(_of(want, "Channel"))
    got = [_message(m.channel_id, m.sequence, m.log_time_ns, m.publish_time_ns, m.data)
           for m in r.raw_messages()]
    assert got == messages
    counts = {cid: sum(m["channel_id"] == str(cid) for m in messages)
              for cid in r.channel_records}
    assert r.message_counts == counts
    times = [int(m["log_time"]) for m in messages]
    assert r.time_range == ((min(times), max(times)) if times else (0, 0))
    for stats in _of(want, "Statistics"):
        assert str(sum(r.message_counts.values())) == stats["message_count"]
    assert r.metadata == {m["name"]: m["metadata"] for m in _of(want, "Metadata")}
    ids = {c.topic: c.id for c in r.channel_records.values()}
    for topic, cid in ids.items():  # by channel and time: the half-open window [t, t + 1)
        for t in sorted(set(times)):
            window = [m.data for m in r.raw_messages(topic, t, t + 1)]
            assert window == [bytes(int(b) for b in m["data"]) for m in messages
                              if int(m["log_time"]) == t and int(m["channel_id"]) == cid]


@pytest.mark.parametrize("path", _VARIANTS, ids=lambda p: p.stem)
def test_recovered_copy(path: Path, tmp_path: Path) -> None:
    want = _expected(path)
    out = tmp_path / "copy.mcap"
    report = recover(path, out)
    assert not report.damaged, str(report)
    with out.open("rb") as f:
        reader = make_reader(f)
        schemas: dict[int, Fields] = {}
        channels: dict[int, Fields] = {}
        messages = []
        for schema, channel, message in reader.iter_messages():
            if schema is not None:
                schemas[schema.id] = _fields(id=schema.id, name=schema.name,
                                             encoding=schema.encoding, data=schema.data)
            channels[channel.id] = _fields(id=channel.id, schema_id=channel.schema_id,
                                           topic=channel.topic,
                                           message_encoding=channel.message_encoding,
                                           metadata=channel.metadata)
            messages.append(_message(message.channel_id, message.sequence, message.log_time,
                                     message.publish_time, message.data))
        metadata = [_fields(name=m.name, metadata=m.metadata) for m in reader.iter_metadata()]
        attachments = [_fields(log_time=a.log_time, create_time=a.create_time, name=a.name,
                               media_type=a.media_type, data=a.data)
                       for a in reader.iter_attachments()]
        summary = reader.get_summary()
    expected_messages = _in_time_order(_of(want, "Message"))
    assert messages == expected_messages
    used = {int(m["channel_id"]) for m in expected_messages}
    assert list(channels.values()) == [c for c in _unique(_of(want, "Channel"))
                                       if int(c["id"]) in used]
    assert list(schemas.values()) == [s for s in _unique(_of(want, "Schema"))
                                      if s["id"] in {c["schema_id"] for c in
                                                     channels.values()}]
    assert metadata == _of(want, "Metadata")
    assert attachments == _of(want, "Attachment")
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == len(expected_messages)
    # Every channel of the source is in the copy's summary, and its schema with it.
    assert sorted(summary.channels) == [int(c["id"]) for c in _unique(_of(want, "Channel"))]
    for channel in summary.channels.values():
        assert channel.schema_id == 0 or channel.schema_id in summary.schemas
