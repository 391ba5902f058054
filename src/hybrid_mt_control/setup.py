from setuptools import find_packages, setup

PACKAGE = "hybrid_mt_control"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", ["config/machine.yaml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Hybrid MT maintainers",
    maintainer_email="maintainers@hybrid-mt.dev",
    description="Trajectory generator",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "trajectory_generator = hybrid_mt_control.node_cli:trajectory_generator",
            "ccpm_controller = hybrid_mt_control.node_cli:ccpm_controller",
            "ik_splitter = hybrid_mt_control.node_cli:ik_splitter",
        ]
    },
)
