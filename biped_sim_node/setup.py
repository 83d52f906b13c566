from glob import glob

from setuptools import setup

package_name = "biped_sim_node"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="Biped gait-transition maintainers",
    maintainer_email="maintainers@biped-gait-transition.org",
    description=("The plant: integrates the hybrid dynamics of the 3D biped in lockstep with "
                 "the controller, detects impacts, falls and constraint violations."),
    license="Apache-2.0",
    entry_points={"console_scripts": ["biped_sim_node = biped_sim_node:main"]},
)
