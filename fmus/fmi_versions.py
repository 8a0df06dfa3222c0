"""What jointsim knows of each FMI version, one value per version that import (FMUBlock, its runtimes,
the C step shim) and export (the modelDescription and the exported C) share: the version string, the
name of the float64 type in calls and XML, the C functions a step makes, the attribute carrying the
token the binary checks, and the status names."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class FMIVersion:
    """One FMI version (FMI 2.0 / 3.0 standard sections on types, the co-simulation step and status)."""

    number: int  # 2 or 3
    name: str  # modelDescription's fmiVersion
    real: str  # the float64 type: the name in fmi?Set<real> and the XML element
    integer: str  # the 32-bit integer type
    token: str  # the modelDescription attribute the binary checks: guid (2.0), instantiationToken (3.0)
    status: tuple[str, ...]  # fmi?Status by value

    @property
    def set_real(self) -> str:
        return f"fmi{self.number}Set{self.real}"

    @property
    def get_real(self) -> str:
        return f"fmi{self.number}Get{self.real}"

    @property
    def do_step(self) -> str:
        return f"fmi{self.number}DoStep"

    @property
    def step_calls(self) -> tuple[str, str, str]:
        """The three calls of one communication step, in order: set the inputs, step, get the outputs."""
        return self.set_real, self.do_step, self.get_real

    def status_name(self, status: int) -> str:
        return self.status[status] if 0 <= status < len(self.status) else str(status)


FMI2 = FMIVersion(2, "2.0", "Real", "Integer", "guid", ("OK", "Warning", "Discard", "Error", "Fatal", "Pending"))
FMI3 = FMIVersion(3, "3.0", "Float64", "Int32", "instantiationToken", ("OK", "Warning", "Discard", "Error", "Fatal"))
VERSIONS: dict[int | str, FMIVersion] = {2: FMI2, 3: FMI3, "2.0": FMI2, "3.0": FMI3}
