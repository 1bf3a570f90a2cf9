"""Initial states (docs/design.md, "Initial states"): from a seed, or from a JSON file.

Both give an array of shape (n, d), rows in the file's agent order.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from etswarm.topology.errors import TopologyError
from etswarm.topology.limits import MAX_MAGNITUDE, magnitude_ok
from etswarm.topology.load import read_text_bounded
from etswarm.topology.model import FloatArray, Topology


def initial_states(topology: Topology, seed: int) -> FloatArray:
    """``default_rng(seed).uniform(-1, 1, size=(n, d))``, rows in the file's agent order."""
    return np.random.default_rng(seed).uniform(-1.0, 1.0, size=(topology.n, topology.dimension))


def load_initial_states(path: Path, topology: Topology) -> FloatArray:
    """The JSON object ``{agent: [d floats]}`` at ``path`` as an (n, d) array.

    Raises TopologyError (one line, naming ``--x0 path`` and the item) for a file that is
    missing, too large, not JSON, or that misses, adds or mis-sizes an agent's state.
    """
    label = f"--x0 {path}"
    if not path.is_file():
        raise TopologyError(f"{label}: cannot read ({'not a file' if path.exists() else 'no such file'})")
    text = read_text_bounded(path, label)  # the file size limit, before reading
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise TopologyError(f"{label}: not valid JSON (line {exc.lineno})") from None
    except ValueError as exc:  # an integer of more than 4300 digits
        raise TopologyError(f"{label}: a number cannot be read ({str(exc).split(';')[0]})") from None
    except RecursionError:
        raise TopologyError(f"{label}: nested too deeply to be an initial state") from None
    if not isinstance(data, dict):
        raise TopologyError(f"{label}: expected a JSON object {{agent: [floats]}}")
    x0 = np.zeros((topology.n, topology.dimension))
    for extra in data:
        if extra not in topology.agents:
            raise TopologyError(f"{label}: unknown agent '{extra}'")
    for i, agent in enumerate(topology.agents):
        if agent not in data:
            raise TopologyError(f"{label}: no initial state for agent '{agent}'")
        row = data[agent]
        if (
            not isinstance(row, list)
            or len(row) != topology.dimension
            # abs() of an int of any size compares exactly; NaN compares false: no overflow here
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in row)
            or not all(magnitude_ok(v) for v in row)
        ):
            raise TopologyError(
                f"{label}: agent '{agent}' needs {topology.dimension} finite numbers "
                f"of magnitude at most {MAX_MAGNITUDE:g}"
            )
        x0[i] = row
    return x0
