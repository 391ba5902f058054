"""`ros2 run hybrid_mt_sim pci8134_sim_ideal`: the simulated card driver with an ideal card.

The same node as ``pci8134_sim`` (:class:`hybrid_mt_sim.pci8134_sim_node.Pci8134Sim`: same
topics, QoS, clock modes, limits, watchdog and parameters), except that the card cycle is forced
to the control period: every axis command is latched at the control instant it arrives and held
for exactly one control period (``card.py``: "no added latency"). Comparing a run with this
driver against one with ``pci8134_sim`` shows what the PCI-8134's 50 ms pulse cycle costs the
contour errors.

Select it like any card driver, by launch argument:

    python -m hybrid_mt_bringup.runner driver_executable:=pci8134_sim_ideal

``card_cycle_s`` still exists as a parameter (the contract says a driver declares it), but
whatever value it is given (machine.yaml sets 0.05 for the node ``pci8134_sim``) is replaced by
``control_period_s``; the parameter then reads back the cycle actually simulated.
"""

from __future__ import annotations

from rclpy.parameter import Parameter

from hybrid_mt_control.graph_interface import run_node
from hybrid_mt_sim.node_cli import PCI8134_SIM_IDEAL
from hybrid_mt_sim.pci8134_sim_node import Pci8134Sim


class IdealCardSim(Pci8134Sim):
    """Pci8134Sim whose card cycle equals its control period."""

    spec = PCI8134_SIM_IDEAL
    replaced_cycle = ""

    def __init__(self):
        super().__init__()
        if self.replaced_cycle:
            self.get_logger().info(self.replaced_cycle)

    def declare_parameter(self, name, value=None, descriptor=None, ignore_override=False):
        declared = super().declare_parameter(name, value, descriptor, ignore_override)
        if name != "card_cycle_s":
            return declared
        # Pci8134Sim declares control_period_s before card_cycle_s and reads both right away.
        period = self.get_parameter("control_period_s").value
        if declared.value != period:
            # Said once the node is up: a refused setting must be the only line on stderr.
            self.replaced_cycle = (
                f"ideal card: card_cycle_s {declared.value:g} s replaced by "
                f"control_period_s {period:g} s"
            )
            (result,) = self.set_parameters(
                [Parameter("card_cycle_s", Parameter.Type.DOUBLE, period)]
            )
            if not result.successful:
                raise ValueError(f"cannot set card_cycle_s to the control period: {result.reason}")
        return self.get_parameter("card_cycle_s")


def main(args=None):
    run_node(IdealCardSim, args)  # as pci8134_sim's main runs Pci8134Sim


if __name__ == "__main__":
    main()
