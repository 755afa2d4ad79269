"""ament_python package prophec_sim: Household world for prophec: generator, data-set loader, partial observability, A* navigation, episode runner and the household sim and executor nodes."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "prophec_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["*.json", "py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob("config/*.yaml")),
        ("share/" + PACKAGE + "/launch", glob(PACKAGE + "/launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="prophec maintainers",
    maintainer_email="maintainers@prophec.invalid",
    description="Household world for prophec: generator, data-set loader, partial observability, A* navigation, episode runner and the household sim and executor nodes.",
    license="MIT",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "household_sim = prophec_sim.nodes.sim_node:main",
            "executor = prophec_sim.nodes.executor_node:main",
            "dsg_bridge = prophec_sim.nodes.dsg_bridge_node:main",
            "prophec_episode = prophec_sim.episode.cli:main",
            "prophec_dsg = prophec_sim.hydra.cli:main",
            "prophec_demo = prophec_sim.nodes.demo:main",
            "navigation_benchmark = prophec_sim.world.navigation_benchmark:main",
            "generator_benchmark = prophec_sim.world.generator_benchmark:main",
            "building_benchmark = prophec_sim.episode.building_benchmark:main",
            "node_benchmark = prophec_sim.nodes.node_benchmark:main",
            "prophec_evaluate = prophec_sim.evaluation.cli:main",
            "prophec_hallucination_check = prophec_sim.evaluation.hallucination_check:main",
            "prophec_context_choice = prophec_sim.evaluation.context_choice:main",
            "prophec_tune = prophec_sim.evaluation.tune:main",
            "prophec_learning_eval = prophec_sim.evaluation.learning_cli:main",
            "prophec_fit_experience = prophec_sim.evaluation.experience_fit:main",
            "planner_benchmark = prophec_sim.episode.planner_benchmark:main",
            "geodesics_benchmark = prophec_sim.episode.geodesics_benchmark:main",
            "prophec_bag = prophec_sim.bags.cli:main",
            "prophec_search = prophec_sim.nodes.search_client:main",
            "lossy_relay = prophec_sim.hardening.lossy_relay:main",
            "prophec_kill_soak = prophec_sim.hardening.kill_soak:main",
            "prophec_fuzz = prophec_sim.hardening.fuzz:main",
            "prophec_long_run = prophec_sim.hardening.long_run:main",
            "prophec_two_hosts = prophec_sim.hardening.two_hosts:main",
        ],
    },
)
