"""A fixed, realistic console picture for screenshots and snapshot tests.

``sample_engine(config)`` is a real Engine that is never started: only its
pure parts are built (model, grammar, pose store: no link, no voice, no
tasks), and its ArmState is filled by the real core (servo pulses, forward
kinematics) for a mid-move pose, with fixed link statistics and a fixed
command. ``SAMPLE_EVENTS`` are log lines with fixed times. Nothing in it
changes with the clock, so two renders are identical.
"""

from __future__ import annotations

from typing import Any

from console.events import Event

SAMPLE_EVENTS = (
    Event("link", 100.00, {"state": "up", "port": "/dev/pts/7"}),
    Event("listening", 100.40, {"mode": "push_to_talk", "available": True, "reason": ""}),
    Event("transcript", 103.10, {"kind": "final", "text": "open the gripper", "confidence": 0.93}),
    Event("intent", 103.11, {"name": "gripper", "slots": {"action": "open"}, "source": "voice"}),
    Event("transcript", 106.52, {"kind": "final", "text": "pick up the cup", "confidence": 0.41}),
    Event("rejected", 106.53, {"text": "pick up the cup", "reason": "not a command: 'cup' is not in the grammar",
                               "source": "voice"}),
    Event("transcript", 109.80, {"kind": "final", "text": "turn the base left fifteen degrees",
                                 "confidence": 0.87}),
    Event("intent", 109.81, {"name": "jog", "slots": {"joint": "base", "direction": "left", "degrees": 15},
                             "source": "voice"}),
    Event("plan", 109.82, {"description": "base +15 deg to 35 deg", "steps": 1}),
)


def fill_sample_state(engine: Any) -> None:
    from console.arm import kinematics, servo

    model = engine.model
    joints = [float(v) for v in model.home]
    joints[0], joints[1], joints[2], joints[3] = 20.0, 60.0, -70.0, -30.0
    targets = list(joints)
    targets[0] = 35.0
    s = engine.state
    s.joints, s.targets = tuple(joints), tuple(targets)
    s.pulses_us = dict(servo.pulses_by_joint(model, servo.joints_to_pulses(model, joints)))
    tip = kinematics.forward(model, joints)
    s.tip.x, s.tip.y, s.tip.z, s.tip.pitch = float(tip.x), float(tip.y), float(tip.z), float(tip.pitch)
    s.points = tuple(tuple(float(c) for c in p) for p in kinematics.points(model, joints).as_list())
    s.link.state, s.link.port, s.link.baud, s.link.board, s.link.simulated = "up", "/dev/pts/7", 115200, "binary", True
    s.link.stats = {"bytes_in": 5120, "bytes_out": 2048, "frames_in": 240, "frames_out": 236, "acks": 230,
                    "naks": 1, "retries": 2, "timeouts": 0, "crc_errors": 0, "decode_errors": 0,
                    "reconnects": 0, "rtt_last_ms": 2.4, "rtt_p95_ms": 3.1}
    s.link.rtt_ms.clear()
    s.link.rtt_ms.extend([2.0, 2.2, 2.1, 2.6, 3.1, 2.4, 2.2, 2.0, 2.9, 2.4] * 3)
    s.listening, s.voice_available, s.voice_reason = "push_to_talk", True, ""
    s.mic_level_dbfs = -24.0
    s.partial_text = "turn the base"
    s.last_final = {"text": "turn the base left fifteen degrees", "confidence": 0.87}
    s.last_intent = {"name": "jog", "slots": {"joint": "base", "direction": "left", "degrees": 15},
                     "confidence": 0.87, "source": "voice", "text": "turn the base left fifteen degrees"}
    s.last_rejection = {"text": "pick up the cup", "reason": "not a command: 'cup' is not in the grammar",
                        "source": "voice"}
    s.last_plan = {"description": "base +15 deg to 35 deg", "steps": 1}
    s.progress = {"label": "jog base", "fraction": 0.4}
    s.moving, s.speed_percent = True, 50


def sample_engine(config: Any) -> Any:
    """A never-started Engine showing the sample picture, with two poses in the config's pose file.

    It has no link, so the real engine would refuse motion ("the link is down"); the picture shows a link
    that is up, so this engine answers ``motion_refusal()`` from its picture: the e-stop latch only.
    """
    from console.engine import Engine

    class SampleEngine(Engine):
        def motion_refusal(self) -> str | None:
            return super().motion_refusal() if self.state.estopped else None  # the latch comes first

    engine = SampleEngine(config, sim=True, listen="off", interactive=False)
    engine.prepare()  # the pure parts only; start() would also open the link and the microphone
    engine.poses.save("home", list(engine.model.home))
    engine.poses.save("ready", [0.0, 45.0, -60.0, -30.0, 0.0, 30.0])
    fill_sample_state(engine)
    return engine
