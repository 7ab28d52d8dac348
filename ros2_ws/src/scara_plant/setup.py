
from setuptools import find_packages, setup

package_name = "scara_plant"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/scara_plant"]),
        ("share/scara_plant", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="SCARA simulator team",
    maintainer_email="scara-sim@example.com",
    description=(
        "Plant emulator: integrated manipulator + DC motor model (12 states), RK4 over the PWM fine "
        "time intervals, encoder and current sensing."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "scara_plant = scara_plant.node:main",
        ],
    },
)
