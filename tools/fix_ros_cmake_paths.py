#!/usr/bin/env python3
"""Point the ROS wheels' CMake export files at this venv's Python and numpy headers.

The ros-jazzy-* wheels were built under /opt/python/cp311-cp311; their exported CMake
targets name that prefix's include folders, and CMake's generate step fails when they do
not exist. This rewrites them, in place and idempotently, to the running interpreter's
include folder and the venv's numpy include folder. Run with the venv's python.
"""
import re
import sys
import sysconfig
from pathlib import Path

import numpy

BUILD_PREFIX = "/opt/python/cp311-cp311"


def main() -> int:
    share = Path(sys.prefix) / "share"
    py_inc = sysconfig.get_paths()["include"]
    np_inc = numpy.get_include()
    pattern = re.compile(re.escape(BUILD_PREFIX)
                         + r"(/lib/python3\.11/site-packages/numpy/_core/include"
                         r"|/include/python3\.11)")

    def repl(m: re.Match) -> str:
        return np_inc if "numpy" in m.group(1) else py_inc

    changed = 0
    for f in share.glob("*/cmake/*.cmake"):
        text = f.read_text()
        if BUILD_PREFIX in text:
            f.write_text(pattern.sub(repl, text))
            changed += 1
    left = [str(f) for f in share.glob("*/cmake/*.cmake") if BUILD_PREFIX in f.read_text()]
    if left:
        print(f"fix_ros_cmake_paths: unrecognized {BUILD_PREFIX} paths remain in: {left}",
              file=sys.stderr)
        return 1
    print(f"fix_ros_cmake_paths: {changed} file(s) rewritten (python {py_inc}, numpy {np_inc})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
