#!/usr/bin/env python3
"""Fails when a committed SVG figure writes a number the way people do not.

Usage: check_figures.py DIR [DIR ...]   (e.g. book/src/figures book/src/labs)

Reads every *.svg in the folders and flags, one line each as `file: label`:
  - a tick label that is an integer written with a point zero (`50000.0`, `-1400.0`, `0.0`);
  - a minus zero (`-0`, `−0`, `-0.0`);
  - a legend entry counting a single run, `(n=1)`.
Exits 1 when anything is flagged.
"""
import html
import pathlib
import re
import sys

TEXT = re.compile(r"<text[^>]*>([^<]*)</text>")
POINT_ZERO = re.compile(r"[-−]?\d+\.0+")
MINUS_ZERO = re.compile(r"[-−]0(\.0*)?")


def offences(svg: str):
    for raw in TEXT.findall(svg):
        label = html.unescape(raw).strip()
        if POINT_ZERO.fullmatch(label):
            yield f"tick label {label!r} is an integer written with a point zero"
        elif MINUS_ZERO.fullmatch(label):
            yield f"tick label {label!r} is a minus zero"
        if "(n=1)" in label:
            yield f"legend {label!r} counts a single run"


def main(dirs):
    if not dirs:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    flagged = checked = 0
    for d in dirs:
        for path in sorted(pathlib.Path(d).glob("*.svg")):
            checked += 1
            for what in offences(path.read_text(encoding="utf-8")):
                print(f"{path}: {what}")
                flagged += 1
    if flagged:
        print(f"[figures] {flagged} label(s) to fix in {checked} SVG files: remake the figures "
              "(rlbook figures NAME) or the labs (.ci/notebooks --render book/src/labs)",
              file=sys.stderr)
        return 1
    print(f"[figures] {checked} SVG files: every tick label and legend reads as people write it")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
