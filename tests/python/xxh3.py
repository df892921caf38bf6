"""XXH3-64 (xxHash 0.8 XXH3_64bits, seed 0, default secret) in Python + NumPy.

Written from the xxHash specification for the independent shard reader (docs/FORMAT.md says
every checksum is XXH3-64). Short inputs use Python integers; inputs over 240 bytes use NumPy
uint64 arithmetic (which wraps modulo 2**64) for the stripe accumulation.
"""

import numpy as np

M64 = (1 << 64) - 1
P32_1, P32_2, P32_3 = 0x9E3779B1, 0x85EBCA77, 0xC2B2AE3D
P64_1, P64_2, P64_3 = 0x9E3779B185EBCA87, 0xC2B2AE3D27D4EB4F, 0x165667B19E3779F9
P64_4, P64_5 = 0x85EBCA77C2B2AE63, 0x27D4EB2F165667C5
PMX1, PMX2 = 0x165667919E3779F9, 0x9FB21C651E98DF25

SECRET = bytes.fromhex(
    "b8fe6c3923a44bbe7c01812cf721ad1cded46de9839097db7240a4a4b7b3671f"
    "cb79e64eccc0e578825ad07dccff7221b8084674f743248ee03590e6813a264c"
    "3c2852bb91c300cb88d0658b1b532ea371644897a20df94e3819ef46a9deacd8"
    "a8fa763fe39c343ff9dcbbc7c70b4f1d8a51e04bcdb45931c89f7ec9d9787364"
    "eac5ac8334d3ebc3c581a0fffa1363eb170ddd51b7f0da49d316552629d4689e"
    "2b16be587d47a1fc8ff8b8d17ad031ce45cb3a8f95160428afd7fbcabb4b407e"
)
assert len(SECRET) == 192


def _r64(b, off):
    return int.from_bytes(b[off:off + 8], "little")


def _r32(b, off):
    return int.from_bytes(b[off:off + 4], "little")


def _rotl(x, r):
    return ((x << r) | (x >> (64 - r))) & M64


def _mul_fold(a, b):
    p = a * b
    return (p ^ (p >> 64)) & M64


def _avalanche(h):
    h ^= h >> 37
    h = (h * PMX1) & M64
    return h ^ (h >> 32)


def _xxh64_avalanche(h):
    h ^= h >> 33
    h = (h * P64_2) & M64
    h ^= h >> 29
    h = (h * P64_3) & M64
    return h ^ (h >> 32)


def _rrmxmx(h, n):
    h ^= _rotl(h, 49) ^ _rotl(h, 24)
    h = (h * PMX2) & M64
    h ^= (h >> 35) + n
    h = (h * PMX2) & M64
    return h ^ (h >> 28)


def _mix16(b, off, soff):
    lo, hi = _r64(b, off), _r64(b, off + 8)
    return _mul_fold(lo ^ _r64(SECRET, soff), hi ^ _r64(SECRET, soff + 8))


def _long(b):
    n = len(b)
    acc = np.array([P32_3, P64_1, P64_2, P64_3, P64_4, P32_2, P64_5, P32_1], dtype=np.uint64)
    sec64 = np.frombuffer(SECRET, dtype="<u8")  # 24 words
    stripes_per_block = (192 - 64) // 8  # 16
    block = 64 * stripes_per_block
    window = np.array([[sec64[s + i] for i in range(8)] for s in range(stripes_per_block)], dtype=np.uint64)
    swap = [1, 0, 3, 2, 5, 4, 7, 6]
    lo32 = np.uint64(0xFFFFFFFF)
    sh32, sh47 = np.uint64(32), np.uint64(47)
    scramble_key = np.frombuffer(SECRET[192 - 64:], dtype="<u8")

    def accumulate(data, nstripes):
        vals = np.frombuffer(data[:64 * nstripes], dtype="<u8").reshape(nstripes, 8).astype(np.uint64)
        keys = vals ^ window[:nstripes]
        prod = (keys & lo32) * (keys >> sh32)
        return prod.sum(axis=0, dtype=np.uint64) + vals[:, swap].sum(axis=0, dtype=np.uint64)

    nblocks = (n - 1) // block
    with np.errstate(over="ignore"):
        for k in range(nblocks):
            acc += accumulate(b[k * block:(k + 1) * block], stripes_per_block)
            acc ^= acc >> sh47
            acc ^= scramble_key
            acc *= np.uint64(P32_1)
        rest = b[nblocks * block:]
        nst = ((n - 1) - block * nblocks) // 64
        if nst:
            acc += accumulate(rest, nst)
    acc = [int(x) for x in acc]
    last = b[n - 64:]
    soff = 192 - 64 - 7
    for i in range(8):
        v = _r64(last, 8 * i)
        key = v ^ _r64(SECRET, soff + 8 * i)
        acc[i ^ 1] = (acc[i ^ 1] + v) & M64
        acc[i] = (acc[i] + (key & 0xFFFFFFFF) * (key >> 32)) & M64
    result = (n * P64_1) & M64
    for i in range(4):
        result += _mul_fold(acc[2 * i] ^ _r64(SECRET, 11 + 16 * i), acc[2 * i + 1] ^ _r64(SECRET, 11 + 16 * i + 8))
    return _avalanche(result & M64)


def xxh3_64(data) -> int:
    """XXH3-64 of `data` (bytes-like) as an int."""
    b = bytes(data)
    n = len(b)
    if n == 0:
        return _xxh64_avalanche(_r64(SECRET, 56) ^ _r64(SECRET, 64))
    if n <= 3:
        c = (b[0] << 16) | (b[n >> 1] << 24) | b[n - 1] | (n << 8)
        return _xxh64_avalanche(c ^ (_r32(SECRET, 0) ^ _r32(SECRET, 4)))
    if n <= 8:
        x = (_r32(b, n - 4) + (_r32(b, 0) << 32)) ^ (_r64(SECRET, 8) ^ _r64(SECRET, 16))
        return _rrmxmx(x & M64, n)
    if n <= 16:
        lo = _r64(b, 0) ^ (_r64(SECRET, 24) ^ _r64(SECRET, 32))
        hi = _r64(b, n - 8) ^ (_r64(SECRET, 40) ^ _r64(SECRET, 48))
        swapped = int.from_bytes(lo.to_bytes(8, "little"), "big")
        return _avalanche((n + swapped + hi + _mul_fold(lo, hi)) & M64)
    if n <= 128:
        acc = n * P64_1
        if n > 32:
            if n > 64:
                if n > 96:
                    acc += _mix16(b, 48, 96) + _mix16(b, n - 64, 112)
                acc += _mix16(b, 32, 64) + _mix16(b, n - 48, 80)
            acc += _mix16(b, 16, 32) + _mix16(b, n - 32, 48)
        acc += _mix16(b, 0, 0) + _mix16(b, n - 16, 16)
        return _avalanche(acc & M64)
    if n <= 240:
        acc = n * P64_1
        for i in range(8):
            acc += _mix16(b, 16 * i, 16 * i)
        acc = _avalanche(acc & M64)
        for i in range(8, n // 16):
            acc += _mix16(b, 16 * i, 16 * (i - 8) + 3)
        acc += _mix16(b, n - 16, 136 - 17)
        return _avalanche(acc & M64)
    return _long(b)
