"""Typed, validated trial configuration (pydantic v2 models, frozen).

One YAML file per environment (``config/*.yaml``). Every quantity is SI (m, s, N, kg); each
field's description states its unit. Unknown keys, wrong types, out-of-range values and
non-finite numbers are refused; so is a value beyond a cell limit (:mod:`.limits`). The YAML
key ``lambda`` is the attribute ``lam`` (a Python keyword). Build configs with
:func:`semiactive.config.load` / :func:`~semiactive.config.from_dict`, which turn every
refusal into a one-line :class:`~semiactive.config.ConfigError` naming the file and the key.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationInfo,
    model_validator,
)

from semiactive.config import rules
from semiactive.config.errors import short
from semiactive.config.limits import NO_CELL, CellLimits
from semiactive.config.sensor_fault import parse_sensor_fault


# ---------------------------------------------------------------- value types
def _number(v: Any) -> float:
    """A YAML number as float. YAML 1.1 reads ``1e5`` as a string: plain numbers in strings
    are accepted. NaN, booleans and integers beyond the float range are refused."""
    if isinstance(v, str):
        text = v.strip().lower().replace(".inf", "inf")
        try:
            v = float(text)
        except ValueError:
            raise ValueError(f"expected a number, got {short(v)}") from None
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"expected a number, got {short(v)}")
    try:
        out = float(v)
    except OverflowError:
        raise ValueError("number out of range") from None
    if math.isnan(out):
        raise ValueError("NaN is not allowed")
    return out


def _finite(v: float) -> float:
    if not math.isfinite(v):
        raise ValueError(f"must be finite, got {v}")
    return v


def _integer(v: Any) -> int:
    if isinstance(v, float) and v.is_integer():
        return int(v)
    if isinstance(v, bool) or not isinstance(v, int):
        raise ValueError(f"expected an integer, got {short(v)}")
    return v


def _boolean(v: Any) -> bool:
    if not isinstance(v, bool):
        raise ValueError(f"expected true/false, got {short(v)}")
    return v


def _string(v: Any) -> str:
    if not isinstance(v, str):
        raise ValueError(f"expected a string, got {short(v)}")
    return v


def _sequence(v: Any) -> Any:
    if not isinstance(v, (list, tuple)):
        raise ValueError(f"expected a list, got {short(v)}")
    return v


Num = Annotated[float, BeforeValidator(_number), AfterValidator(_finite)]
NumOrInf = Annotated[float, BeforeValidator(_number)]
Int = Annotated[int, BeforeValidator(_integer)]
Bool = Annotated[bool, BeforeValidator(_boolean)]
Str = Annotated[str, BeforeValidator(_string)]
Numbers = Annotated[tuple[Num, ...], BeforeValidator(_sequence)]


def _length(n: int):
    def check(v: tuple) -> tuple:
        if len(v) != n:
            raise ValueError(f"expected {n} numbers, got {len(v)}")
        return v
    return AfterValidator(check)


def _sensor_fault(v: str) -> str:
    parse_sensor_fault(v)  # ValueError: one line naming the bad part
    return v.strip()


def _unit_vector(v: tuple[float, ...]) -> tuple[float, ...]:
    norm = math.sqrt(sum(a * a for a in v))
    if norm < 1e-9:
        raise ValueError("must be a non-zero vector")
    return tuple(a / norm for a in v)


def _positive_items(v: tuple[float, ...]) -> tuple[float, ...]:
    for i, a in enumerate(v):
        if a <= 0:
            raise ValueError(f"item {i} must be > 0, got {a}")
    return v


def _rotation(v: tuple) -> tuple:
    if len(v) != 3 or any(len(row) != 3 for row in v):
        raise ValueError("expected a 3x3 matrix")
    r = np.array(v, dtype=float)
    if not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
        raise ValueError("must be a proper rotation matrix")
    return v


def _f(default: Any, help: str, **bounds: Any) -> Any:
    return Field(default, description=help, **bounds)


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


# ---------------------------------------------------------------- sections
class ControllerConfig(_Section):
    """The paper's gains, eq. (3), (7), (9) and the admittance step."""

    mass: Num = _f(10.0, "M, virtual mass of the admittance step [kg]", gt=0.0, le=1e4)
    kp1: Num = _f(1000.0, "position P gain, free motion [N/m]", ge=0.0)
    kd: Num = _f(10.0, "position D gain, free motion [N s/m]", ge=0.0)
    kp2: Num = _f(10.0, "force P gain, contact [-]", ge=0.0)
    bf: Num = _f(50.0, "fixed damping gain in contact [N s/m]", ge=0.0)
    lam: Num = Field(20000.0, alias="lambda", ge=0.0, description=(
        "semi-active damping gain lambda [N s/m^2]; 0 gives eq. (3) (YAML key 'lambda')"))
    bv_max: NumOrInf = _f(math.inf, "saturation of the virtual damping b_v, eq. (7) [N s/m]; "
                          ".inf: none", ge=0.0)
    force_setpoint: Num = _f(10.0, "F_d [N]", gt=0.0)
    velocity_source: Literal["command", "measured"] = _f(
        "command", "xdot in the damping terms: command (the admittance's own velocity, no "
        "robot lag in the loop) or measured (reported TCP speed)")
    integrator: Literal["explicit", "semi-implicit"] = _f(
        "semi-implicit", "admittance velocity update: explicit (forward Euler) or semi-implicit "
        "(damping at the new speed, monotone for any damping; needs velocity_source command)")
    law: Literal["paper", "scheduled"] = _f(
        "paper", "contact damping: paper (b_f + semi-active b_v, eq. 9) or scheduled (the "
        "damping placing the sampled loop's poles at the learned stiffness, from "
        "trial.stiffness_range; b_f unused; the semi-active b_v added; core/schedule.py)")


