"""The agent: the law (pure math), the sans-io agent core, and (in `agents.process`) its zenoh shell."""
