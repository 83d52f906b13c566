from glob import glob

from setuptools import setup

package_name = "biped_bringup"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name, f"{package_name}.log", f"{package_name}.tools"],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml") + glob("config/*.xml")),
    ],
    package_data={package_name: ["../config/*.yaml"]},
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="Biped gait-transition maintainers",
    maintainer_email="maintainers@biped-gait-transition.org",
    description="Bring-up, recorder, replay and launcher of the biped system",
    license="Apache-2.0",
    entry_points={"console_scripts": [
        "biped-ros = biped_bringup.tools:ros_cli",
        "biped_recorder = biped_bringup.log:recorder",
    ]},
)
