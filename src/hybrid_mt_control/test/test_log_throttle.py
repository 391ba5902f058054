"""LogThrottle: one line per key and period, the suppressed ones cost no logger call."""

from hybrid_mt_control.graph_interface import LogThrottle


class FakeLogger:
    def __init__(self):
        self.lines = []

    def warning(self, text):
        self.lines.append(("warning", text))

    def error(self, text):
        self.lines.append(("error", text))

    def info(self, text):
        self.lines.append(("info", text))


def test_one_line_per_key_and_period_and_the_rest_counted():
    now = [100.0]
    logger = FakeLogger()
    log = LogThrottle(logger, period_s=1.0, clock=lambda: now[0])
    made = []
    for _ in range(5000):  # a flood within one period: the text is not even built
        log("warning", "reject", lambda: made.append(1) or "bad input")
    assert logger.lines == [("warning", "bad input")] and len(made) == 1
    assert log.suppressed == 4999
    assert log("error", "other", "stop")  # another key is not held back by the first
    now[0] += 1.0
    assert log("warning", "reject", "bad input again")
    assert logger.lines[-1] == ("warning", "bad input again") and len(logger.lines) == 3


def test_one_throttle_logs_at_several_severities_through_a_real_rclpy_logger():
    """rclpy raises when one call site changes severity; each severity has its own."""
    import rclpy.logging

    log = LogThrottle(rclpy.logging.get_logger("hmt_log_throttle_test"), period_s=0.0)
    for level in ("warning", "error", "info", "warning", "error"):
        assert log(level, level, f"a {level} line")
