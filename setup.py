"""Build step of the wheel: copy the top-level ``aircraft/`` (the source of truth, JSBSim's folder layout)
and ``scripts/`` into the built package as ``conex_jsb/aircraft`` and ``conex_jsb/scripts``, so that a wheel
or ``pip install .`` carries the JSBSim aircraft the host commands load (and the installed package folder is
a JSBSim root for the jsbsim executable). All metadata is in pyproject.toml. An editable install keeps
reading the checkout's folders (conex_jsb.host.properties.AIRCRAFT_PATH)."""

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
        for name in ("aircraft", "scripts"):
            dst = Path(self.build_lib) / "conex_jsb" / name
            shutil.rmtree(dst, ignore_errors=True)
            shutil.copytree(HERE / name, dst, ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.csv"))


setup(cmdclass={"build_py": BuildPyWithAircraft})
