
from setuptools import find_packages, setup

package_name = "scara_servo"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/scara_servo"]),
        ("share/scara_servo", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="SCARA simulator team",
    maintainer_email="scara-sim@example.com",
    description=(
        "Servo driver: speed A/D, pulse-count speed, PI speed (1.0 ms) and current (0.2 ms) loops, "
        "PWM generator with dead and storage time."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "scara_servo = scara_servo.node:main",
        ],
    },
)
