"""LZF (liblzf) compression, the codec of PCL's ``DATA binary_compressed`` point clouds.

The stream is a sequence of tokens. A control byte ``c < 32`` starts a literal run of ``c + 1``
bytes. Otherwise ``c >> 5`` is the match length minus 2 (7 means "add the next byte"), and the low
five bits with the following byte give the back-reference distance minus 1 (at most 8192 bytes).
Matches may overlap the bytes they produce (run-length style).

Both directions are plain Python over *tokens*, not bytes: the decoder copies slices, and the
encoder finds candidate matches for every position at once with numpy, so literal stretches are
skipped in one step. Errors are ``ValueError``; the PCD reader turns them into ``InputError``.
"""

from __future__ import annotations

from bisect import bisect_left

import numpy as np

MAX_OFFSET = 1 << 13  # 8192 bytes back
MAX_MATCH = 264  # 7 + 255 + 2
MAX_LITERAL = 32


def decompress(data: bytes, expected_size: int) -> bytes:
    """Decode an LZF stream that must expand to exactly ``expected_size`` bytes."""
    src = memoryview(bytes(data))
    n = len(src)
    out = bytearray()
    i = 0
    while i < n:
        ctrl = src[i]
        i += 1
        if ctrl < 32:  # literal run
            length = ctrl + 1
            if i + length > n:
                raise ValueError("LZF literal run past the end of the data")
            out += src[i : i + length]
            i += length
        else:  # back-reference
            length = ctrl >> 5
            if length == 7:
                if i >= n:
                    raise ValueError("LZF match length past the end of the data")
                length += src[i]
                i += 1
            if i >= n:
                raise ValueError("LZF match offset past the end of the data")
            ref = len(out) - ((ctrl & 0x1F) << 8) - src[i] - 1
            i += 1
            length += 2
            if ref < 0:
                raise ValueError("LZF back-reference before the start of the output")
            dist = len(out) - ref
            if length <= dist:
                out += out[ref : ref + length]
            else:  # overlapping: repeat the last ``dist`` bytes
                chunk = bytes(out[ref:])
                reps, rest = divmod(length, dist)
                out += chunk * reps + chunk[:rest]
        if len(out) > expected_size:
            raise ValueError(f"LZF data expands beyond the declared {expected_size} bytes")
    if len(out) != expected_size:
        raise ValueError(f"LZF data expands to {len(out)} bytes, expected {expected_size}")
    return bytes(out)


def _candidates(buf: np.ndarray) -> np.ndarray:
    """For each position, the latest earlier position with the same next 3 bytes, else -1."""
    n = buf.size
    prev = np.full(n, -1, dtype=np.int64)
    if n < 3:
        return prev
    b = buf.astype(np.int64)
    key = (b[:-2] << 16) | (b[1:-1] << 8) | b[2:]
    order = np.argsort(key, kind="stable")
    same = key[order[1:]] == key[order[:-1]]
    prev[order[1:][same]] = order[:-1][same]
    pos = np.arange(n)
    prev[(pos - prev) > MAX_OFFSET] = -1
    return prev


def _emit_literals(out: bytearray, data: bytes, start: int, stop: int) -> None:
    while start < stop:
        run = min(MAX_LITERAL, stop - start)
        out.append(run - 1)
        out += data[start : start + run]
        start += run


def _match_lengths(buf: np.ndarray, starts: np.ndarray, refs: np.ndarray) -> np.ndarray:
    """Length of the match at every candidate start (>= 3 by construction, <= MAX_MATCH)."""
    n = buf.size
    limit = np.minimum(MAX_MATCH, n - starts)
    length = np.full(starts.size, 3, dtype=np.int64)
    active = np.flatnonzero(limit > 3)
    k = 3
    while active.size:
        same = buf[starts[active] + k] == buf[refs[active] + k]
        active = active[same]
        length[active] += 1
        k += 1
        active = active[limit[active] > k]
    return np.minimum(length, limit)


def compress(data: bytes) -> bytes:
    """Greedy LZF encoding (matches against the latest earlier occurrence of the next 3 bytes)."""
    data = bytes(data)
    n = len(data)
    buf = np.frombuffer(data, dtype=np.uint8)
    prev = _candidates(buf)
    starts_a = np.flatnonzero(prev >= 0)
    starts_a = starts_a[starts_a <= n - 3]
    refs_a = prev[starts_a]
    lengths = _match_lengths(buf, starts_a, refs_a).tolist()
    starts = starts_a.tolist()
    refs = refs_a.tolist()
    out = bytearray()
    lit_start = 0
    i = 0
    k = 0
    while True:
        k = bisect_left(starts, i, k)
        if k == len(starts):
            break
        i = starts[k]
        length = lengths[k]
        _emit_literals(out, data, lit_start, i)
        off = i - refs[k] - 1
        code = length - 2
        if code < 7:
            out.append((code << 5) | (off >> 8))
        else:
            out.append((7 << 5) | (off >> 8))
            out.append(code - 7)
        out.append(off & 0xFF)
        i += length
        lit_start = i
    _emit_literals(out, data, lit_start, n)
    return bytes(out)
