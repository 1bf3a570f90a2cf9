"""The agent: the law (pure math), the sans-io agent core, and (in
`etswarm.agents.process`) its zenoh shell."""

from etswarm.bus.native import extend

# The modules `make native` compiles (etswarm.bus.build); each runs compiled only while its build
# is current (etswarm.bus.native).
COMPILED = (
    "law",
    "lookahead",
    "vectors",
    "acceptance",
    "config",
    "report",
    "core",
    "runtime",
    "driver",
    "virtual",
    "realtime",
    "node",
)
extend(__path__, __name__)  # the compiled law and core, when built from these sources
