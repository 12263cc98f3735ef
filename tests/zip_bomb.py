"""A real zip bomb for the size-limit tests: a neural-state archive whose member unpacks to ~800 MB of zeros
and packs to under 1 MB. Written by hand (zipfile would have to compress all 800 MB, seconds of work):
a 1 MiB block of zeros deflated once with a full flush resets the compressor, so the same bytes repeated
are a valid deflate stream of that many blocks."""
import io
import struct
import zipfile
import zlib

MIB = 1 << 20


def _deflate_zeros(mib: int) -> tuple[bytes, int, int]:
    c = zlib.compressobj(9, zlib.DEFLATED, -15)
    block = c.compress(bytes(MIB)) + c.flush(zlib.Z_FULL_FLUSH)
    tail = zlib.compressobj(9, zlib.DEFLATED, -15).flush()          # an empty final block
    crc = 0
    zeros = bytes(MIB)
    for _ in range(mib):
        crc = zlib.crc32(zeros, crc)
    return block * mib + tail, crc, mib * MIB


def _zip(entries) -> bytes:
    """entries: (name, method, compressed bytes, crc, uncompressed size)."""
    out, central = io.BytesIO(), []
    for name, method, data, crc, size in entries:
        offset, raw = out.tell(), name.encode()
        out.write(struct.pack("<IHHHHHIIIHH", 0x04034B50, 20, 0, method, 0, 0x21, crc, len(data), size, len(raw), 0))
        out.write(raw + data)
        central.append(struct.pack("<IHHHHHHIIIHHHHHII", 0x02014B50, 20, 20, 0, method, 0, 0x21, crc, len(data),
                                   size, len(raw), 0, 0, 0, 0, 0, offset) + raw)
    start = out.tell()
    out.write(b"".join(central))
    out.write(struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, len(entries), len(entries), out.tell() - start, start, 0))
    return out.getvalue()


def bomb_archive(good: bytes, member: str = "w.npy", mib: int = 800) -> bytes:
    """``good`` (a valid archive) with ``member`` replaced by ``mib`` MiB of deflated zeros."""
    entries = []
    with zipfile.ZipFile(io.BytesIO(good)) as zf:
        for info in zf.infolist():
            if info.filename == member:
                entries.append((member, zipfile.ZIP_DEFLATED, *_deflate_zeros(mib)))
            else:
                data = zf.read(info)
                c = zlib.compressobj(6, zlib.DEFLATED, -15)
                entries.append((info.filename, zipfile.ZIP_DEFLATED, c.compress(data) + c.flush(),
                                zlib.crc32(data), len(data)))
    return _zip(entries)
