"""Secure runs: credentials, the router's access control and TLS certificates, in zenoh's formats."""
