"""The tuner's bench inputs (hybrid_mt_ga.tuning_bench): no timing asserts, only that what it
times is what its figures say."""

from hybrid_mt_ga.tuning_bench import thousand_line_program


def test_the_thousand_line_program_has_a_thousand_lines_and_plans_within_the_machine():
    from hybrid_mt_control.feed_planning import plan_within_machine
    from hybrid_mt_control.machine import load_machine
    from hybrid_mt_control.part_program import parse_program
    from hybrid_mt_control.trajectories import check_feasibility

    text = thousand_line_program()
    assert len(text.splitlines()) == 1000
    assert thousand_line_program() == text  # seeded: every bench times the same program
    machine = load_machine()
    program = parse_program(text, "bench.ngc", machine.program_datum_mm)
    planned = plan_within_machine(program, machine.control_period_s, machine)
    check_feasibility(planned.trajectory, machine.geometry, machine.base_travel_mm)
    assert len(program.moves) >= 990
