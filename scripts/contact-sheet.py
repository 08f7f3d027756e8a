#!/usr/bin/env python3
"""Tiles 8-bit RGB PNGs (as `nekton generate` writes them) into one contact sheet, row by row.

Usage: scripts/contact-sheet.py OUT.png COLUMNS [--half] IMAGE.png...

--half averages each 2 x 2 block (a quarter of the pixels, for documentation).

Standard library and numpy only (no imaging package): PNG decoding handles the five row
filters of 8-bit RGB images, non-interlaced, which is what the renderer writes.
"""
import struct
import sys
import zlib

import numpy as np


def read_png(path):
    data = open(path, "rb").read()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        sys.exit(f"{path}: not a PNG")
    pos, idat, width, height = 8, b"", 0, 0
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        kind = data[pos + 4 : pos + 8]
        body = data[pos + 8 : pos + 8 + length]
        if kind == b"IHDR":
            width, height, depth, colour, _, _, interlace = struct.unpack(">IIBBBBB", body)
            if (depth, colour, interlace) != (8, 2, 0):
                sys.exit(f"{path}: only 8-bit RGB, non-interlaced PNGs are supported")
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    raw = zlib.decompress(idat)
    stride = 3 * width
    out = np.zeros((height, stride), dtype=np.uint8)
    prev = np.zeros(stride, dtype=np.int32)
    for y in range(height):
        f = raw[y * (stride + 1)]
        row = np.frombuffer(raw, dtype=np.uint8, count=stride, offset=y * (stride + 1) + 1).astype(np.int32)
        cur = np.zeros(stride, dtype=np.int32)
        if f == 0:
            cur = row
        elif f == 2:
            cur = (row + prev) & 255
        elif f in (1, 3, 4):
            for x in range(stride):
                a = cur[x - 3] if x >= 3 else 0
                b = prev[x]
                c = prev[x - 3] if x >= 3 else 0
                if f == 1:
                    p = a
                elif f == 3:
                    p = (a + b) // 2
                else:
                    pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                    p = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                cur[x] = (row[x] + p) & 255
        else:
            sys.exit(f"{path}: bad filter {f}")
        out[y] = cur
        prev = cur
    return out.reshape(height, width, 3).astype(np.uint8)


def write_png(path, image):
    h, w, _ = image.shape
    raw = b"".join(b"\x00" + image[y].tobytes() for y in range(h))

    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")
    open(path, "wb").write(png)


def main():
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    out, columns, paths = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
    half = paths[0] == "--half"
    if half:
        paths = paths[1:]
    images = [read_png(p) for p in paths]
    if half:
        images = [
            im[: im.shape[0] // 2 * 2, : im.shape[1] // 2 * 2]
            .reshape(im.shape[0] // 2, 2, im.shape[1] // 2, 2, 3)
            .mean(axis=(1, 3))
            .round()
            .astype(np.uint8)
            for im in images
        ]
    h, w, _ = images[0].shape
    gap = 4
    rows = (len(images) + columns - 1) // columns
    sheet = np.full((rows * h + (rows - 1) * gap, columns * w + (columns - 1) * gap, 3), 255, np.uint8)
    for k, im in enumerate(images):
        r, c = divmod(k, columns)
        sheet[r * (h + gap) : r * (h + gap) + h, c * (w + gap) : c * (w + gap) + w] = im
    write_png(out, sheet)


if __name__ == "__main__":
    main()
