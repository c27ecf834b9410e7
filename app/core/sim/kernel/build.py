"""Building the compiled kernel: ``closed_loop.cpp`` → a shared library in a per-user cache.

Why a cache and not the install: the C++ file includes Pinocchio's algorithms (header-only, from the
``pin`` wheel's ``cmeel.prefix/include``, with Boost's and Eigen's from ``cmeel-boost`` and
``cmeel-eigen``), which costs about a minute of one core to compile. Built at ``pip install`` it
would need a build environment with its own copy of those wheels, slow every install (the tests
make fresh virtual environments) and fail the install where there is no compiler. Built on first
use instead, by the compiler of the machine against the headers of the environment it runs in,
into ``~/.cache/tsmc-lab`` (``$XDG_CACHE_HOME``, or ``TSMC_LAB_KERNEL_CACHE``): the install never
fails and takes no longer, one build serves every environment with the same headers, and the
Python kernel (``python.py``) serves until the library is there (or forever, with no compiler).

The library has a plain C interface (``compiled.py`` calls it through ctypes), so it does not
depend on the Python version. Its file name holds a hash of everything it is built from (the
source, the flags, the compiler's version, the header versions): a change of any of them makes a
new build, never a stale load. Builds of several processes at once are serialised by a lock file;
the library is written under a temporary name and renamed into place, so a reader never sees half
a file.

``python -m app.core.sim.kernel.build`` builds it now and prints where (the Dockerfile does this).
"""
from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time

try:
    import fcntl
except ImportError:  # not POSIX: concurrent builds are not serialised
    fcntl = None  # type: ignore[assignment]

SOURCE = pathlib.Path(__file__).with_name("closed_loop.cpp")
# -ffp-contract=off: no fused multiply-add, so the C++ arithmetic rounds as CPython's does (the two
# kernels give the same floats); no -march=native: a cache (or an image) may move to another CPU.
FLAGS = ("-O3", "-std=c++17", "-shared", "-fPIC", "-DNDEBUG", "-ffp-contract=off", "-fvisibility=hidden",
         # the values Pinocchio's own CMake configuration exports for its header-only use
         "-DBOOST_MPL_LIMIT_LIST_SIZE=30", "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30", "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
         "-DBOOST_FUSION_INVOKE_MAX_ARITY=12")
PACKAGES = ("pin", "cmeel-boost", "cmeel-eigen")  # their versions are part of the cache key
COMPILE_TIMEOUT = 900.0  # s: a busy 2-core machine takes 1-3 min


class Unavailable(RuntimeError):
    """The compiled kernel cannot be built here (no compiler, no headers, a failed compile)."""


