"""Rewrite build-machine include paths baked into the ROS 2 wheels' CMake exports.

The ros-jazzy-* wheels were built under /opt/python/cp312-cp312; their exported CMake
targets name that interpreter's include directory and numpy's, so configuring any
package that generates Python interface bindings fails on another machine. This
rewrites those paths to the local Python's and numpy's include directories.

Idempotent: a file already rewritten no longer contains the build-machine path.
Usage: python fix_ros_wheel_cmake.py PREFIX   (PREFIX = the venv holding the wheels)
"""

from __future__ import annotations

import sys
import sysconfig
from pathlib import Path

import numpy

BUILD_PREFIX = "/opt/python/cp312-cp312"
BUILD_PYTHON_INCLUDE = f"{BUILD_PREFIX}/include/python3.12"
BUILD_NUMPY_INCLUDE = f"{BUILD_PREFIX}/lib/python3.12/site-packages/numpy/_core/include"


def rewrite(prefix: Path) -> int:
    """Rewrite every CMake file under ``prefix/share``; return how many changed."""
    replacements = (
        (BUILD_NUMPY_INCLUDE, numpy.get_include()),
        (BUILD_PYTHON_INCLUDE, sysconfig.get_paths()["include"]),
    )
    changed = 0
    for path in (prefix / "share").glob("*/cmake/*.cmake"):
        text = path.read_text()
        if BUILD_PREFIX not in text:
            continue
        new = text
        for old, local in replacements:
            new = new.replace(old, local)
        if new != text:
            path.write_text(new)
            changed += 1
    return changed


def main() -> int:
    """Command-line entry point."""
    if len(sys.argv) != 2:
        print("usage: fix_ros_wheel_cmake.py PREFIX", file=sys.stderr)
        return 2
    prefix = Path(sys.argv[1])
    if not (prefix / "share").is_dir():
        print(f"fix_ros_wheel_cmake: {prefix}/share does not exist", file=sys.stderr)
        return 2
    include = Path(sysconfig.get_paths()["include"])
    if not (include / "Python.h").is_file():
        print(
            f"fix_ros_wheel_cmake: Python headers missing at {include}; "
            "install the python3.12-dev package",
            file=sys.stderr,
        )
        return 2
    changed = rewrite(prefix)
    print(f"fix_ros_wheel_cmake: rewrote include paths in {changed} CMake file(s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
