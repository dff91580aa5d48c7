"""Compile a CasADi Function to a shared library with gcc, cached on disk by a content hash.

The key is the SHA-256 of the generated C source plus the compiler command, so a changed model,
air density or CasADi version gives a new library and an unchanged one is loaded without
recompiling (``casadi.external``). The cache directory is ``$CRANE_PIN_CACHE`` if set, else
``~/.cache/crane_pin/casadi``.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
import weakref
from pathlib import Path

import casadi as ca

from crane_pin.exceptions import SymbolicError

#: Compiler flags: -O1 compiles large generated functions much faster than -O2 (a 90k-instruction
#: Jacobian takes ~25 s at -O1 and several minutes at -O2) for a small loss of speed.
DEFAULT_FLAGS = ("-O1", "-fPIC", "-shared")

#: The library behind each external function built here (see :func:`library_of`).
_LIBRARY_OF: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def external(name: str, library: Path) -> ca.Function:
    """``casadi.external(name, library)``, remembered for :func:`library_of`."""
    f = ca.external(name, str(library))
    _LIBRARY_OF[f] = Path(library)
    return f


def library_of(f: ca.Function) -> Path | None:
    """The shared library of ``f`` when it is an external function built by this module (or
    :func:`crane_pin.symbolic.lanes.compile_lane_map`): its C entry ``f.name()`` there takes
    CasADi's calling convention ``(arg, res, iw, w, mem)`` with ``sz_arg``/``sz_res`` pointers
    and ``sz_iw``/``sz_w`` work entries, so C code may call it directly; ``None`` for any other
    function."""
    return _LIBRARY_OF.get(f)


def default_cache_dir() -> Path:
    """``$CRANE_PIN_CACHE`` or ``~/.cache/crane_pin/casadi``."""
    env = os.environ.get("CRANE_PIN_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "crane_pin" / "casadi"


def compile_function(f: ca.Function, cache_dir: str | Path | None = None,
                     compiler: str | None = None,
                     flags: tuple[str, ...] = DEFAULT_FLAGS) -> ca.Function:
    """The compiled equal of ``f``, built once and then loaded from ``cache_dir``.

    Parameters
    ----------
    f : casadi.Function
        Any code-generatable Function (e.g. :func:`~crane_pin.symbolic.casadi_crane_dynamics`).
    cache_dir : str or Path, optional
        Where libraries are kept; default :func:`default_cache_dir`.
    compiler : str, optional
        C compiler; default ``$CC``, else ``gcc``, else ``cc``.
    flags : tuple of str
        Compiler flags (must produce a shared library).

    Raises
    ------
    SymbolicError
        If no compiler is found or compilation fails (the message holds the compiler's stderr).
    """
    return compile_functions([f], cache_dir, compiler, flags)[0]


def compile_functions(fs: list[ca.Function], cache_dir: str | Path | None = None,
                      compiler: str | None = None,
                      flags: tuple[str, ...] = DEFAULT_FLAGS) -> list[ca.Function]:
    """:func:`compile_function` for several Functions in one library (one compiler run; a
    Function the others call is generated once). The library is named after the first."""
    library = compile_library(fs, cache_dir, compiler, flags)
    return [external(g.name(), library) for g in fs]


def compile_library(fs: list[ca.Function], cache_dir: str | Path | None = None,
                    compiler: str | None = None, flags: tuple[str, ...] = DEFAULT_FLAGS,
                    extra_source: str = "") -> Path:
    """The shared library [path] of :func:`compile_functions`, with ``extra_source`` (hand-written
    C that calls the generated functions by name, e.g. an integration loop loaded with
    ``ctypes``) appended to the generated file and so part of the cache key."""
    f = fs[0]
    cc = compiler or os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if not cc or not shutil.which(cc):
        raise SymbolicError(f"no C compiler found (tried {compiler or os.environ.get('CC')!r}, "
                            "gcc, cc) to compile CasADi function "
                            f"'{f.name()}'; set CC or install gcc")
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    cache.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        # generate() writes into the working directory; give it an absolute path inside tmp
        c_file = Path(tmp) / f"{f.name()}.c"
        generator = ca.CodeGenerator(c_file.name, {"with_header": False})
        for g in fs:
            generator.add(g)
        generator.generate(f"{tmp}/")
        if extra_source:
            c_file.write_text(c_file.read_text() + "\n" + extra_source)
        return _build(c_file, f.name(), f"CasADi function '{f.name()}'", cc, flags, cache)


def compile_source(name: str, source: str, cache_dir: str | Path | None = None,
                   compiler: str | None = None,
                   flags: tuple[str, ...] = DEFAULT_FLAGS,
                   libraries: tuple[str, ...] = ()) -> Path:
    """The shared library [path] of hand-written C ``source`` (no CasADi; e.g. the wind lattice
    lookup of :mod:`crane_pin.wind.kernel`), cached like :func:`compile_library` by the hash of
    the source and the compiler command; ``libraries`` (e.g. ``("mvec",)``) are linked after
    the source, beside ``-lm``."""
    cc = compiler or os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if not cc or not shutil.which(cc):
        raise SymbolicError(f"no C compiler found (tried {compiler or os.environ.get('CC')!r}, "
                            f"gcc, cc) to compile '{name}'; set CC or install gcc")
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    cache.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        c_file = Path(tmp) / f"{name}.c"
        c_file.write_text(source)
        return _build(c_file, name, f"'{name}'", cc, flags, cache, libraries)


def _build(c_file: Path, name: str, what: str, cc: str, flags: tuple[str, ...],
           cache: Path, libraries: tuple[str, ...] = ()) -> Path:
    """Compile ``c_file`` into ``cache`` unless a library of the same source and command is
    there already; its path."""
    source = c_file.read_bytes()
    links = tuple(f"-l{lib}" for lib in libraries)
    key = hashlib.sha256(source + " ".join((cc, *flags, *links)).encode()).hexdigest()[:20]
    library = cache / f"{name}_{key}.so"
    if not library.exists():
        built = c_file.parent / library.name
        result = subprocess.run([cc, *flags, str(c_file), "-o", str(built), *links, "-lm"],
                                capture_output=True, text=True)
        if result.returncode != 0:
            raise SymbolicError(f"compiling {what} with {cc} failed:\n{result.stderr.strip()}")
        # move into place atomically so concurrent workers never load a half-written file
        partial = cache / f".{library.name}.{os.getpid()}"
        shutil.copyfile(built, partial)
        os.replace(partial, library)
    return library


def _index_path(key: str, cache_dir: str | Path | None) -> Path:
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    return cache / f"index_{hashlib.sha256(key.encode()).hexdigest()[:24]}.txt"


def known_library(key: str, cache_dir: str | Path | None = None) -> Path | None:
    """The library [path] recorded under ``key`` by :func:`remember_library`, if it is still
    in the cache; else ``None``.

    Why: :func:`compile_library` keys a library on its generated source, so a cache hit still
    costs building the CasADi graph and generating the C (0.12 s of a shipyard gantry's
    ``crane-pin simulate`` start-up). A caller that can name everything the source depends on
    (the model's numbers, the code that builds the graph) finds the
    library by that key instead, without building the graph.
    """
    index = _index_path(key, cache_dir)
    try:
        recorded, name = index.read_text().split("\n")[:2]
    except (OSError, ValueError):
        return None
    library = index.parent / name
    return library if recorded == key and library.exists() else None


def remember_library(key: str, library: Path, cache_dir: str | Path | None = None) -> None:
    """Record ``library`` (a file in the cache) under ``key`` for :func:`known_library`,
    atomically (a concurrent reader sees the old record or the new one). Best effort: the
    record only saves the next start-up the graph, so a cache that can be read but not written
    (a shared, prepared one) keeps its libraries usable; the partial file is per thread, as two
    threads of a process may record at once."""
    index = _index_path(key, cache_dir)
    partial = index.with_name(f".{index.name}.{os.getpid()}.{threading.get_ident()}")
    try:
        partial.write_text(f"{key}\n{Path(library).name}\n")
        os.replace(partial, index)
    except OSError:
        with contextlib.suppress(OSError):
            partial.unlink()