class LearningConfig(_Section):
    """Online estimation of the environment stiffness (and damping) for x_fd = F_d / k."""

    method: Literal["lbfgs", "rls", "known", "fixed", "none"] = _f(
        "lbfgs", "lbfgs (paper), rls, known (truth, simulation only), fixed, none")
    variant: Literal["windowed", "paper"] = _f(
        "windowed", "Algorithm 1 for method lbfgs: windowed (rescaled windowed cost, used once "
        "trusted) or paper (as written: one-sample cost, raw z, B0 = I, weak Wolfe, k_hat in "
        "x_fd every sample)")
    z0: Annotated[Numbers, _length(2)] = _f((50.0, 0.0), "initial [k, b] [N/m, N s/m]")
    delta1: Num = _f(0.1, "Wolfe sufficient-decrease constant", gt=0.0, lt=1.0)
    delta2: Num = _f(0.5, "Wolfe curvature constant", gt=0.0, lt=1.0)
    epsilon: Num = _f(0.1, "L-BFGS gradient-norm tolerance: scaled gradient [N] (windowed), "
                      "raw gradient (paper); estimation/windowed.py, paper.py", gt=0.0)
    window: Int = _f(0, "windowed: contact samples in the cost; 0 = all since contact (1 is "
                     "never trusted; Algorithm 1 as written is variant paper)",
                     ge=0, le=1_000_000)
    memory: Int = _f(5, "L-BFGS memory (pairs)", ge=1, le=100)
    max_iterations: Int = _f(20, "L-BFGS iterations per control cycle", ge=1, le=1000)
    forgetting: Num = _f(0.995, "RLS forgetting factor", gt=0.0, le=1.0)
    offset: Bool = _f(True, "also estimate the surface offset (F = k x + b xdot + c); on by "
                      "default: a detected surface is never exact (docs/sensor.md)")
    stiffness: Num | None = _f(None, "k_e for method fixed [N/m]; default z0[0]", gt=0.0)
    k_min: Num = _f(1.0, "smallest k accepted from the estimator [N/m]", gt=0.0)
    k_max: Num = _f(1.0e7, "largest k accepted from the estimator [N/m]", gt=0.0)
    schedule_rel: Num = _f(0.45, "controller.law scheduled: the learned k sets the damping "
                           "once its 95 % half-width is within this fraction of k [-]",
                           gt=0.0, le=1.0)


