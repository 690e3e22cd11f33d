"""``accompany bag repair PATH``: make a killed recording a normal bag again.

A recorder stopped with SIGKILL leaves MCAP files without their summary and footer (and
often no metadata.yaml). The readable records are streamed with the ``mcap`` library up
to the first damaged one and written again with rosbags' Writer, which produces a fresh
MCAP index and summary and a fresh metadata.yaml. Nothing is deleted: the original
folder is kept beside the repaired one as ``<name>.broken``.
"""

from __future__ import annotations

from pathlib import Path

from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.interfaces import Connection
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore

from accompany_ros.evaluate.errors import EvalArgumentError, EvalError
from accompany_ros.evaluate.source import _why


def repair(path: Path) -> list[str]:
    """Repair the bag at ``path`` in place; returns lines describing what was done."""
    if not path.exists():
        raise EvalArgumentError(f"{path}: no such file or folder")
    files = sorted(path.glob("*.mcap")) if path.is_dir() else [path]
    if not files or not all(f.suffix == ".mcap" for f in files):
        raise EvalArgumentError(f"{path}: repair needs a rosbag2 folder with .mcap files, or an .mcap file")
    folder = path if path.is_dir() else path.with_suffix("")
    work = folder.with_name(folder.name + ".repairing")
    if work.exists():
        raise EvalError(f"{work} exists (an interrupted repair?); remove it first")
    work.mkdir()
    out = work / folder.name  # rosbags names the storage file after the folder
    store = get_typestore(Stores.EMPTY)
    writer = Writer(out, version=9, storage_plugin=StoragePlugin.MCAP)
    lines = []
    total = 0
    with writer:
        conns: dict[tuple[str, int], Connection] = {}
        for f in files:
            n, note = _copy(f, writer, store, conns)
            total += n
            lines.append(f"{f.name}: {n} messages recovered" + (f" ({note})" if note else ""))
    if total == 0:
        _remove_tree(out)
        work.rmdir()
        raise EvalError(f"{path}: no readable messages")
    backup = folder.with_name(folder.name + ".broken")
    if path.is_dir():
        path.rename(backup)
    else:
        backup.mkdir()
        path.rename(backup / path.name)
    out.rename(folder)
    work.rmdir()
    lines.append(f"wrote {folder} (fresh MCAP summary and metadata.yaml); original kept as {backup}")
    return lines


def _copy(f: Path, writer: Writer, store: object, conns: dict[tuple[str, int], Connection]) -> tuple[int, str]:
    from rosbags.typesys.store import Typestore

    assert isinstance(store, Typestore)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Connection] = {}
    n = 0
    note = ""
    with f.open("rb") as fh:
        records = StreamReader(fh, validate_crcs=True).records
        while True:
            try:
                rec = next(records)
            except StopIteration:
                break
            except Exception as err:  # noqa: BLE001 - any damage ends the readable part
                note = f"the rest of the file is unreadable: {_why(err)}"
                break
            if isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                sch = schemas.get(rec.schema_id)
                if sch is None or sch.encoding != "ros2msg":
                    continue
                key = (rec.topic, rec.schema_id)
                if key not in conns:
                    text = sch.data.decode()
                    try:
                        store.register(get_types_from_msg(text, sch.name))
                        rihs = store.hash_rihs01(sch.name)
                    except TypesysError as err:
                        raise EvalError(f"{f.name}: cannot read the definition of {sch.name}: {err}") from err
                    conns[key] = writer.add_connection(rec.topic, sch.name, msgdef=text, rihs01=rihs)
                channels[rec.id] = conns[key]
            elif isinstance(rec, Message) and rec.channel_id in channels:
                writer.write(channels[rec.channel_id], rec.log_time, rec.data)
                n += 1
    return n, note


def _remove_tree(p: Path) -> None:
    for child in p.iterdir():
        child.unlink()
    p.rmdir()
