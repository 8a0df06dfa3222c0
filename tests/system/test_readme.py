"""The README's Python examples run as written and print what their comments say."""

import contextlib
import io
import re
from pathlib import Path

README = Path(__file__).resolve().parents[2] / "README.md"


def test_readme_python_blocks_run_and_print_what_they_promise(tmp_path, monkeypatch):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert len(blocks) >= 2
    monkeypatch.chdir(tmp_path)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile("\n".join(blocks), str(README), "exec"), {})
    printed = out.getvalue()
    assert re.search(r"^0\.666\d* rad$", printed, flags=re.M)
    assert "10.000 rad/s, rotor 500.0 rad/s" in printed  # the acausal drive train: 50 N.m on 5 N.m.s/rad
    assert "worst PM 51.55 deg at 3.085 Hz" in printed and "stable" in printed
    assert (tmp_path / "servo.fmu").stat().st_size > 1000