class TrialConfig(_Section):
    """Phases and timing of one contact trial."""

    rate_hz: Num = _f(100.0, "control rate [Hz]; at most sensor.rate_hz", ge=1.0, le=10000.0)
    approach_speed: Num = _f(0.03, "approach speed toward the surface [m/s]; at most "
                             "safety.max_speed", gt=0.0)
    approach_accel: Num = _f(0.5, "acceleration of the approach trajectory [m/s^2]", gt=0.0)
    duration: Num = _f(6.0, "time held in contact after first contact [s]", gt=0.0, le=3600.0)
    contact_threshold: Num = _f(1.0, "force that declares contact [N]", gt=0.0)
    release_threshold: Num = _f(0.5, "force below which contact is lost [N]", ge=0.0)
    contact_sigma_k: Num = _f(4.0, "contact at max(contact_threshold, k x tare sigma) [-]",
                              ge=0.0, le=20.0)
    contact_debounce: Int = _f(3, "samples in a row that switch the contact state", ge=1,
                               le=50)
    surface_distance: Num | None = _f(
        None, "known distance start->surface along the axis [m]; null = detect from force",
        gt=0.0)
    max_approach_time: Num = _f(20.0, "give up (workspace) without contact after [s]", gt=0.0,
                                le=600.0)
    retract: Bool = _f(True, "move back to the start pose after the hold")
    retract_speed: Num = _f(0.03, "retract speed [m/s]; at most safety.max_speed", gt=0.0)
    realtime: Bool = _f(False, "run the loop SCHED_FIFO with locked memory if the OS allows "
                        "(said in the plan and trial.json when it does not)")
    stiffness_range: Annotated[Numbers, _length(2), AfterValidator(_positive_items)] | None = \
        _f(None, "what the operator knows of the surface: its stiffness lies in [lo, hi] "
           "[N/m]; null: unknown (check then uses environment.stiffness)")
    max_overshoot_pct: Num = _f(5.0, "the overshoot the approach speed must allow at the "
                                "stiff end of trial.stiffness_range [%]", gt=0.0, le=100.0)


class SafetyConfig(_Section):
    """Limits every command passes through (core/supervisor.py); see docs/cell-limits.md."""

    max_force: Num = _f(150.0, "abort above this contact force [N]", gt=0.0)
    max_speed: Num = _f(0.1, "commanded TCP speed clamp along the axis [m/s]", gt=0.0)
    speed_clamp_cycles: Int = _f(50, "consecutive clamped cycles before speed_limit", ge=1,
                                 le=100_000)
    max_penetration: Num = _f(0.05, "max travel beyond the detected surface [m]", gt=0.0)
    max_travel: Num = _f(0.2, "max travel from the start pose along the axis [m]", gt=0.0)
    stale_periods: Int = _f(3, "sensor_stale after this many periods without a new sample "
                            "(and at least as many sensor periods and 15 ms)", ge=1, le=1000)
    invalid_samples: Int = _f(3, "sensor_invalid after this many bad samples in a row", ge=1,
                              le=1000)
    overrun_cycles: Int = _f(5, "overrun after this many late cycles in a row", ge=1, le=1000)
    sensor_step_ratio: Num = _f(0.5, "sensor_invalid: unexplained force step > this x F_d "
                                "(core/sensor_check.py) [-]", gt=0.0, le=10.0)
    tcp_force_tolerance: Num | None = _f(None, "sensor_invalid: sensor vs actual_TCP_force "
                                         "[N]; null: 20 (cb3), 5 (e-series)", gt=0.0)
    allow_unstable_gains: Bool = _f(False, "run even when `check` calls the gains unstable for "
                                    "environment.stiffness (the operator's estimate)")
    check_stiffness_margin: Num = _f(2.0, "check's nonlinear runs cover environment.stiffness "
                                     "/ m to x m", ge=1.0, le=100.0)
    check_delay_ticks: Num = _f(0.5, "check's nonlinear runs add 0 to this many robot ticks "
                                "to robot.transport_delay (delay uncertainty)", ge=0.0, le=10.0)


class RobotConfig(_Section):
    """The UR arm as driven over RTDE."""

    axis: Annotated[Numbers, _length(3), AfterValidator(_unit_vector)] = _f(
        (0.0, 0.0, -1.0), "contact axis, unit vector in the base frame (normalised on load)")
    profile: Literal["cb3", "e-series"] = _f(
        "cb3", "controller generation: cb3 (125 Hz) or e-series (500 Hz)")
    acceleration: Num = _f(1.5, "speedL acceleration [m/s^2]", gt=0.0)
    speedl_time: Num = _f(0.0, "speedL time argument [s]", ge=0.0, le=1.0)
    stop_deceleration: Num = _f(2.0, "speedStop deceleration [m/s^2]", gt=0.0, le=10.0)
    watchdog_hz: Num = _f(20.0, "RTDE watchdog minimum input frequency [Hz]; at most half "
                          "trial.rate_hz", gt=0.0)
    transport_delay: Num = _f(0.0005, "PC -> controller command delay (simulation) [s]", ge=0.0,
                              le=0.1)
    start_distance: Num = _f(0.03, "mock/sim: start this far before the surface [m]", gt=0.0,
                             le=1.0)


