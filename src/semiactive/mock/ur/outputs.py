"""The controller's RTDE-visible data: output values by name and the I/O and register banks.

:class:`ControllerIO` holds what RTDE clients read and write: the value of every output
variable (name -> tuple of scalars, the layout :class:`~semiactive.mock.ur.rtde_protocol.
OutputRecipe` packs), the general purpose registers (48 int / 48 double / bits 64..127 each
way), the digital and analog outputs and the speed slider. :meth:`ControllerIO.refresh`
copies the work cell and the controller state into the time-varying outputs once per packet.

Units as RTDE: poses [m, rad], speeds [m/s, rad/s], wrenches [N, N m] in the base frame,
``timestamp`` [s] since the controller started, voltages [V], currents [A], temperatures [C].
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from semiactive.mock.ur.profiles import UR10_HOME_Q
from semiactive.models.robot import CurrentForceError
from semiactive.worlds.ur_constants import (
    JOINT_MODE_RUNNING,
    ROBOT_BIT_POWER_ON,
    ROBOT_BIT_PROGRAM_RUNNING,
    ROBOT_MODE_POWER_OFF,
    RUNTIME_STOPPED,
    SAFETY_BIT_EMERGENCY_STOPPED,
    SAFETY_BIT_NORMAL,
    SAFETY_BIT_PROTECTIVE_STOPPED,
    SAFETY_MODE_NORMAL,
    SAFETY_MODE_PROTECTIVE_STOP,
)

N_REGISTERS = 48  # int and double registers 0..47 each way
BIT_REGISTERS = range(64, 128)  # bool registers addressable by name


def initial_values(robot_mode: int) -> dict[str, tuple]:
    """Every output variable the mock serves, at rest at the home pose."""
    q = UR10_HOME_Q
    z6 = (0.0,) * 6
    v: dict[str, tuple] = {
        "timestamp": (0.0,), "target_q": q, "target_qd": z6, "target_qdd": z6,
        "target_current": (0.02, -2.1, -0.9, -0.15, 0.01, 0.0),
        "target_moment": (0.1, -48.0, -21.0, -2.6, 0.1, 0.0),
        "actual_q": q, "actual_qd": z6,
        "actual_current": (0.03, -2.05, -0.92, -0.16, 0.02, 0.01),
        "joint_control_output": z6, "actual_TCP_pose": z6, "actual_TCP_speed": z6,
        "actual_TCP_force": z6, "target_TCP_pose": z6, "target_TCP_speed": z6,
        "actual_digital_input_bits": (0,),
        "joint_temperatures": (31.2, 32.5, 33.1, 35.0, 35.4, 34.8),
        "actual_execution_time": (0.45,), "robot_mode": (robot_mode,),
        "joint_mode": (JOINT_MODE_RUNNING,) * 6, "safety_mode": (SAFETY_MODE_NORMAL,),
        "safety_status": (SAFETY_MODE_NORMAL,),
        "actual_tool_accelerometer": (0.0, 0.0, -9.81), "speed_scaling": (1.0,),
        "target_speed_fraction": (1.0,), "actual_momentum": (0.0,),
        "actual_main_voltage": (48.1,), "actual_robot_voltage": (47.9,),
        "actual_robot_current": (1.3,), "actual_joint_voltage": (47.6,) * 6,
        "actual_digital_output_bits": (0,), "runtime_state": (RUNTIME_STOPPED,),
        "elbow_position": (-0.35, -0.25, 0.55), "elbow_velocity": (0.0, 0.0, 0.0),
        "robot_status_bits": (ROBOT_BIT_POWER_ON,), "safety_status_bits": (SAFETY_BIT_NORMAL,),
        "analog_io_types": (0,), "standard_analog_input0": (0.004,),
        "standard_analog_input1": (0.004,), "standard_analog_output0": (0.0,),
        "standard_analog_output1": (0.0,), "io_current": (0.06,),
        "euromap67_input_bits": (0,), "euromap67_output_bits": (0,),
        "euromap67_24V_voltage": (0.0,), "euromap67_24V_current": (0.0,),
        "tool_mode": (0,), "tool_analog_input_types": (0,), "tool_analog_input0": (0.0,),
        "tool_analog_input1": (0.0,), "tool_output_voltage": (24,),
        "tool_output_current": (0.02,), "tool_temperature": (33.0,),
        "tcp_force_scalar": (0.0,), "output_bit_registers0_to_31": (0,),
        "output_bit_registers32_to_63": (0,), "input_bit_registers0_to_31": (0,),
        "input_bit_registers32_to_63": (0,), "script_control_line": (0,),
        "payload": (1.0,), "payload_cog": (0.0, 0.0, 0.05), "payload_inertia": z6,
        "tool_output_mode": (0,), "tool_digital_output0_mode": (1,),
        "tool_digital_output1_mode": (1,), "ft_raw_wrench": z6,
        "joint_position_deviation_ratio": (0.0,), "collision_detection_ratio": (0.0,),
        "actual_current_window": z6, "actual_current_as_torque": z6,
        "time_scale_source": (0,), "tcp_offset": z6,
        "actual_configurable_digital_input_bits": (0,),
        "actual_configurable_digital_output_bits": (0,),
        "encoder0_raw": (0,), "encoder1_raw": (0,),
    }
    for io in ("input", "output"):
        for i in range(N_REGISTERS):
            v[f"{io}_int_register_{i}"] = (0,)
            v[f"{io}_double_register_{i}"] = (0.0,)
        for i in BIT_REGISTERS:
            v[f"{io}_bit_register_{i}"] = (False,)
    return v


class ControllerIO:
    """Register banks, outputs and the output value table (used under the server lock)."""

    def __init__(self, robot_mode: int = ROBOT_MODE_POWER_OFF) -> None:
        self.in_int = [0] * N_REGISTERS
        self.in_double = [0.0] * N_REGISTERS
        self.out_int = [0] * N_REGISTERS
        self.out_double = [0.0] * N_REGISTERS
        self.speed_fraction = 1.0
        self.digital_out = 0
        self.analog_out = [0.0, 0.0]
        self.values = initial_values(robot_mode)

    # -- writes by the control script
    def set_out_int(self, i: int, value: int) -> None:
        if 0 <= i < N_REGISTERS:
            self.out_int[i] = value
            self.values[f"output_int_register_{i}"] = (value,)

    def set_out_doubles(self, first: int, values: Sequence[float]) -> None:
        for k, x in enumerate(values):
            i = first + k
            if 0 <= i < N_REGISTERS:
                self.out_double[i] = float(x)
                self.values[f"output_double_register_{i}"] = (float(x),)

    # -- writes by RTDE clients
    def write_input(self, name: str, val: tuple) -> tuple[str, int] | None:
        """Store one RTDE input field; returns ``("int", i)`` / ``("double", i)`` for a
        register so the caller can react, else None (masks go to :meth:`apply_masks`)."""
        if name.startswith("input_int_register_"):
            i = int(name[19:])
            self.in_int[i] = int(val[0])
            self.values[name] = val
            return "int", i
        if name.startswith("input_double_register_"):
            i = int(name[22:])
            self.in_double[i] = float(val[0])
            self.values[name] = val
            return "double", i
        if name in self.values:
            self.values[name] = val
        return None

    def apply_masks(self, m: Mapping[str, Any]) -> None:
        """Digital/analog outputs and the speed slider from one input package's fields."""
        def merge(bits: int, shift: int, mask_key: str, val_key: str) -> int:
            mask = int(m.get(mask_key, 0)) << shift
            return (bits & ~mask) | ((int(m.get(val_key, 0)) << shift) & mask)

        if "standard_digital_output_mask" in m:
            self.digital_out = merge(self.digital_out, 0, "standard_digital_output_mask",
                                     "standard_digital_output")
        if "configurable_digital_output_mask" in m:
            self.digital_out = merge(self.digital_out, 8, "configurable_digital_output_mask",
                                     "configurable_digital_output")
        if "tool_digital_output_mask" in m:
            self.digital_out = merge(self.digital_out, 16, "tool_digital_output_mask",
                                     "tool_digital_output")
        if m.get("speed_slider_mask"):
            f = float(m.get("speed_slider_fraction", 1.0))
            if math.isfinite(f):
                self.speed_fraction = min(max(f, 0.0), 1.0)
        amask = int(m.get("standard_analog_output_mask", 0))
        for i in (0, 1):
            if amask & (1 << i):
                self.analog_out[i] = float(m.get(f"standard_analog_output_{i}", 0.0))

    # -- once per packet
    def refresh(self, *, t: float, robot: Any, wrench: np.ndarray,
                force_error: CurrentForceError | None, robot_mode: int, safety_mode: int,
                runtime_state: int, program_running: bool, emergency: bool) -> None:
        """Copy the state into the time-varying outputs. ``robot`` has ``pose``, ``speed``,
        ``target`` (the :class:`~semiactive.models.robot.SpeedLRobot`); ``wrench`` is the
        measured base-frame wrench; ``force_error`` is applied to ``actual_TCP_force``
        (CB3) if given."""
        v = self.values
        v["timestamp"] = (t,)
        pose = tuple(robot.pose.tolist())
        v["actual_TCP_pose"] = pose
        v["target_TCP_pose"] = pose
        v["actual_TCP_speed"] = tuple(robot.speed.tolist())
        v["target_TCP_speed"] = tuple(robot.target.tolist())
        v["ft_raw_wrench"] = tuple(wrench.tolist())
        if force_error is not None:
            wrench = wrench + force_error.at(t)
        v["actual_TCP_force"] = tuple(wrench.tolist())
        v["tcp_force_scalar"] = (float(np.linalg.norm(wrench[:3])),)
        v["robot_mode"] = (robot_mode,)
        v["runtime_state"] = (runtime_state,)
        powered = robot_mode > ROBOT_MODE_POWER_OFF
        v["robot_status_bits"] = ((ROBOT_BIT_POWER_ON if powered else 0)
                                  | (ROBOT_BIT_PROGRAM_RUNNING if program_running else 0),)
        bits = 0
        if safety_mode == SAFETY_MODE_PROTECTIVE_STOP:
            bits |= SAFETY_BIT_PROTECTIVE_STOPPED
        if emergency:
            bits |= SAFETY_BIT_EMERGENCY_STOPPED
        if safety_mode == SAFETY_MODE_NORMAL and not emergency:
            bits |= SAFETY_BIT_NORMAL
        v["safety_status_bits"] = (bits,)
        v["safety_mode"] = (safety_mode,)
        v["safety_status"] = (safety_mode,)
        v["target_speed_fraction"] = (self.speed_fraction,)
        v["actual_digital_output_bits"] = (self.digital_out,)
        v["standard_analog_output0"] = (self.analog_out[0],)
        v["standard_analog_output1"] = (self.analog_out[1],)
