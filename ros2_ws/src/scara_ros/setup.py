from setuptools import find_packages, setup

package_name = "scara_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["py.typed", "fastdds.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/scara_ros"]),
        ("share/scara_ros", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="SCARA simulator team",
    maintainer_email="scara-sim@example.com",
    description="ROS 2 glue shared by the SCARA nodes: QoS profiles, message conversion, lockstep inbox, node loop.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "scara_bench_hop = scara_ros.bench_hop:main",
        ],
    },
)
