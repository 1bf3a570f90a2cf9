"""Fault injection (docs/design.md): plans, their reading, and the receiver-side inbox."""
