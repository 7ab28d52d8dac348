
from setuptools import find_packages, setup

package_name = "scara_axis"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/scara_axis"]),
        ("share/scara_axis", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="SCARA simulator team",
    maintainer_email="scara-sim@example.com",
    description=(
        "Axis controller: ten-point linear interpolation (1.6 ms), PI position loop on encoder "
        "pulses, D/A speed command."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "scara_axis = scara_axis.node:main",
        ],
    },
)
