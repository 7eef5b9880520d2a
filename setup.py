from glob import glob

from setuptools import find_packages, setup

PACKAGE = "gear_dynamics_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml") + glob("config/*.xml"))),
        (f"share/{PACKAGE}/launch", sorted(glob("launch/*.launch.py"))),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="gear_dynamics_ros maintainers",
    description="Two-stage planetary gear train with backlash: virtual vibration sensor and bifurcation workbench",
    license="Apache-2.0",
    python_requires=">=3.11",
    entry_points={
        "console_scripts": [
            "gear-dynamics = gear_dynamics_ros.cli:main",
            "sim_node = gear_dynamics_ros.nodes.sim_node:main",
            "replay = gear_dynamics_ros.nodes.replay:main",
            "analysis_node = gear_dynamics_ros.nodes.analysis_node:main",
            "recorder_node = gear_dynamics_ros.nodes.recorder_node:main",
        ],
    },
)