class SensorConfig(_Section):
    """The force/torque sensor: kind, address, scaling, frame, and its simulated behaviour."""

    kind: Literal["sim", "udp", "usb"] = _f(
        "sim", "sim (in-process), udp (Ethernet/Compute Box RDT), usb (DAQ)")
    host: Str | None = _f(None, "UDP sensor address; default: the robot host")
    port: Int = _f(49152, "UDP port", ge=1, le=65535)
    serial_port: Str | None = _f(None, "USB DAQ device, e.g. /dev/ttyACM0")
    sensitivities: Annotated[Numbers, _length(6), AfterValidator(_positive_items)] | None = _f(
        None, "USB: counts per N (Fx,Fy,Fz) and per N m (Tx,Ty,Tz)")
    rate_hz: Num = _f(100.0, "sample rate [Hz]; udp/usb devices at most "
                      f"{rules.DEVICE_MAX_RATE_HZ:g}", ge=1.0, le=10000.0)
    rotation: Annotated[tuple[Numbers, ...], BeforeValidator(_sequence),
                        AfterValidator(_rotation)] = _f(
        ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
        "rotation from sensor frame to base frame (3x3)")
    bias_samples: Int = _f(50, "free-space tare samples: bias, noise, drift (core/tare.py)",
                           ge=3, le=100_000)
    max_noise_ratio: Num = _f(0.1, "refuse: tare sigma > this x force_setpoint", gt=0.0,
                              le=1.0)
    max_drift_ratio: Num = _f(0.1, "refuse: seen drift x trial.duration > this x "
                              "force_setpoint", gt=0.0, le=10.0)
    latency: Num = _f(0.002, "delay from force to received sample [s]: simulated in sim, "
                      "and subtracted (with the filter's delay) to date real samples", ge=0.0,
                      le=0.1)
    lowpass_hz: Num | None = _f(150.0, "low-pass cut-off [Hz], the one filter setting (sim, "
                                "check, device: null, 500, 150, 50, 15, 5, 1.5)", ge=1.0)
    bias: Num = _f(0.0, "simulated constant bias on the contact force [N]")


class EnvironmentConfig(_Section):
    """The truth, used only by ``simulate`` and ``mock``: never read by the controller."""

    model: Literal["kelvin-voigt", "hunt-crossley"] = _f(
        "kelvin-voigt", "kelvin-voigt or hunt-crossley")
    stiffness: Num = _f(500.0, "k_e [N/m] (hunt-crossley: [N/m^n])", gt=0.0)
    damping: Num = _f(5.0, "b_e [N s/m] (hunt-crossley: lambda_h)", ge=0.0)
    exponent: Num = _f(1.5, "hunt-crossley exponent n", gt=0.0, le=10.0)
    force_noise: Num = _f(0.05, "sensor noise std of the delivered samples [N]", ge=0.0)
    force_drift: Num = _f(0.0, "sensor bias drift (temperature) [N/s]", ge=-100.0, le=100.0)
    force_spike: Num = _f(0.0, "one-sample force spikes, random sign [N]", ge=0.0, le=1000.0)
    force_spike_rate: Num = _f(0.0, "mean rate of force spikes [1/s]", ge=0.0, le=1000.0)
    sample_drop: Num = _f(0.0, "probability that a sensor sample is lost [-]", ge=0.0,
                          le=0.99)
    sensor_fault: Annotated[Str, AfterValidator(_sensor_fault)] | None = _f(
        None, "inject a sensor failure: frozen, scale=S or drift=D [N/s], each @T (s of sensor "
        "time) or @contact (docs/sensor.md); simulate and mock only")
    position_noise: Num = _f(0.0, "TCP position noise std [m] (simulation)", ge=0.0)
    shape: Literal["plane", "sphere", "cylinder"] = _f(
        "plane", "surface geometry: plane (possibly tilted), sphere or cylinder (from outside)")
    normal: Annotated[Numbers, _length(3), AfterValidator(_unit_vector)] | None = _f(
        None, "plane: inward unit normal, base frame; default robot.axis (a tilted plate "
        "otherwise)")
    radius: Num = _f(0.15, "sphere/cylinder radius [m]", gt=0.001, le=100.0)
    cylinder_axis: Annotated[Numbers, _length(3), AfterValidator(_unit_vector)] = _f(
        (1.0, 0.0, 0.0), "cylinder axis direction, base frame (its part across robot.axis)")
    friction: Num = _f(0.0, "Coulomb friction coefficient mu of the surface [-]", ge=0.0,
                       le=2.0)
    viscous_friction: Num = _f(0.0, "tangential viscous friction [N s/m]", ge=0.0, le=1e5)


