"""The agent: the law (pure math), the sans-io agent core, and (in
`etswarm.agents.process`) its zenoh shell."""

from etswarm.bus.native import extend

extend(__path__, __name__)  # the compiled law and core, when built from these sources (bus/native.py)
