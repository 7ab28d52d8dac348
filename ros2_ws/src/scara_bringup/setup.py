
from setuptools import find_packages, setup

package_name = "scara_bringup"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/scara_bringup"]),
        ("share/scara_bringup", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="SCARA simulator team",
    maintainer_email="scara-sim@example.com",
    description="ROS layer: the rosbag2 recorder node, the graph launcher and the scripts/simulate command line.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "scara_recorder = scara_bringup.recorder:main",
        ],
    },
)
