from glob import glob

from setuptools import find_packages, setup

package_name = "scara_main"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["py.typed", "jobs/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/scara_main"]),
        ("share/scara_main", ["package.xml"]),
        ("share/scara_main/jobs", glob("scara_main/jobs/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="SCARA simulator team",
    maintainer_email="scara-sim@example.com",
    description=(
        "Main controller: teach/program/playback of job programs, third-order trajectory "
        "generation, inverse kinematics, encoder-pulse setpoints every 16 ms."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "scara_main = scara_main.node:main",
            "scara_teach = scara_main.teach:main",
        ],
    },
)
