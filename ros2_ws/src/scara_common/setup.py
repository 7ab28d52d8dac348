from glob import glob

from setuptools import find_packages, setup

package_name = "scara_common"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["py.typed", "config/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/scara_common"]),
        ("share/scara_common", ["package.xml"]),
        ("share/scara_common/config", glob("scara_common/config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="SCARA simulator team",
    maintainer_email="scara-sim@example.com",
    description=(
        "Robot description shared by controllers and plant: parameter file, SI conversion, "
        "timebase, kinematics, URDF, topic contract."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [

        ],
    },
)
