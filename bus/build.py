"""Build the compiled kernel: the modules each package names in ``COMPILED``, compiled by mypyc.

The exact clock and the agent's and recorder's message paths are plain Python, and stay the one
implementation: mypyc compiles those same files into C extensions, kept apart in ``native/`` (never beside the
sources, so an edited ``.py`` is never shadowed by an old build). ``bus/native.py`` puts them
ahead of the sources at import time only if they were built from the sources as they are now
(a checksum of each), and never with ``ETSWARM_PURE=1``. No C compiler is a warning and the pure
modules stay in use (same results, slower; ``etswarm --version`` says which); a build that fails
exits 1, so ``make`` stops on it rather than running slower unnoticed.

Floating point stays bit for bit: the C code does each operation of the source in its order,
in IEEE double, and ``-ffp-contract=off`` forbids fused multiply-adds (which some targets would
otherwise use, rounding once where Python rounds twice).

Usage: ``python -m etswarm.bus.build [--force | --clean]`` (``make native``, which ``make`` runs before
the demo, the tests and the benchmarks; in an installed etswarm it builds into the package itself).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import sysconfig
import tempfile
from pathlib import Path

from etswarm.bus.native import (
    C_EXTENSIONS,
    CHECKOUT,
    NATIVE_DIR,
    ROOT,
    STAMP_FILE,
    source_of,
    source_stamp,
    status,
)


def compiled_modules() -> list[str]:
    """Every module a package of etswarm names in its ``COMPILED``, as ``etswarm.<part>.<module>``."""
    import importlib
    import pkgutil

    import etswarm

    out = []
    for info in pkgutil.walk_packages(etswarm.__path__, "etswarm."):
        if info.ispkg:
            names = getattr(importlib.import_module(info.name), "COMPILED", ())
            out += [f"{info.name}.{name}" for name in names]
    return out


def build(force: bool = False) -> int:
    """Compile :data:`COMPILED` into ``native/``; 0, or 1 with the reason (the pure modules stay).

    Nothing to do when the build is current; no C compiler is a warning, not a failure.
    """
    modules = compiled_modules()
    stamped = STAMP_FILE.read_text().split() if STAMP_FILE.is_file() else []
    same = sorted(e.rsplit(":", 2)[0] for e in stamped) == sorted([*modules, *C_EXTENSIONS])
    if not force and same and status() == "compiled":
        return 0
    compiler = (sysconfig.get_config_var("CC") or "cc").split()[0]
    if shutil.which(compiler) is None:
        print(f"native: no C compiler ({compiler}): the pure Python modules are used", file=sys.stderr)
        return 0
    try:
        from mypyc.build import mypycify
        from setuptools import Extension, setup
    except ImportError as exc:
        print(f"native: not built ({exc}); the pure Python modules are used", file=sys.stderr)
        return 1
    shutil.rmtree(NATIVE_DIR, ignore_errors=True)
    paths = [str(source_of(m)) for m in modules]
    os.environ["CFLAGS"] = (os.environ.get("CFLAGS", "") + " -ffp-contract=off").strip()
    with tempfile.TemporaryDirectory(prefix="etswarm-native-") as tmp:
        cwd = Path.cwd()
        os.chdir(tmp)  # away from pyproject.toml, which setup() would read as this build's project
        try:
            # the project's mypy settings in a checkout; an installed copy has none beside it
            config = ROOT / "pyproject.toml"
            options = [f"--config-file={config}"] if CHECKOUT else ["--ignore-missing-imports"]
            extensions = mypycify([*options, *paths], group_name="etswarm.bus.kernel", target_dir=tmp)
            extensions += [Extension(m, [str(ROOT / c)]) for m, c in C_EXTENSIONS.items()]
            setup(
                name="etswarm-native",
                ext_modules=extensions,
                script_args=["-q", "build_ext", "--build-lib", str(NATIVE_DIR), "--build-temp", tmp],
            )
        except (SystemExit, Exception) as exc:  # a compiler error ends setup() with SystemExit
            shutil.rmtree(NATIVE_DIR, ignore_errors=True)
            print(f"native: not built ({exc}); the pure Python modules are used", file=sys.stderr)
            return 1
        finally:
            os.chdir(cwd)
    STAMP_FILE.write_text(source_stamp([*modules, *C_EXTENSIONS]) + "\n")
    print(f"native: compiled {', '.join([*modules, *C_EXTENSIONS])} into {NATIVE_DIR}/")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clean", action="store_true", help="remove the compiled kernel")
    parser.add_argument("--force", action="store_true", help="build even if the build is current")
    args = parser.parse_args()
    if args.clean:
        shutil.rmtree(NATIVE_DIR, ignore_errors=True)
        return 0
    return build(args.force)


if __name__ == "__main__":
    sys.exit(main())
