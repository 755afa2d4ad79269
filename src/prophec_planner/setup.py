"""ament_python package prophec_planner: PROPHE-C object-search planner (hallucination, language priors, trajectory rollouts, baselines) and its ROS 2 planner node."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "prophec_planner"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["*.json", "py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="prophec maintainers",
    maintainer_email="maintainers@prophec.invalid",
    description="PROPHE-C object-search planner (hallucination, language priors, trajectory rollouts, baselines) and its ROS 2 planner node.",
    license="MIT",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "planner = prophec_planner.nodes.planner_node:main",
            "prophec_similarity = prophec_planner.similarity_cli:main",
            "prophec_experience = prophec_planner.experience.cli:main",
        ],
    },
)
