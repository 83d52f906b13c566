from glob import glob

from setuptools import setup

package_name = "gait_manager_node"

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
    description=("Gait library, Algorithm 1 at every impact, and gait-transition sequencing "
                 "behind services."),
    license="Apache-2.0",
    entry_points={"console_scripts": ["gait_manager_node = gait_manager_node:main"]},
)