def _waypoints(v: tuple) -> tuple:
    if len(v) > 1000:
        raise ValueError(f"at most 1000 waypoints, got {len(v)}")
    if any(len(w) != 2 for w in v):
        raise ValueError("each waypoint is [x, y] in the task frame [m]")
    return v


class SlideConfig(_Section):
    """Sliding along the surface after the impact (``path`` none: hold still, one axis)."""

    path: Literal["none", "line", "arc", "waypoints"] = _f(
        "none", "none, line, arc or waypoints: the tangential path followed after "
        "trial.duration of contact (docs/sliding.md)")
    speed: Num = _f(0.02, "tangential path speed, at most safety.max_speed [m/s]", gt=0.0)
    accel: Num = _f(0.1, "tangential path acceleration [m/s^2]", gt=0.0, le=10.0)
    heading_deg: Num = _f(0.0, "line/arc: initial direction in the task frame's x-y plane "
                          "[deg from x]", ge=-360.0, le=360.0)
    length: Num = _f(0.08, "line: length [m]", gt=0.0, le=2.0)
    arc_radius: Num = _f(0.05, "arc: radius, positive turns left [m]", ge=-2.0, le=2.0)
    arc_angle_deg: Num = _f(90.0, "arc: swept angle [deg]", gt=0.0, le=360.0)
    waypoints: Annotated[tuple[Annotated[Numbers, BeforeValidator(_sequence)], ...],
                         BeforeValidator(_sequence), AfterValidator(_waypoints)] = _f(
        (), "waypoints: [x, y] offsets from the contact point, task frame [m]")
    x_axis: Annotated[Numbers, _length(3), AfterValidator(_unit_vector)] = _f(
        (1.0, 0.0, 0.0), "task frame x, base frame (made perpendicular to robot.axis, the "
        "task frame z)")
    normal: Literal["fixed", "estimated"] = _f(
        "estimated", "force law along robot.axis (fixed) or along the normal estimated from "
        "the force direction and the travelled path (estimated)")
    normal_tau: Num = _f(0.05, "time constant of the normal estimate's filter [s]", gt=0.0,
                         le=10.0)
    max_tilt_deg: Num = _f(45.0, "stop (workspace) when the normal estimate leaves "
                           "robot.axis by more than this [deg]", gt=0.0, le=80.0)
    max_path_error: Num = _f(0.01, "stop (workspace) when the tool is this far from the path "
                             "in the task plane [m]", gt=0.0, le=0.5)


class SimulationConfig(_Section):
    """The in-process plant."""

    plant: Literal["speedl", "paper"] = _f(
        "speedl", "speedl (UR10 under RTDE speedL) or paper (force-driven mass, no robot)")
    dt: Num = _f(1e-4, "plant integration step [s]", ge=1e-6, le=0.01)
    robot_tick: Num | None = _f(None, "robot controller period [s]; default from profile",
                                gt=0.0, le=0.02)
    start_position: Num = _f(-1.0, "paper plant: initial x [m]")
    seed: Int = _f(1, "random seed for noise", ge=0, le=2**32 - 1)


SECTIONS: dict[str, type[_Section]] = {
    "controller": ControllerConfig, "learning": LearningConfig, "trial": TrialConfig,
    "safety": SafetyConfig, "robot": RobotConfig, "sensor": SensorConfig,
    "environment": EnvironmentConfig, "simulation": SimulationConfig, "slide": SlideConfig,
}


