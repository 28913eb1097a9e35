"""cffi (API mode) build of the firmware library as the extension cabletrans_cli.firmware._native.

The declarations come from firmware/include/cabletrans.h itself (and host/: the simulator's
team call and hybrid physics step, which only the bindings have), so the bindings cannot drift from the C
API: constants that are expressions and array lengths are left for the compiler.
The parameter and log-variable table (cabletrans_vars.def) is compiled in as the text
ct_vars_def, so an installed package carries exactly the table its code was built with.
"""

import re
from pathlib import Path

from cffi import FFI

HERE = Path(__file__).resolve().parent
SOURCES = ["src/controller.c", "src/allocation.c", "src/wrench.c", "src/qp.c", "src/vars.c", "host/team.c", "host/mujoco_step.c", "host/fast_forward.c", "host/taut_step.c"]
HEADERS = ["include/cabletrans.h", "include/cabletrans_vars.h", "host/team.h", "host/mujoco_step.h", "host/fast_forward.h", "host/taut_step.h"]
TABLE = HERE / "include" / "cabletrans_vars.def"


def declarations() -> str:
    text = "\n".join((HERE / h).read_text() for h in HEADERS)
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


def c_string(text: str) -> str:
    """A C string literal of the text, one source line per line of it."""
    lines = text.encode("ascii").decode().splitlines(keepends=True)
    escaped = (line.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") for line in lines)
    return "\n".join(f'"{line}"' for line in escaped) or '""'


ffibuilder = FFI()
ffibuilder.cdef(declarations() + "\nextern const char ct_vars_def[];\n")
ffibuilder.set_source(
    "cabletrans_cli.firmware._native",
    "".join(f'#include "{Path(h).name}"\n' for h in HEADERS) + f"const char ct_vars_def[] =\n{c_string(TABLE.read_text())};\n",
    sources=[str((HERE / s).relative_to(HERE.parent)) for s in SOURCES],
    include_dirs=[str((HERE / d).relative_to(HERE.parent)) for d in ("include", "host")],
    extra_compile_args=["-std=c99", "-O2", "-Wdouble-promotion", "-fno-math-errno"],
)

if __name__ == "__main__":
    ffibuilder.compile(verbose=True)
