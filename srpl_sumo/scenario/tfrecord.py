"""TFRecord framing, written here: records of `uint64 length | uint32 masked_crc32c(length) |
data | uint32 masked_crc32c(data)`, little-endian; both CRCs are checked on reading.

CRC32C (Castagnoli, reflected polynomial 0x82F63B78) is computed with a table; inputs of more
than 4 KiB are split into equal chunks whose CRCs are computed side by side with numpy and then
combined with the GF(2) "append zeros" operator, which keeps multi-megabyte records fast.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from .errors import ScenarioError

_POLY = 0x82F63B78
_MASK_DELTA = 0xA282EAD8


def _make_table() -> np.ndarray:
    table = np.zeros(256, dtype=np.uint32)
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ _POLY if c & 1 else c >> 1
        table[i] = c
    return table


_TABLE = _make_table()
_TABLE_LIST = [int(x) for x in _TABLE]


def _crc_register_slow(reg: int, data: bytes) -> int:
    t = _TABLE_LIST
    for b in data:
        reg = t[(reg ^ b) & 0xFF] ^ (reg >> 8)
    return reg


def _apply(cols: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """Apply the GF(2) 32x32 matrix given by its 32 column images to every uint32 in `vec`."""
    out = np.zeros_like(vec)
    for k in range(32):
        out ^= np.where((vec >> np.uint32(k)) & np.uint32(1), cols[k], np.uint32(0))
    return out


def _zeros_operator(n_bytes: int) -> np.ndarray:
    """Columns of the linear map reg -> register after `n_bytes` zero bytes."""
    basis = np.array([1 << k for k in range(32)], dtype=np.uint32)
    one = np.array([_crc_register_slow(int(b), b"\x00") for b in basis], dtype=np.uint32)
    result = basis.copy()
    power = one
    while n_bytes:
        if n_bytes & 1:
            result = _apply(power, result)
        n_bytes >>= 1
        if n_bytes:
            power = _apply(power, power)
    return result


_OP_CACHE: dict[int, np.ndarray] = {}


def _op(n_bytes: int) -> np.ndarray:
    if n_bytes not in _OP_CACHE:
        _OP_CACHE[n_bytes] = _zeros_operator(n_bytes)
    return _OP_CACHE[n_bytes]


def _crc_register_fast(data: bytes) -> int:
    """Register after `data` starting from 0, chunk-parallel; leading zero bytes do not change it."""
    n = len(data)
    chunks = 1 << max(0, min(12, (n // 256).bit_length() - 1))
    chunk_len = -(-n // chunks)
    buf = np.zeros(chunks * chunk_len, dtype=np.uint8)
    buf[len(buf) - n:] = np.frombuffer(data, dtype=np.uint8)
    rows = buf.reshape(chunks, chunk_len)
    reg = np.zeros(chunks, dtype=np.uint32)
    table = _TABLE
    ff = np.uint32(0xFF)
    eight = np.uint32(8)
    for j in range(chunk_len):
        reg = table[(reg ^ rows[:, j]) & ff] ^ (reg >> eight)
    seg = chunk_len
    while len(reg) > 1:
        reg = _apply(_op(seg), reg[0::2]) ^ reg[1::2]
        seg *= 2
    return int(reg[0])


def crc32c(data: bytes) -> int:
    """CRC32C of `data` (init and final xor 0xFFFFFFFF); crc32c(b'123456789') == 0xE3069283."""
    data = bytes(data)
    if len(data) <= 4096:
        return _crc_register_slow(0xFFFFFFFF, data) ^ 0xFFFFFFFF
    head = bytes(a ^ 0xFF for a in data[:4])  # folding the 0xFFFFFFFF start into the data
    return _crc_register_fast(head + data[4:]) ^ 0xFFFFFFFF


def masked_crc32c(data: bytes) -> int:
    c = crc32c(data)
    return (((c >> 15) | (c << 17)) + _MASK_DELTA) & 0xFFFFFFFF


def looks_like_tfrecord(head: bytes) -> bool:
    """True when the first 12 bytes are a record length with its valid masked CRC."""
    if len(head) < 12:
        return False
    (crc,) = struct.unpack("<I", head[8:12])
    return masked_crc32c(head[:8]) == crc


def encode_record(data: bytes) -> bytes:
    length = struct.pack("<Q", len(data))
    return length + struct.pack("<I", masked_crc32c(length)) + data + struct.pack("<I", masked_crc32c(data))


def iter_records(path: str | os.PathLike, data: bytes | None = None) -> Iterator[bytes]:
    """Payloads of a TFRecord file; a bad length, CRC or truncation is a ScenarioError naming the record."""
    path = str(path)
    if data is None:
        try:
            data = Path(path).read_bytes()
        except OSError as e:
            raise ScenarioError(path, "file", f"cannot read ({e.strerror or e})") from None
    view = memoryview(data)
    pos, index = 0, 0
    while pos < len(data):
        field = f"record[{index}]"
        if len(data) - pos < 12:
            raise ScenarioError(path, field, f"truncated header ({len(data) - pos} of 12 bytes)")
        length_bytes = bytes(view[pos:pos + 8])
        (length,) = struct.unpack("<Q", length_bytes)
        (length_crc,) = struct.unpack("<I", view[pos + 8:pos + 12])
        if masked_crc32c(length_bytes) != length_crc:
            raise ScenarioError(path, f"{field}.length", "CRC mismatch (corrupt file)")
        start, end = pos + 12, pos + 12 + length
        if end + 4 > len(data):
            raise ScenarioError(path, field, f"truncated data ({len(data) - start} of {length + 4} bytes)")
        payload = bytes(view[start:end])
        (data_crc,) = struct.unpack("<I", view[end:end + 4])
        if masked_crc32c(payload) != data_crc:
            raise ScenarioError(path, f"{field}.data", "CRC mismatch (corrupt record)")
        yield payload
        pos, index = end + 4, index + 1


def _read_exact(f, n: int, path: str, field: str, what: str) -> bytes:
    data = f.read(n)
    if len(data) != n:
        raise ScenarioError(path, field, f"truncated {what} ({len(data)} of {n} bytes)")
    return data


def _next_header(f, path: str, index: int) -> int | None:
    """The length of the record starting at the file position, None at the end of the file."""
    head = f.read(12)
    if not head:
        return None
    field = f"record[{index}]"
    if len(head) < 12:
        raise ScenarioError(path, field, f"truncated header ({len(head)} of 12 bytes)")
    (length,) = struct.unpack("<Q", head[:8])
    if masked_crc32c(head[:8]) != struct.unpack("<I", head[8:12])[0]:
        raise ScenarioError(path, f"{field}.length", "CRC mismatch (corrupt file)")
    return length


def _read_payload(f, length: int, path: str, index: int) -> bytes:
    field = f"record[{index}]"
    body = _read_exact(f, length + 4, path, field, "data")
    payload = body[:length]
    if masked_crc32c(payload) != struct.unpack("<I", body[length:])[0]:
        raise ScenarioError(path, f"{field}.data", "CRC mismatch (corrupt record)")
    return payload


def stream_records(path: str | os.PathLike) -> Iterator[bytes]:
    """Payloads of a TFRecord file read one at a time (a WOMD shard holds hundreds of scenarios: it is
    never held in memory whole); errors as `iter_records`."""
    path = str(path)
    try:
        f = open(path, "rb")  # noqa: SIM115  (closed by the with below; open errors are reported in one line)
    except OSError as e:
        raise ScenarioError(path, "file", f"cannot read ({e.strerror or e})") from None
    with f:
        index = 0
        while (length := _next_header(f, path, index)) is not None:
            yield _read_payload(f, length, path, index)
            index += 1


def record_offsets(path: str | os.PathLike) -> list[int]:
    """Byte offset of every record, from the 12-byte headers only (the data is skipped, not read)."""
    path = str(path)
    size = os.path.getsize(path)
    out: list[int] = []
    with open(path, "rb") as f:
        while (length := _next_header(f, path, len(out))) is not None:
            start = f.tell() - 12
            if start + 12 + length + 4 > size:
                raise ScenarioError(path, f"record[{len(out)}]", f"truncated data ({size - start - 12} of "
                                                                  f"{length + 4} bytes)")
            out.append(start)
            f.seek(length + 4, os.SEEK_CUR)
    return out


def read_record_at(path: str | os.PathLike, offset: int, index: int) -> bytes:
    """The payload of record `index` starting at byte `offset` (from `record_offsets`), CRCs checked."""
    path = str(path)
    with open(path, "rb") as f:
        f.seek(offset)
        length = _next_header(f, path, index)
        if length is None:
            raise ScenarioError(path, f"record[{index}]", "no record at this offset")
        return _read_payload(f, length, path, index)


def write_records(records: Iterable[bytes], path: str | os.PathLike) -> Path:
    from ..utils.io import atomic_write_bytes

    return atomic_write_bytes(path, b"".join(encode_record(r) for r in records))


def read_tfrecord_scenarios(path: str | os.PathLike, data: bytes | None = None):
    """All WOMD `Scenario` records of a TFRecord file, as model Scenarios."""
    from .womd_proto import scenario_from_proto_bytes

    return [scenario_from_proto_bytes(rec, str(path), i) for i, rec in enumerate(iter_records(path, data))]


def iter_tfrecord_scenarios(path: str | os.PathLike):
    """The WOMD `Scenario` records of a TFRecord file, parsed one at a time as they are read."""
    from .womd_proto import scenario_from_proto_bytes

    for i, rec in enumerate(stream_records(path)):
        yield scenario_from_proto_bytes(rec, str(path), i)


def read_tfrecord_scenario(path: str | os.PathLike, offset: int, index: int):
    """Record `index` (at byte `offset`) of a TFRecord file as a model Scenario, nothing else read."""
    from .womd_proto import scenario_from_proto_bytes

    return scenario_from_proto_bytes(read_record_at(path, offset, index), str(path), index)


def write_tfrecord(scenarios, path: str | os.PathLike) -> Path:
    """Write scenarios as WOMD `Scenario` protos in one TFRecord file, atomically."""
    from .model import Scenario
    from .womd_proto import scenario_to_proto_bytes

    if isinstance(scenarios, Scenario):
        scenarios = [scenarios]
    return write_records([scenario_to_proto_bytes(s) for s in scenarios], path)
