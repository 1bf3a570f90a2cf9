"""The wheel (issue 27, item 1): built with `python -m build`, installed into a fresh venv outside
the checkout, it puts `etswarm` alone of ours into site-packages, and `etswarm run paper-g1` and
the API run from there.

The fresh venv takes the third-party dependencies from this checkout's venv (a .pth line naming its
site-packages, which Python adds to the path without running its .pth files, so the checkout's
editable etswarm is not seen): installing numpy, zenoh, matplotlib and the rest afresh would cost
minutes of the suite and test pip, not etswarm. The test checks that `etswarm` is imported from
the fresh venv's site-packages.
"""

from __future__ import annotations

import json
import site
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

pytestmark = [pytest.mark.processes, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]

API = """
import etswarm, numpy as np
t = etswarm.Topology.load('paper-g1')
r = etswarm.simulate(t, x0_seed=0)
print(r.total_broadcasts)
s = etswarm.run(t, x0_seed=0, out='api-run')
print(s.events.tobytes() == r.events.tobytes(), s.verification['ok'], etswarm.__file__)
"""


def _run(argv: list[str], cwd: Path, timeout: float = 300) -> str:
    out = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, f"{argv}: {out.returncode}\n{out.stdout[-2000:]}\n{out.stderr[-2000:]}"
    return out.stdout


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """(the wheel, the fresh venv, a working folder outside the checkout)."""
    tmp = tmp_path_factory.mktemp("wheel")
    dist = tmp / "dist"
    # --no-isolation: the build uses this venv's setuptools instead of fetching one
    _run([sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir", str(dist)], ROOT)
    (wheel,) = dist.glob("etswarm-*.whl")
    venv = tmp / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp)
    _run([sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python"), "install", "--quiet",
          "--no-deps", str(wheel)], tmp)  # fmt: skip
    where = "import sysconfig; print(sysconfig.get_paths()['purelib'])"
    purelib = Path(_run([str(venv / "bin" / "python"), "-c", where], tmp).strip())
    ours = [sysconfig.get_paths()["purelib"], *site.getsitepackages()]
    (purelib / "_etswarm_test_dependencies.pth").write_text("".join(f"{p}\n" for p in dict.fromkeys(ours)))
    work = tmp / "work"
    work.mkdir()
    return wheel, venv, work


def test_the_wheel_holds_etswarm_alone(installed: tuple[Path, Path, Path]) -> None:
    """Every file of the wheel is under etswarm/ or its dist-info, and the command is `etswarm`."""
    wheel, venv, _ = installed
    names = zipfile.ZipFile(wheel).namelist()
    assert {n.split("/")[0] for n in names} == {"etswarm", "etswarm-0.1.0.dist-info"}
    assert "etswarm/api/run.py" in names and "etswarm/topology/builtin/paper-g1.yaml" in names
    assert "etswarm/bus/threadstate.c" in names  # python -m etswarm.bus.build compiles the kernel there
    entry = zipfile.ZipFile(wheel).read("etswarm-0.1.0.dist-info/entry_points.txt").decode()
    assert "etswarm = etswarm.cli.main:main" in entry
    purelib = next((venv / "lib").glob("python3*/site-packages"))
    mine = ("_etswarm_test", "__pycache__")  # the test's own .pth
    ours = sorted(p.name for p in purelib.iterdir() if not p.name.startswith(mine))
    assert ours == ["etswarm", "etswarm-0.1.0.dist-info"]
    assert (venv / "bin" / "etswarm").is_file()


def test_the_installed_command_runs_the_swarm(installed: tuple[Path, Path, Path]) -> None:
    """`etswarm run paper-g1` from the fresh venv, outside the checkout: 479 broadcasts, verified;
    `--version` tells a pip user how to get the compiled kernel."""
    _, venv, work = installed
    version = " ".join(_run([str(venv / "bin" / "etswarm"), "--version"], work).split())
    assert "kernel: pure (not built: pip install mypy, then python -m etswarm.bus.build" in version
    argv = ["run", "paper-g1", "--x0-seed", "0", "--json", "--out", "cli-run"]
    out = _run([str(venv / "bin" / "etswarm"), *argv], work)
    summary = json.loads(out)
    assert summary["total_broadcasts"] == 479 and summary["verification"]["ok"] is True
    assert (work / "cli-run" / "recording.mcap").is_file()


def test_the_installed_api_runs_both_clocks(installed: tuple[Path, Path, Path]) -> None:
    """The API from the fresh venv: simulate gives 479, run on the virtual clock the same events
    bit for bit, and etswarm comes from the venv's site-packages."""
    _, venv, work = installed
    lines = _run([str(venv / "bin" / "python"), "-c", API], work).split()
    assert lines[0] == "479" and lines[1:3] == ["True", "True"]
    assert Path(lines[3]).is_relative_to(venv) and "site-packages" in lines[3]
