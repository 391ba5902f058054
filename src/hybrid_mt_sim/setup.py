from setuptools import find_packages, setup

PACKAGE = "hybrid_mt_sim"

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
    description="Simulated PCI-8134 motion card and 1 um optical scales of the hybrid machine",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "pci8134_sim = hybrid_mt_sim.node_cli:pci8134_sim",
            "pci8134_sim_ideal = hybrid_mt_sim.node_cli:pci8134_sim_ideal",
            # The card-driver conformance kit (docs/card-driver-contract.md, section 9).
            "check_card_driver = hybrid_mt_sim.check_card_driver:main",
        ]
    },
)
