"""Variants of the machine model a tuning is checked or campaigned on: commands one step late, the
constant-mu checks' split, machine.yaml's plants off by +/-10 %, the ideal 20 ms card."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

# closed_loop compiles numba kernels on import: machine_variant imports it when called, so the
# campaign's --help, which names VARIANTS, answers at once.
if TYPE_CHECKING:
    from hybrid_mt_ga.closed_loop import MachineModel

#: Machine variants a campaign can run: the machine.yaml machine, its plants' gains off by
#: +/-10 % (an identification error), and an ideal card latching every 20 ms period.
VARIANTS = ("nominal", "plant_gain_+10", "plant_gain_-10", "card_20ms")

IDEAL_CARD_CYCLE_S = 0.020  # a card that latches every control period


def machine_variant(variant: str, nominal=None):
    """The MachineModel of ``variant`` (one of VARIANTS), derived from ``nominal`` (default: the
    machine.yaml machine)."""
    from hybrid_mt_ga.closed_loop import MachineModel
    from hybrid_mt_sim.plants import DiscretePlantBank, paper_axis_models

    nominal = nominal or MachineModel()
    if variant == "nominal":
        return nominal
    if variant == "card_20ms":
        timing = replace(nominal.card_timing, card_cycle_s=IDEAL_CARD_CYCLE_S, sim_step_s=None)
        return replace(nominal, card_timing=timing, plant_bank=None)
    if variant in ("plant_gain_+10", "plant_gain_-10"):
        scale = 1.1 if variant.endswith("+10") else 0.9
        models = [replace(m, num=tuple(c * scale for c in m.num)) for m in paper_axis_models()]
        bank = DiscretePlantBank(models, nominal.card_timing.step_s)
        return replace(nominal, plant_bank=bank)
    raise ValueError(f"unknown machine variant {variant!r}; expected one of {VARIANTS}")


def late_command_machine(machine: MachineModel) -> MachineModel | None:
    """``machine`` with every command one simulation step late: each misses the sim driver's
    command window, as on a loaded host in realtime (commands_late). None where the simulation
    step is the whole control period (a card that latches every period): late is then a whole
    period, which the model does not represent."""
    if machine.card_timing.steps_per_control_period < 2:
        return None
    return replace(machine, command_delay_s=machine.card_timing.step_s)


def stability_check_machine(machine: MachineModel) -> MachineModel:
    """``machine`` as the constant-mu checks run it: the literal split (Eq. 24-26 in card units:
    through the legs the x-y loop gain is up to 1.43x the base's, the harsher of the two splits)
    and the machine's platform band, the limit the graph's splitter enforces: the legs carry the
    x-y motion up to the band's edge and the base the rest. Without the band a path whose x-y
    span passes the legs' reach (a part program's pocket) held every candidate at mu = 0. The
    paper's trajectories stay inside the band, so their checks do not change. Gains that pass
    are stable under either split."""
    return replace(machine, split="literal")
