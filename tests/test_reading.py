"""gunzip (datacur.scanners.reading) against zlib: the same bytes for every file zlib reads, and a
FrameFileError for every file it rejects, whatever the gzip trailer claims."""

import gzip
import zlib

import pytest
from hypothesis import given
from hypothesis import strategies as st

from datacur.scanners.reading import FrameFileError, gunzip


def zlib_gunzip(raw: bytes) -> bytes | None:
    """What zlib makes of a whole gzip file: its content, or None when it is broken or cut short."""
    decompressor = zlib.decompressobj(wbits=31)
    try:
        data = decompressor.decompress(raw)
    except zlib.error:
        return None
    return data if decompressor.eof else None


def mutated(content: bytes, cut: int, trailer: int | None, flip: int | None) -> bytes:
    raw = bytearray(gzip.compress(content, mtime=0))
    if flip is not None:
        raw[flip % len(raw)] ^= 0x55
    if trailer is not None:
        raw[-4:] = trailer.to_bytes(4, "little")
    return bytes(raw[: len(raw) - cut])


@given(
    content=st.binary(max_size=3000) | st.text(max_size=2000).map(str.encode),
    cut=st.integers(0, 12) | st.just(0),
    trailer=st.none() | st.integers(0, 2**32 - 1) | st.sampled_from([0, 1, 2**32 - 1]),
    flip=st.none() | st.integers(0, 4000),
)
def test_gunzip_reads_what_zlib_reads_and_rejects_the_rest(content, cut, trailer, flip):
    raw = mutated(content, cut, trailer, flip)
    expected = zlib_gunzip(raw)
    if not raw:
        with pytest.raises(FrameFileError, match="empty file"):
            gunzip(raw)
    elif expected is None:
        with pytest.raises(FrameFileError) as error:
            gunzip(raw)
        assert error.value.kind in ("bad_gzip", "truncated_gzip")
    else:
        assert bytes(gunzip(raw)) == expected


def test_an_intact_file_is_its_content():
    content = b'{"speed": 1.5, "route": [[1.0, 2.0]]}' * 300
    assert bytes(gunzip(gzip.compress(content, compresslevel=9))) == content
    assert bytes(gunzip(gzip.compress(b"", mtime=0))) == b""  # empty content: zlib's answer too
