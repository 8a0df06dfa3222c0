"""Linearisation, loop margins, passivity, friction identification (later issues)."""
