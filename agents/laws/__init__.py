"""The triggering laws an agent can run, behind one seam (:mod:`etswarm.agents.laws.base`).

``dynamic`` is the paper's law and the default; each law is its own module with its formula and
its source (docs/design.md, Trigger laws). :func:`etswarm.agents.laws.registry.make_law` builds
an agent's law from its configuration.
"""

from etswarm.bus.native import extend

# The modules `make native` compiles (etswarm.bus.build); each runs compiled only while its build
# is current (etswarm.bus.native).
COMPILED = (
    "base",
    "dynamic",
    "static",
    "threshold",
    "periodic",
    "petc",
    "registry",
)
extend(__path__, __name__)  # the compiled laws, when built from these sources
