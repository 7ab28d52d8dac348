
from setuptools import find_packages, setup

package_name = "scara_sim"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["py.typed", "data/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/scara_sim"]),
        ("share/scara_sim", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="SCARA simulator team",
    maintainer_email="scara-sim@example.com",
    description="In-process engine, rosbag2 recorder, run orchestration, report, motor sizing, sweeps and benchmarks.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "scara_recorder = scara_sim.recorder_node:main",
        ],
    },
)
