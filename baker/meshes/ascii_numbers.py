"""Numbers of ascii mesh files, read a block of lines at a time without a Python loop over lines.

Two ways, with the same values bit for bit:
  * `parse_lines` / `lines_with_sentinel`: np.fromstring with a sentinel number after each line,
    so that each line's count of values is checked from the sentinels' positions;
  * `fast_floats` / `fast_ints`: numpy digit arithmetic on the bytes (decimals of up to 15
    digits without exponent, indices without '-'), which frees the GIL so that blocks are read
    on threads; anything else gives None and the caller falls back to np.fromstring.
Blocks (`blocks_of`) are about BLOCK_BYTES long.  Used by the OBJ, PLY and STL readers.
"""

from __future__ import annotations

import numpy as np

FLOAT_SENTINEL = -7.0e307                  # a number after each line: its count is checked
INT_SENTINEL = -9111111111111111111
BLOCK_BYTES = 16 << 20                     # ascii parsed in blocks of about this many bytes


def parse_lines(block: bytes, prefix: bytes, dtype, sentinel, lines: int) -> np.ndarray | None:
    """(lines, k) values of a block of `lines` lines, each `prefix` + k numbers + newline, or
    None when a line has another count or a token is not a number (a line without the
    prefix leaves a newline unmarked: one sentinel too few)."""
    if not block.startswith(prefix) or not block.endswith(b"\n") or lines == 0:
        return None
    mark = b" %d " % sentinel if dtype is np.int64 else b" %r " % sentinel
    body = block[len(prefix):-1].replace(b"\n" + prefix, mark) + mark
    try:
        values = np.fromstring(body, dtype=dtype, sep=" ")
    except ValueError:
        return None
    if len(values) % lines:
        return None
    rows = values.reshape(lines, -1)
    if rows.shape[1] < 2 or not (rows[:, -1] == sentinel).all() or \
            int((values == sentinel).sum()) != lines:
        return None
    return rows[:, :-1]


def blocks_of(starts: np.ndarray, size: int, a: int, b: int):
    """(first byte, end byte, lines, first line) of blocks of about BLOCK_BYTES covering
    lines a..b-1 (line i ends where line i + 1 starts; the last, at `size`)."""
    while a < b:
        c = int(np.searchsorted(starts, starts[a] + BLOCK_BYTES, side="right"))
        c = min(max(c - 1, a + 1), b)
        yield int(starts[a]), int(starts[c]) if c < len(starts) else size, c - a, a
        a = c


# ---------------------------------------------------------------------------- fast ascii

# Numbers parsed by numpy arithmetic on the bytes (about 4x np.fromstring, which holds the GIL
# for each number): each digit run of up to 16 digits is read as two 8-byte words whose digits
# are combined in parallel (SWAR).  A decimal of at most 15 digits and no exponent is the
# integer of its digits over a power of ten: both exact in float64, so their one rounded
# quotient is the correctly rounded value, that of strtod and np.fromstring (the fast path
# of Clinger's algorithm).  Anything else (exponents, '+', longer numbers, other bytes):
# None, and np.fromstring reads the block as before.
FAST = True                               # tests turn it off to compare the two paths
_SEP, _DIGIT, _DOT, _MINUS, _OTHER = 0, 1, 2, 3, 4
_CLASS = np.full(256, _OTHER, dtype=np.uint8)
_CLASS[[32, 9, 13, 10]] = _SEP              # space, tab, CR, LF: fromstring's whitespace here
_CLASS[48:58] = _DIGIT
_CLASS[ord(".")] = _DOT
_CLASS[ord("-")] = _MINUS
_ZEROS = np.uint64(0x3030303030303030)
_KEEP = np.array([0] + [((1 << (8 * L)) - 1) << (8 * (8 - L)) for L in range(1, 9)],
                 dtype=np.uint64)            # the top L bytes of a word (the last L chars)
_ZKEEP = _KEEP & _ZEROS
_POW10 = 10.0 ** np.arange(23)
_IPOW10 = 10 ** np.arange(17, dtype=np.int64)


def _words(a: np.ndarray) -> np.ndarray:
    """Every 8-byte little-endian window of a (8 padding bytes first): w[i] = a[i-8:i]."""
    pad = np.concatenate([np.full(8, 32, np.uint8), a])
    return np.ndarray(shape=(len(pad) - 7,), dtype="<u8", buffer=pad, strides=(1,))


def _digits8(word: np.ndarray, length: np.ndarray) -> np.ndarray:
    """Values of the last `length` (0..8) ASCII digits of each word (SWAR)."""
    w = word & _KEEP[length]
    w -= _ZKEEP[length]                      # digits 0..9; the bytes not kept stay 0
    w = (w * np.uint64(10) + (w >> np.uint64(8))) & np.uint64(0x00FF00FF00FF00FF)
    w = ((w * np.uint64(6553601)) >> np.uint64(16)) & np.uint64(0x0000FFFF0000FFFF)
    return ((w * np.uint64(42949672960001)) >> np.uint64(32)).astype(np.int64)


def _digit_runs(words: np.ndarray, end: np.ndarray, length: np.ndarray) -> np.ndarray:
    """Values of the digit runs ending before byte `end`, `length` (0..16) digits each."""
    lo = np.minimum(length, 8)
    value = _digits8(words[end], lo)
    long = length > 8
    if long.any():
        value[long] += _digits8(words[end[long] - 8], length[long] - 8) * 100_000_000
    return value


