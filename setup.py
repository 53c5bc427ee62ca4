# SPDX-License-Identifier: BSD-3-Clause
"""Builds the extension pcl_hfl._pcl_hfl with the project's CMake (python/CMakeLists.txt) and packs it with the
libraries it needs (core, inference: no LibTorch) and the default model, as a package that finds them inside itself.

Offline, with the system's tools: ``pip install --no-build-isolation .`` (docs/python.md). The C++ build goes to
build/python-wheel (or $PCL_HFL_WHEEL_BUILD_DIR): the first install compiles the two libraries, later ones only
what changed. $JOBS limits the parallel compile jobs.
"""
import os
import shutil
import subprocess
import sys
import tempfile

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

ROOT = os.path.dirname(os.path.abspath(__file__))


class CMakeExtension(Extension):
    def __init__(self, name):
        super().__init__(name, sources=[])


class CMakeBuild(build_ext):
    def build_extension(self, ext):
        build_dir = os.environ.get("PCL_HFL_WHEEL_BUILD_DIR") or os.path.join(ROOT, "build", "python-wheel")
        jobs = os.environ.get("JOBS") or str(os.cpu_count() or 1)
        configure = [
            "cmake", "-S", ROOT, "-B", build_dir, "-DCMAKE_BUILD_TYPE=Release",
            f"-DPython_EXECUTABLE={sys.executable}",
            # The package and what it links, nothing else (no LibTorch: the training library is off).
            "-DPCL_HFL_BUILD_PYTHON=ON", "-DPCL_HFL_PYTHON_BUNDLE=ON", "-DPCL_HFL_PYTHON_INSTALL_DIR=.",
            "-DCMAKE_INSTALL_LIBDIR=lib", "-DPCL_HFL_BUILD_TESTS=OFF", "-DPCL_HFL_BUILD_TOOLS=OFF",
            "-DPCL_HFL_BUILD_BENCHMARKS=OFF", "-DPCL_HFL_BUILD_EXAMPLES=OFF", "-DPCL_HFL_BUILD_TRAINING=OFF",
        ]
        if shutil.which("ccache"):
            configure.append("-DCMAKE_CXX_COMPILER_LAUNCHER=ccache")
        subprocess.check_call(configure)
        subprocess.check_call(["cmake", "--build", build_dir, "--target", "pcl_hfl_python", "-j", jobs])
        package_dir = os.path.dirname(os.path.abspath(self.get_ext_fullpath(ext.name)))
        with tempfile.TemporaryDirectory() as staging:
            subprocess.check_call(["cmake", "--install", build_dir, "--component", "python", "--prefix", staging])
            lib = os.path.join(staging, "pcl_hfl", "lib")
            # Wheels hold no symbolic links: keep each library once, under its soname (what the loader asks for).
            for name in os.listdir(lib):
                link = os.path.join(lib, name)
                if os.path.islink(link):
                    target = os.path.join(lib, os.readlink(link))
                    os.remove(link)
                    os.rename(target, link)
            shutil.rmtree(os.path.join(package_dir, "lib"), ignore_errors=True)  # what an earlier build left
            shutil.copytree(os.path.join(staging, "pcl_hfl"), package_dir, dirs_exist_ok=True)


setup(
    packages=["pcl_hfl"],
    package_dir={"": "python"},
    package_data={"pcl_hfl": ["*.pyi", "py.typed"]},
    ext_modules=[CMakeExtension("pcl_hfl._pcl_hfl")],
    cmdclass={"build_ext": CMakeBuild},
    zip_safe=False,
    # setuptools' own build folders beside the CMake ones, not in the CMake build tree's root.
    options={"build": {"build_base": os.path.join("build", "python-setuptools")},
             "egg_info": {"egg_base": os.path.join("build", "python-setuptools")}},
)
