"""Point the ROS 2 wheels' exported CMake files at this interpreter's include dirs.

The Jazzy wheels were built in a manylinux image; their exported CMake targets
name that image's Python and numpy include directories, which do not exist
here, and CMake refuses to generate. This rewrites those two paths in the
venv's own ``share/**/*.cmake`` files (never anything outside the venv).
Idempotent: a second run changes nothing.
"""

import pathlib
import sys
import sysconfig

import numpy

BUILD_MACHINE_PYTHON_INCLUDE = "/opt/python/cp311-cp311/include/python3.11"
BUILD_MACHINE_NUMPY_INCLUDE = (
    "/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"
)


def main() -> int:
    prefix = pathlib.Path(sys.prefix)
    replacements = {
        BUILD_MACHINE_NUMPY_INCLUDE: numpy.get_include(),
        BUILD_MACHINE_PYTHON_INCLUDE: sysconfig.get_paths()["include"],
    }
    changed = 0
    for path in prefix.glob("**/share/**/*.cmake"):
        text = path.read_text(errors="surrogateescape")
        new = text
        for old, replacement in replacements.items():
            new = new.replace(old, replacement)
        if new != text:
            path.write_text(new, errors="surrogateescape")
            changed += 1
    print(f"patch_venv_cmake: {changed} CMake file(s) updated under {prefix}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
