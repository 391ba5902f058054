from setuptools import find_packages, setup

PACKAGE = "hybrid_mt_ga"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Hybrid MT maintainers",
    maintainer_email="maintainers@hybrid-mt.dev",
    description="Genetic algorithm of Chin and Chen (2007)",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "tune_offline = hybrid_mt_ga.tuner_cli:main",
            "mu_allocator = hybrid_mt_ga.node_cli:mu_allocator",
            "gain_tuner = hybrid_mt_ga.node_cli:gain_tuner",
            "tune_gains = hybrid_mt_ga.tune_gains_cli:main",
            "compare_allocation = hybrid_mt_ga.allocation_cli:main",
            "allocation_study = hybrid_mt_ga.allocation_study:main",
            "tune_campaign = hybrid_mt_ga.campaign:main",
            "check_gains = hybrid_mt_ga.check_gains_cli:main",
            "stability_study = hybrid_mt_ga.stability_study:main",
            "part_study = hybrid_mt_ga.part_study:main",
        ]
    },
)
