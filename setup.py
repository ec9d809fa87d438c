"""Builds the master's compiled stepping loop (``orchestrator/master/_stepper.pyx``) when it can.

Everything else is in ``pyproject.toml``. The extension is optional: without a C compiler (or
Cython) the install goes on with a warning and the master runs its Python loop, which gives the
same results (``orchestrator/master/stepping.py``). ``pip install -e .`` puts the built module next to
its source.
"""
import os
import sys

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext


SOURCE = "orchestrator/master/_stepper.pyx"
GENERATED = "orchestrator/master/_stepper.c"  # what Cython makes of it; sdists carry both


class OptionalBuildExt(build_ext):
    """``build_ext`` that warns instead of failing: the compiled loop is a speed-up only."""

    def run(self):
        try:
            super().run()
        except Exception as error:  # noqa: BLE001 - e.g. no compiler: distutils' PlatformError
            self._skip(error)

    def build_extension(self, ext):
        try:
            super().build_extension(ext)
        except Exception as error:  # noqa: BLE001 - CompileError, LinkError, ...
            self._skip(error)

    warned = False

    @classmethod
    def _skip(cls, error):
        if cls.warned:  # once: a failed build also fails the copy of editable installs
            return
        cls.warned = True
        first = str(error).splitlines()[0] if str(error) else type(error).__name__
        print(f"agc-cosim: the compiled stepping loop was not built ({first}); the master uses "
              "its Python loop, with the same results", file=sys.stderr)


def extensions():
    # No fused multiply-add, no fast-math: the loop does no arithmetic on values, but keep the
    # flags of the model core (orchestrator/build/compile_core.py) all the same. optional: a compiler
    # error skips the extension (setuptools warns) instead of failing the install.
    flags = ["-O2", "-ffp-contract=off", "-fno-fast-math"]
    try:
        from Cython.Build import cythonize
    except ImportError as error:  # e.g. --no-build-isolation without Cython: the shipped .c
        if os.path.isfile(GENERATED):
            return [Extension("orchestrator.master._stepper", [GENERATED], extra_compile_args=flags,
                              optional=True)]
        OptionalBuildExt._skip(error)
        return []
    stepper = Extension("orchestrator.master._stepper", [SOURCE], extra_compile_args=flags,
                        optional=True)
    try:
        return cythonize([stepper], language_level=3, quiet=True)
    except Exception as error:  # noqa: BLE001 - a Cython error: install without it
        OptionalBuildExt._skip(error)
        return []


setup(ext_modules=extensions(), cmdclass={"build_ext": OptionalBuildExt})
