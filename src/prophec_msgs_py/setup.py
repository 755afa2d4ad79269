"""ament_python package prophec_msgs_py: Shared scene-graph model, link model and the versioned JSON message contract of prophec."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "prophec_msgs_py"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["*.json", "py.typed", "ros/*.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="prophec maintainers",
    maintainer_email="maintainers@prophec.invalid",
    description="Shared scene-graph model, link model and the versioned JSON message contract of prophec.",
    license="MIT",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "house_info = prophec_msgs_py.house_info:main",
            "prophec_fit_link_model = prophec_msgs_py.statistics:main",
            "prophec_security = prophec_msgs_py.security.cli:main",
            "security_benchmark = prophec_msgs_py.security.benchmark:main",
        ],
    },
)
