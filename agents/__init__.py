"""The agent: the law (pure math), the sans-io agent core, and (in `agents.process`) its zenoh shell."""

from bus.native import extend

extend(__path__, "agents")  # the compiled law and core, when built from these sources (bus/native.py)
