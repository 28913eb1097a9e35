"""cffi (API mode) build of the firmware library as the extension cabletrans_cli._firmware.

The declarations come from firmware/include/cabletrans.h itself, so the bindings cannot drift
from the C API: constants that are expressions and array lengths are left for the compiler.
"""

import re
from pathlib import Path

from cffi import FFI

HERE = Path(__file__).resolve().parent
SOURCES = ["src/controller.c", "src/allocation.c", "src/qp.c", "src/vars.c"]
HEADERS = ["cabletrans.h", "cabletrans_vars.h"]


def declarations() -> str:
    text = "\n".join((HERE / "include" / h).read_text() for h in HEADERS)
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    literals, lines = {}, []
    for line in text.splitlines():
        define = re.match(r"#define\s+(CT_\w+)\s+(.+)", line)
        if define:
            name, value = define.group(1), define.group(2).strip()
            if value.isdigit():
                literals[name] = value
            lines.append(f"#define {name} {value if value.isdigit() else '...'}")
        elif not line.startswith("#") and line.strip() not in ('extern "C" {', "}"):
            lines.append(line)

    def length(match: re.Match) -> str:
        # literal sizes are spelled out; expression sizes are left for the compiler
        return f"[{literals[match.group(1)]}]" if match.group(1) in literals else "[...]"

    return re.sub(r"\[(CT_\w+)[^\]]*\]", length, "\n".join(lines))


ffibuilder = FFI()
ffibuilder.cdef(declarations())
ffibuilder.set_source(
    "cabletrans_cli._firmware",
    "".join(f'#include "{h}"\n' for h in HEADERS),
    sources=[str((HERE / s).relative_to(HERE.parent)) for s in SOURCES],
    include_dirs=[str((HERE / "include").relative_to(HERE.parent))],
    extra_compile_args=["-std=c99", "-O2", "-Wdouble-promotion", "-fno-math-errno"],
)

if __name__ == "__main__":
    ffibuilder.compile(verbose=True)
