"""Build step of the package: the master's C step loop (cosim/step_loop_build.py).

Everything else is declared in pyproject.toml. The loop is an ordinary
setuptools extension whose build is Zig's C compiler (the ``ziglang`` build
requirement) instead of the system's, so that ``pip install`` needs no C
compiler on the machine; ``pip install -e`` builds it in place.
"""

import atexit
import importlib.util
import shutil
import tempfile
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

HERE = Path(__file__).resolve().parent
_spec = importlib.util.spec_from_file_location("_step_loop_build", HERE / "cosim" / "step_loop_build.py")
step_loop_build = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(step_loop_build)


class ZigBuildExt(build_ext):
    """Build ``cosim._step_loop`` with :func:`cosim.step_loop_build.build`."""

    def get_ext_filename(self, fullname):
        # a plain shared library loaded with ctypes, not a Python module: one name
        # for every Python version
        return fullname.replace(".", "/") + ".so"

    def build_extension(self, ext):
        folder = Path(self.get_ext_fullpath(ext.name)).parent
        step_loop_build.build(folder, HERE / "cosim" / "step_loop.c")

    def copy_extensions_to_source(self):
        # ``pip install -e``: the record goes beside the library it describes
        super().copy_extensions_to_source()
        build_py = self.get_finalized_command("build_py")
        for ext in self.extensions:
            built = Path(self.build_lib) / self.get_ext_filename(ext.name)
            package = ".".join(ext.name.split(".")[:-1])
            folder = Path(build_py.get_package_dir(package))
            self.copy_file(str(built.with_name(step_loop_build.RECORD_NAME)),
                           str(folder / step_loop_build.RECORD_NAME))

    def get_outputs(self):
        outputs = super().get_outputs()
        return outputs + [str(Path(p).with_name(step_loop_build.RECORD_NAME)) for p in outputs]


# setuptools' scratch folders ("build/lib...", "build/bdist...") would land in build/,
# which holds the FMUs: a private folder of this build instead, removed at its end
SCRATCH = tempfile.mkdtemp(prefix="mastsway-setup-")
atexit.register(shutil.rmtree, SCRATCH, ignore_errors=True)

setup(
    options={"build": {"build_base": SCRATCH},
             "bdist_wheel": {"bdist_dir": str(Path(SCRATCH) / "bdist")}},
    ext_modules=[Extension("cosim._step_loop", sources=["cosim/step_loop.c"])],
    cmdclass={"build_ext": ZigBuildExt},
)
