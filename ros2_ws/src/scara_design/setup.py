
from setuptools import find_packages, setup

package_name = "scara_design"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["py.typed", "data/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/scara_design"]),
        ("share/scara_design", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="SCARA simulator team",
    maintainer_email="scara-sim@example.com",
    description="ROS-free design tools: run summary, report, motor sizing, motor catalog, sweeps, benchmarks.",
    license="Apache-2.0",
)
