"""Rotational elements with the names, parameters, flanges and sign conventions of MSL 4.0
``Modelica.Mechanics.Rotational`` (../shared/msl/README.md): joined at nodes with
``Diagram.connect``, their causality derived by systems.network."""

from __future__ import annotations

from typing import Any

from .acausal import (
    ROTATIONAL,
    AbsoluteSensorBase,
    BrakeBase,
    ClutchBase,
    DamperBase,
    EffortAdaptorBase,
    EffortSourceBase,
    FixedBase,
    FlowSensorBase,
    InertiaBase,
    MotionAdaptorBase,
    PositionSourceBase,
    RelativeSensorBase,
    SpeedSourceBase,
    SpringBase,
    SpringDamperBase,
    SupportFrictionBase,
    WithSupport,
)
from .block import Parameter


class Fixed(FixedBase):
    """A flange fixed at the angle phi0 (MSL Rotational.Components.Fixed)."""

    domain = ROTATIONAL


class Inertia(InertiaBase):
    """A rotating body: J dw/dt = flange_a.tau + flange_b.tau; start values phi_start, w_start
    (MSL Rotational.Components.Inertia)."""

    domain = ROTATIONAL


class Spring(SpringBase):
    """A linear torsional spring: tau = c (phi_rel - phi_rel0) (MSL Components.Spring)."""

    domain = ROTATIONAL


class Damper(DamperBase):
    """A linear torsional damper: tau = d w_rel (MSL Components.Damper)."""

    domain = ROTATIONAL


class SpringDamper(SpringDamperBase):
    """A spring and a damper in parallel: tau = c (phi_rel - phi_rel0) + d w_rel (MSL Components.SpringDamper)."""

    domain = ROTATIONAL


class IdealGear(WithSupport):
    """A lossless gear: flange_a.phi - support.phi = ratio (flange_b.phi - support.phi), and
    flange_a.tau * ratio + flange_b.tau = 0 (MSL Components.IdealGear)."""

    domain = ROTATIONAL

    def __init__(self, name: str, use_support: bool = False, **params: Any) -> None:
        self.parameters = (Parameter("ratio", 1.0, "1", "transmission ratio (flange_a.phi / flange_b.phi)",
                                     check=lambda a: "must not be 0" if float(a) == 0 else None),)
        super().__init__(name, use_support=use_support, **params)

    def declare(self) -> None:
        self.add_pin("flange_a")
        self.add_pin("flange_b")
        self.declare_support()

    def rigid(self, p: dict[str, Any]) -> list[tuple[dict[str, Any], Any]]:
        return [({"flange_a": 1.0, "flange_b": -p["ratio"], "support": p["ratio"] - 1.0}, 0.0)]


class Torque(EffortSourceBase):
    """A torque from the signal input ``tau`` on ``flange``, its reaction on the support
    (MSL Sources.Torque)."""

    domain = ROTATIONAL


class Speed(SpeedSourceBase):
    """The flange's speed follows ``w_ref`` through a first-order filter of f_crit (MSL Sources.Speed)."""

    domain = ROTATIONAL
    reference = "w_ref"


class Position(PositionSourceBase):
    """The flange's angle follows ``phi_ref`` through a second-order filter of f_crit (MSL Sources.Position)."""

    domain = ROTATIONAL
    reference = "phi_ref"


class Clutch(ClutchBase):
    """Friction between two flanges pressed by fn_max * f_normalized; mode -1 / 0 / 1 / 2 (MSL Clutch)."""

    domain = ROTATIONAL


class Brake(BrakeBase):
    """Friction between the rigidly joined flanges and the support, pressed by fn_max * f_normalized
    (MSL Components.Brake)."""

    domain = ROTATIONAL


class BearingFriction(SupportFrictionBase):
    """Bearing friction from the table ``tau_pos`` (w -> tau), breakaway peak * tau_pos(0)
    (MSL Components.BearingFriction)."""

    domain = ROTATIONAL

    def __init__(self, name: str, tau_pos: Any = ((0.0, 1.0),), use_support: bool = False, **params: Any) -> None:
        super().__init__(name, table=tau_pos, use_support=use_support, **params)


class AngleSensor(AbsoluteSensorBase):
    """The flange's absolute angle as output ``phi`` (MSL Sensors.AngleSensor)."""

    domain = ROTATIONAL
    what = "pos"


class SpeedSensor(AbsoluteSensorBase):
    """The flange's absolute speed as output ``w`` (MSL Sensors.SpeedSensor)."""

    domain = ROTATIONAL
    what = "vel"


class TorqueSensor(FlowSensorBase):
    """The torque flange_a.tau through a rigid cut as output ``tau`` (MSL Sensors.TorqueSensor)."""

    domain = ROTATIONAL


class RelAngleSensor(RelativeSensorBase):
    """flange_b.phi - flange_a.phi as output ``phi_rel`` (MSL Sensors.RelAngleSensor)."""

    domain = ROTATIONAL
    what = "pos"


class RelSpeedSensor(RelativeSensorBase):
    """flange_b.w - flange_a.w as output ``w_rel`` (MSL Sensors.RelSpeedSensor)."""

    domain = ROTATIONAL
    what = "vel"


class AngleToTorqueAdaptor(MotionAdaptorBase):
    """A causal model's angle ``phi`` and speed ``w`` move ``flange``; output ``tau``: the torque the
    network exerts on it (MSL Components.GeneralAngleToTorqueAdaptor, no acceleration input)."""

    domain = ROTATIONAL


class TorqueToAngleAdaptor(EffortAdaptorBase):
    """A causal model's torque ``tau`` acts on ``flange``; outputs its angle ``phi`` and speed ``w``
    (MSL Components.GeneralTorqueToAngleAdaptor)."""

    domain = ROTATIONAL
