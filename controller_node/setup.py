from glob import glob

from setuptools import setup

package_name = "controller_node"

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
    description=("Virtual-constraint feedback (event-based or transition output) for the step "
                 "named by the gait manager."),
    license="Apache-2.0",
    entry_points={"console_scripts": ["controller_node = controller_node:main"]},
)
