"""`make demo`: the main job of the stack.

At this stage of the project it builds the workspace (done by make) and reports the
graph's interfaces as the ROS 2 type support sees them: every message, service and action
of hybrid_mt_msgs with its fields and types. No simulation results are printed until the
node graph exists.
"""

import importlib

INTERFACES = {
    "msg": ["TaskVector", "TaskSpaceReference", "MotionCommand", "AxisCommand", "GainSet",
            "ControllerState", "LevelResult"],
    "srv": ["AllocateMotion"],
    "action": ["TuneGains"],
}


def _fields(cls) -> str:
    return ", ".join(f"{name}: {kind}" for name, kind in cls.get_fields_and_field_types().items())


def main() -> int:
    print("hybrid_mt_msgs interfaces (from the generated type support):")
    for kind, names in INTERFACES.items():
        module = importlib.import_module(f"hybrid_mt_msgs.{kind}")
        for name in names:
            cls = getattr(module, name)
            if kind == "msg":
                print(f"  msg/{name}\n      {_fields(cls)}")
            elif kind == "srv":
                print(f"  srv/{name}\n      request:  {_fields(cls.Request)}"
                      f"\n      response: {_fields(cls.Response)}")
            else:
                print(f"  action/{name}\n      goal:     {_fields(cls.Goal)}"
                      f"\n      result:   {_fields(cls.Result)}\n      feedback: {_fields(cls.Feedback)}")
    print("The node graph and its results come with the graph issue; nothing is simulated yet.")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
