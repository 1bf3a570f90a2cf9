"""Names for plain data: what JSON and msgpack carry, with no wire and no validation attached."""

from __future__ import annotations

from typing import Any

# A decoded JSON or msgpack object: a message's fields, a document of the run, a summary.
JSONObject = dict[str, Any]
