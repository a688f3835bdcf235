#!/usr/bin/env python3
"""Checks that every #include "..." of the project points down the layers:
core <- ooc/io <- ooc/store <- ooc (runtime) <- ooc/import <- ops <- viewer <- python, tools
<- bench, tests. A file may include files of its own folder and of lower layers only.
Usage: tools/check_layers.py [ROOT]; prints each upward include and exits 1 if there is one."""

import os
import re
import sys

LAYERS = [
    ("core", 0), ("ooc/io", 1), ("ooc/store", 2), ("ooc", 3), ("ooc/import", 4),
    ("ops", 5), ("viewer", 6), ("python", 7), ("tools", 7), ("bench", 8), ("tests", 8),
]


def layer_of(path):
    """(folder, rank) of a project-relative path: the longest folder of LAYERS it is in."""
    best = None
    for folder, rank in LAYERS:
        if path == folder or path.startswith(folder + "/"):
            if best is None or len(folder) > len(best[0]):
                best = (folder, rank)
    return best


def main():
    root = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else
                           os.path.join(os.path.dirname(__file__), ".."))
    include = re.compile(r'^\s*#\s*include\s+"([^"]+)"')
    bad = []
    for folder, _ in LAYERS:
        for dirpath, _, names in os.walk(os.path.join(root, folder)):
            for name in names:
                if not name.endswith((".h", ".cpp")):
                    continue
                full = os.path.join(dirpath, name)
                src = os.path.relpath(full, root)
                src_layer = layer_of(src)
                if src_layer[0] != folder:
                    continue  # counted under its own, deeper folder
                with open(full, encoding="utf-8", errors="replace") as f:
                    for lineno, line in enumerate(f, 1):
                        m = include.match(line)
                        if not m:
                            continue
                        target = m.group(1)
                        tgt_layer = layer_of(target)
                        if tgt_layer is None or not os.path.exists(os.path.join(root, target)):
                            continue  # a header next to the file or outside the project
                        if tgt_layer[0] != src_layer[0] and tgt_layer[1] >= src_layer[1]:
                            bad.append(f"{src}:{lineno}: includes {target} "
                                       f"({tgt_layer[0]} is not below {src_layer[0]})")
    for b in bad:
        print(b)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
