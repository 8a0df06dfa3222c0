"""Translational elements with the names, parameters, flanges and sign conventions of MSL 4.0
``Modelica.Mechanics.Translational`` (../shared/msl/README.md): positions ``s`` [m], forces
``f`` [N]; joined at nodes with ``Diagram.connect``, their causality derived by systems.network."""

from __future__ import annotations

from typing import Any

from .acausal import (
    TRANSLATIONAL,
    AbsoluteSensorBase,
    BrakeBase,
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
)
from .block import Parameter


class Fixed(FixedBase):
    """A flange fixed at the position s0 (MSL Translational.Components.Fixed)."""

    domain = TRANSLATIONAL


class Mass(InertiaBase):
    """A sliding mass of length L: m dv/dt = flange_a.f + flange_b.f, flange_b.s - flange_a.s = L,
    s its centre; start values s_start, v_start (MSL Translational.Components.Mass)."""

    domain = TRANSLATIONAL

    def extra_parameters(self) -> tuple[Parameter, ...]:
        return (Parameter("L", 0.0, "m", "length of the mass", lower=0.0),)

    def length(self, p: dict[str, Any]) -> Any:
        return p["L"]


class Spring(SpringBase):
    """A linear spring: f = c (s_rel - s_rel0) (MSL Components.Spring)."""

    domain = TRANSLATIONAL


class Damper(DamperBase):
    """A linear damper: f = d v_rel (MSL Components.Damper)."""

    domain = TRANSLATIONAL


class SpringDamper(SpringDamperBase):
    """A spring and a damper in parallel: f = c (s_rel - s_rel0) + d v_rel (MSL Components.SpringDamper)."""

    domain = TRANSLATIONAL


class Force(EffortSourceBase):
    """A force from the signal input ``f`` on ``flange``, its reaction on the support (MSL Sources.Force)."""

    domain = TRANSLATIONAL


class Speed(SpeedSourceBase):
    """The flange's speed follows ``v_ref`` through a first-order filter of f_crit (MSL Sources.Speed)."""

    domain = TRANSLATIONAL
    reference = "v_ref"


class Position(PositionSourceBase):
    """The flange's position follows ``s_ref`` through a second-order filter of f_crit (MSL Sources.Position)."""

    domain = TRANSLATIONAL
    reference = "s_ref"


class Brake(BrakeBase):
    """Friction between the rigidly joined flanges and the support, pressed by fn_max * f_normalized
    (MSL Translational.Components.Brake; cgeo dimensionless)."""

    domain = TRANSLATIONAL


class SupportFriction(SupportFrictionBase):
    """Friction from the table ``f_pos`` (v -> f), breakaway peak * f_pos(0) (MSL Components.SupportFriction)."""

    domain = TRANSLATIONAL

    def __init__(self, name: str, f_pos: Any = ((0.0, 1.0),), use_support: bool = False, **params: Any) -> None:
        super().__init__(name, table=f_pos, use_support=use_support, **params)


class PositionSensor(AbsoluteSensorBase):
    """The flange's absolute position as output ``s`` (MSL Sensors.PositionSensor)."""

    domain = TRANSLATIONAL
    what = "pos"


class SpeedSensor(AbsoluteSensorBase):
    """The flange's absolute speed as output ``v`` (MSL Sensors.SpeedSensor)."""

    domain = TRANSLATIONAL
    what = "vel"


class ForceSensor(FlowSensorBase):
    """The force flange_a.f through a rigid cut as output ``f`` (MSL Sensors.ForceSensor)."""

    domain = TRANSLATIONAL


class RelPositionSensor(RelativeSensorBase):
    """flange_b.s - flange_a.s as output ``s_rel`` (MSL Sensors.RelPositionSensor)."""

    domain = TRANSLATIONAL
    what = "pos"


class RelSpeedSensor(RelativeSensorBase):
    """flange_b.v - flange_a.v as output ``v_rel`` (MSL Sensors.RelSpeedSensor)."""

    domain = TRANSLATIONAL
    what = "vel"


class PositionToForceAdaptor(MotionAdaptorBase):
    """A causal model's position ``s`` and velocity ``v`` move ``flange``; output ``f``: the force the
    network exerts on it (MSL Components.GeneralPositionToForceAdaptor, no acceleration input)."""

    domain = TRANSLATIONAL


class ForceToPositionAdaptor(EffortAdaptorBase):
    """A causal model's force ``f`` acts on ``flange``; outputs its position ``s`` and velocity ``v``
    (MSL Components.GeneralForceToPositionAdaptor)."""

    domain = TRANSLATIONAL
