import os
import subprocess
import sys
from glob import glob

from setuptools import find_packages, setup
from setuptools.command.install import install

PACKAGE = "gear_dynamics_ros"


class InstallAndCompile(install):
    """``setup.py install`` (what a plain ``colcon build`` runs), then the numba kernels compiled in the
    installed copy: numba caches a kernel next to its source file, so the cache made for the source tree
    (scripts/bootstrap.sh) does not serve the installed one, whose first start would otherwise compile
    for minutes. GEAR_DYNAMICS_SKIP_COMPILE=1 leaves it to the first start."""

    def run(self):
        super().run()
        # a staged install (--root: bdist_wheel, pip's builds) is not where the package will run
        if self.root or os.environ.get("GEAR_DYNAMICS_SKIP_COMPILE") == "1":
            return
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [self.install_lib,
                                                                        os.environ.get("PYTHONPATH")])))
        # run from the installed tree, so that this copy (not the source tree) is the one imported
        done = subprocess.run([sys.executable, "-m", f"{PACKAGE}.solver.warmup"], cwd=self.install_lib, env=env,
                              check=False)
        if done.returncode:
            print("gear_dynamics_ros: the numba kernels were not compiled now; the first start compiles them "
                  "(or run: gear-dynamics warmup)", file=sys.stderr)

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml") + glob("config/*.xml") + glob("config/*.json"))),
        (f"share/{PACKAGE}/launch", sorted(glob("launch/*.launch.py"))),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    cmdclass={"install": InstallAndCompile},
    maintainer="gear_dynamics_ros maintainers",
    description="Two-stage planetary gear train with backlash: virtual vibration sensor and bifurcation workbench",
    license="Apache-2.0",
    python_requires=">=3.11",
    entry_points={
        "console_scripts": [
            "gear-dynamics = gear_dynamics_ros.cli:main",
            "sim_node = gear_dynamics_ros.nodes.entry_points:sim_node",
            "replay = gear_dynamics_ros.nodes.entry_points:replay",
            "analysis_node = gear_dynamics_ros.nodes.entry_points:analysis_node",
            "recorder_node = gear_dynamics_ros.nodes.entry_points:recorder_node",
            "view_node = gear_dynamics_ros.nodes.entry_points:view_node",
            "condition_node = gear_dynamics_ros.nodes.entry_points:condition_node",
            "fleet_node = gear_dynamics_ros.nodes.entry_points:fleet_node",
        ],
    },
)
