from glob import glob

from setuptools import find_packages, setup

PACKAGE = "hybrid_mt_bringup"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/launch", glob("launch/*.yaml")),
        (
            "share/" + PACKAGE + "/config",
            glob("config/*.yaml") + glob("config/*.xml") + glob("config/*.json"),
        ),
        ("share/" + PACKAGE + "/scripts", glob("scripts/*.sh")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Hybrid MT maintainers",
    maintainer_email="maintainers@hybrid-mt.dev",
    description="Launch files",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "runner = hybrid_mt_bringup.runner:main",
            "bench = hybrid_mt_bringup.bench:main",
            "demo = hybrid_mt_bringup.demo:main",
            "recorder = hybrid_mt_bringup.node_cli:recorder",
            "report = hybrid_mt_bringup.report.cli:main",
            "composed_graph = hybrid_mt_bringup.composed:main",
            "live_view = hybrid_mt_bringup.node_cli:live_view",
            "bag_view = hybrid_mt_bringup.bag_view:main",
        ]
    },
)
