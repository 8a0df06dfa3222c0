"""Blocks and the port/block vocabulary."""

from .block import Block, ModelError, Parameter
from .ports import PortRef, Quantity

__all__ = ["Block", "ModelError", "Parameter", "PortRef", "Quantity"]
