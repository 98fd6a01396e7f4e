"""The real TORCS simulator as ``mixgail/Torcs-v0`` (see docs/torcs.md)."""
