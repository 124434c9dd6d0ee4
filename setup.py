"""Build step of the wheel: copy the top-level ``aircraft/`` (the source of truth, JSBSim's folder layout)
into the built package as ``conex_jsb/aircraft``, so that a wheel or ``pip install .`` carries the JSBSim
aircraft the host commands load. All metadata is in pyproject.toml. An editable install keeps reading the
checkout's ``aircraft/`` (conex_jsb.host.properties.AIRCRAFT_PATH)."""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent


class BuildPyWithAircraft(build_py):
    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return
        dst = Path(self.build_lib) / "conex_jsb" / "aircraft"
        shutil.rmtree(dst, ignore_errors=True)
        shutil.copytree(HERE / "aircraft", dst, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))


setup(cmdclass={"build_py": BuildPyWithAircraft})
