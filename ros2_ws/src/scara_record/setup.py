
from setuptools import find_packages, setup

package_name = "scara_record"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/scara_record"]),
        ("share/scara_record", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="SCARA simulator team",
    maintainer_email="scara-sim@example.com",
    description="ROS-free recording: CDR of the contract messages, rosbag2 MCAP bags, truncated-bag recovery.",
    license="Apache-2.0",
)
