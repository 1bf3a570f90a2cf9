"""Key expressions, wire messages, zenoh session configuration and fault injection."""
