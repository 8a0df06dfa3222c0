"""FMU import (FMUBlock) and reference FMUs; export comes in fmus.export."""

from .archive import ArchiveError
from .fmu_block import FMUBlock, FMUError

__all__ = ["ArchiveError", "FMUBlock", "FMUError"]
