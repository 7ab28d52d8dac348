
from setuptools import find_packages, setup

package_name = "scara_engine"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/scara_engine"]),
        ("share/scara_engine", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="SCARA simulator team",
    maintainer_email="scara-sim@example.com",
    description="ROS-free engines: the blocks composed in one process, step by step and compiled, on the one schedule.",
    license="Apache-2.0",
)
