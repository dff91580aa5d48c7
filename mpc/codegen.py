"""Compile a CasADi Function to a shared library with gcc, cached on disk by content hash.

CasADi evaluates SX Functions in a virtual machine at roughly 5-10 ns per instruction; the same
code compiled by gcc runs about ten times faster. Compiling a whole NLP's QP data (hundreds of
thousands of instructions) takes minutes, so the NMPC compiles only the small per-stage
linearisation (one interval's RK4 map and its Jacobian) and maps it over the horizon.

The generated C source is hashed together with the compiler flags: the library is built once per
machine and function (``$CRANE_PIN_CACHE`` or ``~/.cache/crane-pin/casadi``), then loaded with
``casadi.external``. Without a working compiler the original Function is returned unchanged.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca

#: Compiler flags of the cached libraries.
CFLAGS = ("-O2", "-fPIC", "-shared")


def cache_dir() -> Path:
    """Directory of the compiled libraries (``$CRANE_PIN_CACHE`` overrides the default)."""
    env = os.environ.get("CRANE_PIN_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "crane-pin" / "casadi"


def compiled(fn: ca.Function, compiler: str = "gcc") -> ca.Function:
    """``fn`` as a gcc-compiled external Function (same inputs and outputs), or ``fn`` itself
    when no compiler is available or the build fails (with a warning)."""
    if shutil.which(compiler) is None:
        return fn
    name = fn.name()
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / f"{name}.c"
        gen = ca.CodeGenerator(src.name, {"with_header": False})
        gen.add(fn)
        gen.generate(tmp + os.sep)
        code = src.read_bytes()
        key = hashlib.sha256(code + " ".join((compiler, *CFLAGS)).encode()).hexdigest()[:20]
        lib = cache_dir() / f"{name}_{key}.so"
        if not lib.exists():
            lib.parent.mkdir(parents=True, exist_ok=True)
            part = lib.with_suffix(f".{os.getpid()}.part")
            run = subprocess.run([compiler, *CFLAGS, str(src), "-o", str(part), "-lm"],
                                 capture_output=True, text=True)
            if run.returncode != 0:
                warnings.warn(f"compiling '{name}' with {compiler} failed, evaluating it "
                              f"uncompiled: {run.stderr.strip()[:200]}", stacklevel=2)
                part.unlink(missing_ok=True)
                return fn
            os.replace(part, lib)  # atomic: a concurrent build of the same code is harmless
    return ca.external(name, str(lib))
