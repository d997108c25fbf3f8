"""An in-process stand-in for the emulator's control channel: the real ArmPhysics, EmulatedHand and
PlaningEmulation stepped directly (teach mode: zero stiffness, gravity compensation), no sockets.

``call`` serves the same ops as the emulator (sim/emulator/control_ops.py) and then runs ``steps_per_call`` physics steps, so the
ScriptedDemonstrator sees a fixed simulated spacing of its looks at the hand (or a very coarse one);
``run_for_s`` is what an appliance holding the lockstep clock gives it (``wait_for_s``).
"""
import numpy as np

from sim.arm_physics import CART_IMP, ArmPhysics
from sim.emulated_hand import EmulatedHand
from sim.planing_emulation import PLANING_OPS, PlaningEmulation, handle_planing_request


class PhysicsBench:
    def __init__(self, steps_per_call: int = 5):
        self.physics = ArmPhysics("planing")
        self.hand = EmulatedHand(self.physics)
        self.planing = PlaningEmulation(self.physics)
        self.steps_per_call = steps_per_call
        self.time_s = 0.0
        self.cmd = {"cart_pos": np.zeros(12), "cart_stiffness": np.zeros(6), "cart_damping": np.full(6, 0.7),
                    "add_tcp_ft": np.zeros(6)}
        self.log = []  # (sim time, tcp y, tcp z, contact normal force)

    def step(self, count: int = 1) -> None:
        for _ in range(count):
            self.cmd["cart_pos"] = self.physics.tcp_pose()[:3].reshape(12)
            if self.hand.engaged:
                self.hand.before_cycle()
            if self.planing.active:
                self.planing.before_cycle()
            self.physics.step(self.cmd, CART_IMP)
            self.time_s += 0.001
            pose = self.physics.tcp_pose()
            self.log.append((self.time_s, pose[1, 3], pose[2, 3], self.physics.contact_normal_force_n()))

    def call(self, op: str, **args):
        if op in PLANING_OPS:
            return handle_planing_request(self.planing, op, args)
        if op == "hand_set":
            self.hand.set(args)
        elif op == "hand_programme":
            self.hand.run_programme(args)
        elif op != "hand_state":
            raise ValueError(f"the bench does not serve {op!r}")
        if self.hand.engaged:  # time passes while the demonstrator waits for its programme
            self.step(self.steps_per_call)
        return {"sim_time_s": self.time_s, "tcp_pose": self.physics.tcp_pose().tolist(),
                "contact_normal_force_n": self.physics.contact_normal_force_n(),
                "programme": self.hand.programme_state()}

    def run_for_s(self, seconds: float) -> None:
        self.step(int(round(seconds / 0.001)))

    def clear_push(self) -> None:
        self.physics.clear_external_wrench()
