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


def write_records(records: Iterable[bytes], path: str | os.PathLike) -> Path:
    from ..utils.io import atomic_write_bytes

    return atomic_write_bytes(path, b"".join(encode_record(r) for r in records))


def read_tfrecord_scenarios(path: str | os.PathLike, data: bytes | None = None):
    """All WOMD `Scenario` records of a TFRecord file, as model Scenarios."""
    from .womd_proto import scenario_from_proto_bytes

    return [scenario_from_proto_bytes(rec, str(path), i) for i, rec in enumerate(iter_records(path, data))]


def write_tfrecord(scenarios, path: str | os.PathLike) -> Path:
    """Write scenarios as WOMD `Scenario` protos in one TFRecord file, atomically."""
    from .model import Scenario
    from .womd_proto import scenario_to_proto_bytes

    if isinstance(scenarios, Scenario):
        scenarios = [scenarios]
    return write_records([scenario_to_proto_bytes(s) for s in scenarios], path)
