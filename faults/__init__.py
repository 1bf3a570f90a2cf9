"""Fault injection (DESIGN section 7): plans, their reading, and the receiver-side inbox."""