class Config(BaseModel):
    """A whole trial configuration. Validate through :func:`semiactive.config.from_dict`;
    the validation context may carry ``cell`` (:class:`CellLimits`), ``name``, ``origin``
    (dotted key -> where its value came from)."""

    model_config = ConfigDict(extra="forbid", frozen=True, title="semiactive trial config")

    controller: ControllerConfig = Field(default_factory=ControllerConfig)
    learning: LearningConfig = Field(default_factory=LearningConfig)
    trial: TrialConfig = Field(default_factory=TrialConfig)
    safety: SafetyConfig = Field(default_factory=SafetyConfig)
    robot: RobotConfig = Field(default_factory=RobotConfig)
    sensor: SensorConfig = Field(default_factory=SensorConfig)
    environment: EnvironmentConfig = Field(default_factory=EnvironmentConfig)
    simulation: SimulationConfig = Field(default_factory=SimulationConfig)
    slide: SlideConfig = Field(default_factory=SlideConfig)
    _name: str = PrivateAttr("config")
    _cell: CellLimits = PrivateAttr(NO_CELL)
    _origin: dict[str, str] = PrivateAttr(default_factory=dict)

    @model_validator(mode="before")
    @classmethod
    def _apply_cell_defaults(cls, data: Any, info: ValidationInfo) -> Any:
        """Empty sections as {}; a limit the input does not set takes the tighter of its
        default and the cell limit (recorded in the context's ``origin``)."""
        if not isinstance(data, dict):
            return data
        data = {k: ({} if v is None else v) for k, v in data.items()}
        ctx = info.context if isinstance(info.context, dict) else {}
        return rules.tighten_defaults(data, ctx, SECTIONS)

    @model_validator(mode="after")
    def _check(self, info: ValidationInfo) -> Config:
        ctx = info.context if isinstance(info.context, dict) else {}
        self._cell = ctx.get("cell", NO_CELL)
        self._name = ctx.get("name", "config")
        self._origin = dict(ctx.get("origin", {}))
        rules.check(self, self._cell)
        return self

    @property
    def name(self) -> str:
        """The config's name (its file's stem), for trial folders and titles."""
        return self._name

    @property
    def cell_limits(self) -> CellLimits:
        """The cell limits this config was validated against."""
        return self._cell

    def origin(self, dotted: str) -> str:
        """Where the value of ``section.key`` came from: ``--set``, ``cell limits FILE``,
        ``trial config NAME`` or ``default``."""
        if dotted in self._origin:
            return self._origin[dotted]
        section, key = dotted.split(".")
        if key in getattr(self, section).model_fields_set:
            return f"trial config {self._name}"
        return "default"

    def robot_period(self) -> float:
        """Robot controller tick [s]: configured, else 8 ms (CB3) or 2 ms (e-Series)."""
        if self.simulation.robot_tick is not None:
            return self.simulation.robot_tick
        return 0.008 if self.robot.profile == "cb3" else 0.002

    def to_dict(self) -> dict:
        """Plain-data form with YAML key names (``lambda``), for trial.json: lists for tuples,
        ``"inf"`` for an infinite float (JSON has none; it reads back as a number)."""
        return {name: {k: _plain(v) for k, v in getattr(self, name)
                       .model_dump(by_alias=True).items()} for name in SECTIONS}


def _plain(v: Any) -> Any:
    if isinstance(v, (tuple, list)):
        return [_plain(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return v


def field_help() -> dict[str, str]:
    """``section.key`` -> help text with unit, for documentation."""
    return {f"{s}.{f.alias or k}": f.description or ""
            for s, cls in SECTIONS.items() for k, f in cls.model_fields.items()}


def _json_only(v: Any) -> Any:
    """``v`` without entries JSON cannot hold (an infinite default: YAML's ``.inf``)."""
    if isinstance(v, dict):
        return {k: _json_only(x) for k, x in v.items()
                if not (isinstance(x, float) and not math.isfinite(x))}
    if isinstance(v, list):
        return [_json_only(x) for x in v]
    return v


def json_schema() -> dict:
    """The JSON Schema of a trial config file (YAML key names), for editors; strict JSON."""
    schema = _json_only(Config.model_json_schema(by_alias=True))
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    return schema