def cache_dir() -> pathlib.Path:
    """Where built libraries are kept: ``TSMC_LAB_KERNEL_CACHE``, else ``$XDG_CACHE_HOME/tsmc-lab``,
    else ``~/.cache/tsmc-lab``."""
    if os.environ.get("TSMC_LAB_KERNEL_CACHE"):
        return pathlib.Path(os.environ["TSMC_LAB_KERNEL_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return pathlib.Path(base) / "tsmc-lab"


def compiler() -> str | None:
    """The C++ compiler: ``$CXX``, else g++, c++ or clang++ on the PATH (None if none)."""
    if os.environ.get("CXX"):
        return shutil.which(os.environ["CXX"])
    for name in ("g++", "c++", "clang++"):
        found = shutil.which(name)
        if found:
            return found
    return None


def include_dirs() -> list[pathlib.Path]:
    """Pinocchio's, Boost's and Eigen's headers, from the wheels' ``cmeel.prefix`` (``Unavailable``
    if one is missing: ``pip install cmeel-eigen`` brings Eigen's)."""
    import pinocchio

    for folder in pathlib.Path(pinocchio.__file__).resolve().parents:
        include = folder / "include"
        if (include / "pinocchio" / "config.hpp").exists():
            break
    else:
        raise Unavailable("the pin wheel's C++ headers (cmeel.prefix/include/pinocchio) were not found")
    needed = {"Boost": include / "boost" / "version.hpp", "Eigen": include / "eigen3" / "Eigen" / "Core"}
    missing = [name for name, path in needed.items() if not path.exists()]
    if missing:
        raise Unavailable(f"{' and '.join(missing)} headers are missing under {include} (pip install cmeel-eigen cmeel-boost)")
    return [include, include / "eigen3"]


def _versions() -> str:
    out = []
    for name in PACKAGES:
        try:
            out.append(f"{name}={importlib.metadata.version(name)}")
        except importlib.metadata.PackageNotFoundError:
            out.append(f"{name}=?")
    return " ".join(out)


def _compiler_version(cxx: str) -> str:
    try:
        return subprocess.run([cxx, "--version"], capture_output=True, text=True, timeout=30).stdout.splitlines()[0]
    except (OSError, subprocess.SubprocessError, IndexError):
        return "?"


def key(cxx: str) -> str:
    """The hash that names a build: source, flags, compiler version, header packages."""
    text = "\n".join([SOURCE.read_text(), " ".join(FLAGS), _compiler_version(cxx), _versions(), sys.platform])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def library_path() -> pathlib.Path:
    """Where the library for this machine and environment is (or will be) kept (``Unavailable``
    without a compiler). Worked out once per process and cache folder (it asks the compiler its
    version)."""
    cxx = compiler()
    if cxx is None:
        raise Unavailable(no_compiler())
    return _library_path(cxx, cache_dir())


def no_compiler() -> str:
    """Why there is no compiler: ``$CXX`` names none (a path that is not a program, a name not on
    the PATH), or none of g++, c++, clang++ is on the PATH."""
    given = os.environ.get("CXX")
    if given:
        return (f"CXX={given!r} is not a C++ compiler this machine has (no such program, or not on the PATH); "
                "fix CXX, or unset it to use g++, c++ or clang++")
    return "no C++ compiler (g++, c++ or clang++) on the PATH; set CXX or install g++"


@functools.lru_cache(maxsize=8)
def _library_path(cxx: str, folder: pathlib.Path) -> pathlib.Path:
    return folder / f"closed_loop-{key(cxx)}.so"


def build(quiet: bool = True) -> pathlib.Path:
    """The library, compiled now if it is not in the cache yet (minutes); ``Unavailable`` says why not."""
    target = library_path()
    if target.exists():
        return target
    cxx = compiler()
    includes = include_dirs()
    target.parent.mkdir(parents=True, exist_ok=True)
    with open(target.parent / "build.lock", "w") as lock:
        if fcntl is not None:
            fcntl.flock(lock, fcntl.LOCK_EX)  # another process may be building the same library
        if target.exists():
            return target
        fd, tmp = tempfile.mkstemp(prefix=target.stem + ".", suffix=".tmp.so", dir=target.parent)
        os.close(fd)
        command = [cxx, *FLAGS, *(f"-I{d}" for d in includes), str(SOURCE), "-o", tmp]
        start = time.monotonic()
        try:
            done = subprocess.run(command, capture_output=True, text=True, timeout=COMPILE_TIMEOUT)
        except (OSError, subprocess.SubprocessError) as exc:
            os.unlink(tmp)
            raise Unavailable(f"the compiler could not run: {exc}") from None
        if done.returncode != 0:
            os.unlink(tmp)
            tail = "\n".join(done.stderr.strip().splitlines()[-12:])
            raise Unavailable(f"compiling {SOURCE.name} failed (exit {done.returncode}):\n{tail}")
        os.replace(tmp, target)
        if not quiet:
            print(f"built {target} in {time.monotonic() - start:.0f} s", file=sys.stderr)
    return target


def main() -> int:
    try:
        path = build(quiet=False)
    except Unavailable as exc:
        print(f"the compiled kernel cannot be built: {exc}", file=sys.stderr)
        return 1
    print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