def _tokens(a: np.ndarray, cls: np.ndarray):
    """(start, end) of each maximal run of non-separator bytes (a ends with a separator)."""
    solid = cls != _SEP
    edge = np.flatnonzero(solid[1:] != solid[:-1]) + 1
    if solid[0]:
        edge = np.r_[0, edge]
    return edge[0::2], edge[1::2]


def _per_line(starts: np.ndarray, line_starts: np.ndarray) -> np.ndarray:
    """Tokens per line, from the tokens' and the lines' first bytes (the usual case, k on
    every line, is checked by each line's first and last token alone)."""
    lines, t = len(line_starts), len(starts)
    k = t // lines if lines else 0
    if k and k * lines == t:
        head = starts[::k]                        # line i's first token, if k on each
        if (head >= line_starts).all() and (starts[k - 1::k][:-1] < line_starts[1:]).all():
            return np.full(lines, k)
    return np.diff(np.r_[np.searchsorted(starts, line_starts), t])


def fast_floats(block: bytes, line_starts: np.ndarray, prefix: bytes) -> np.ndarray | None:
    """(lines, k) float64 values of lines `prefix` + k decimals, as np.fromstring reads them;
    None: not of that plain shape (then the slow path decides)."""
    a = np.frombuffer(block, dtype=np.uint8)
    if not FAST or len(a) == 0 or a[-1] != 10 or len(line_starts) == 0 or \
            int(line_starts[-1]) + len(prefix) >= len(a):
        return None
    cls = _CLASS[a]
    for j, byte in enumerate(prefix):
        if not (a[line_starts + j] == byte).all():
            return None
        cls[line_starts + j] = _SEP
    if (cls == _OTHER).any():
        return None
    start, end = _tokens(a, cls)
    per = _per_line(start, line_starts)
    k = int(per[0]) if len(per) else 0
    if k < 1 or not (per == k).all():
        return None
    cls = np.r_[cls, np.uint8(_SEP)]              # so that end + 1 is in range
    minus = np.flatnonzero(cls == _MINUS)
    dots = np.flatnonzero(cls == _DOT)
    if (cls[minus - 1] != _SEP).any() or (cls[minus + 1] != _DIGIT).any() or \
            (cls[dots - 1] != _DIGIT).any() or (cls[dots + 1] != _DIGIT).any():
        return None                               # '-' only first, '.' between digits
    if len(dots) == len(start) and (dots > start).all() and (dots < end).all():
        dot = dots                                # the usual case: one dot in each number
    else:
        tok_of_dot = np.searchsorted(start, dots, side="right") - 1
        if len(dots) > 1 and not (np.diff(tok_of_dot) > 0).all():
            return None                           # two dots in one number
        dot = end.copy()
        dot[tok_of_dot] = dots
    negative = cls[start] == _MINUS
    int_start = start + negative
    int_len = dot - int_start
    frac_len = np.maximum(end - dot - 1, 0)
    if int(int_len.max()) > 15 or int((int_len + frac_len).max()) > 15:
        return None
    words = _words(a)
    whole = _digit_runs(words, dot, int_len)
    frac = _digit_runs(words, end, frac_len)
    mantissa = whole * _IPOW10[frac_len] + frac   # < 10**15: exact in float64
    values = mantissa.astype(np.float64) / _POW10[frac_len]
    np.negative(values, out=values, where=negative)
    return values.reshape(-1, k)


def fast_ints(block: bytes, line_starts: np.ndarray):
    """(values, tokens per line) of a block of face lines already checked to be `f` and
    corners of digits (no '-'), as np.fromstring reads them; None: a number too long."""
    a = np.frombuffer(block, dtype=np.uint8)
    digit = (a >= 48) & (a <= 57)
    edge = np.flatnonzero(digit[1:] != digit[:-1]) + 1    # a line starts with 'f', ends '\n'
    start, end = edge[0::2], edge[1::2]
    length = end - start
    if len(length) == 0 or int(length.max()) > 16:
        return None
    values = _digit_runs(_words(a), end, length)
    return values, _per_line(start, line_starts)


def nth_newline(body: bytes, n: int) -> int | None:
    """Offset just past the n-th newline of body (0: 0)."""
    if n == 0:
        return 0
    nl = np.flatnonzero(np.frombuffer(body, dtype=np.uint8) == 10)
    return int(nl[n - 1]) + 1 if len(nl) >= n else None


def lines_with_sentinel(text: bytes, dtype):
    """(lines, k) values of newline-ended lines of k numbers each, or None."""
    sentinel = INT_SENTINEL if dtype is np.int64 else FLOAT_SENTINEL
    lines = text.count(b"\n")
    mark = b" %d\n" % sentinel if dtype is np.int64 else b" %r\n" % sentinel
    try:
        values = np.fromstring(text.replace(b"\n", mark), dtype=dtype, sep=" ")
    except ValueError:
        return None
    if lines == 0 or len(values) % lines or int((values == sentinel).sum()) != lines:
        return None
    rows = values.reshape(lines, -1)
    return rows[:, :-1] if (rows[:, -1] == sentinel).all() else None
