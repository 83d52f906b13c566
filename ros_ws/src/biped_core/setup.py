from setuptools import find_packages, setup

package_name = "biped_core"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["data/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="Biped gait-transition maintainers",
    maintainer_email="maintainers@biped-gait-transition.org",
    description="ROS-free core of the 3D biped gait-transition controller",
    license="Apache-2.0",
    entry_points={"console_scripts": ["biped = biped_core.processes:biped"]},
)
