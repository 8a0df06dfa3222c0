"""Every registered system's short run is bit for bit what it was before the restructuring
(issue 16: move and split, keep every result). The hashes in tests/data/run_hashes.json were
recorded before the move with `python tests/test_run_hashes.py --record`; a change of physics
records them anew in its own commit, saying why. A system may have several recorded hashes, one
per machine class, where its numbers pass through OpenBLAS (whose kernel follows the CPU): impact's
friction compensator is a least-squares fit, 3e-8 apart between the Haswell/Zen kernel (AVX2) and
the SkylakeX one (AVX-512), so its runs are bit for bit per kernel, not across them."""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

HASHES = Path(__file__).parent / "data" / "run_hashes.json"
T_END = {"rotor_pd": 0.2, "joint_step": 0.05, "arm_free_swing": 0.05, "joint_torque": 0.02, "impact": 0.02,
         "joint_adaptive": 0.02, "collision": 0.01, "z_sine_baffle": 0.01}


def run_hash(system: str) -> str:
    """sha256 of a short run's time, every signal (sorted by name) and the final state, in the
    compiled VM engine (no generated C: the same bits on any x86-64 machine)."""
    from jointsim.experiments.registry import load

    module = load(system)
    r = module.build().simulate(t_end=T_END[system], native=False)
    h = hashlib.sha256(np.ascontiguousarray(r.time).tobytes())
    for name in sorted(r.signals):
        h.update(name.encode())
        h.update(np.ascontiguousarray(r.signals[name], dtype=float).tobytes())
    h.update(np.ascontiguousarray(r.final_state, dtype=float).tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("system", list(T_END))
def test_short_run_is_bit_for_bit_the_recorded_one(system):
    recorded = json.loads(HASHES.read_text())[system]
    assert run_hash(system) in (recorded if isinstance(recorded, list) else [recorded]), \
        f"{system}: results changed (see this file's docstring)"


if __name__ == "__main__" and "--record" in sys.argv:
    HASHES.write_text(json.dumps({s: run_hash(s) for s in T_END}, indent=2) + "\n")
    print(f"wrote {HASHES}")
