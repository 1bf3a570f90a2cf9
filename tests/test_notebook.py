"""docs/quickstart.ipynb runs top to bottom (nbclient, a real kernel) and shows what it says."""

from __future__ import annotations

from pathlib import Path

import pytest

pytestmark = pytest.mark.processes

NOTEBOOK = Path(__file__).resolve().parents[1] / "docs" / "quickstart.ipynb"


def _text(cell: dict[str, object]) -> str:
    out = []
    for o in cell.get("outputs", []):  # type: ignore[attr-defined]
        out.append(o.get("text", "") or o.get("data", {}).get("text/plain", ""))
    return "".join(out)


def test_the_quickstart_notebook_runs_and_shows_its_results(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every cell runs without an error: 479 broadcasts, the swarm equal to the simulation bit for
    bit (with and without 10% drops), verified, and the paper's figures as images."""
    import nbclient
    import nbformat

    monkeypatch.setenv("TMPDIR", str(tmp_path))  # where etswarm.run puts its recordings
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()  # fmt: skip
    code = [c for c in nb.cells if c.cell_type == "code"]
    texts = [_text(c) for c in code]
    assert "broadcasts: 479" in texts[1]
    assert "(601, 5, 3)" in texts[2]
    assert "the same event times bit for bit: True" in texts[5] and "'ok': True" in texts[5]
    assert "processes agree: True" in texts[6] and "total" in texts[6]
    images = [c for c in code if any("image/png" in o.get("data", {}) for o in c.outputs)]
    assert len(images) == 3  # Figure 2 (trajectories), Figure 4 (triggers), the error curves
