"""Agents: protocol, registry and built-in agents."""
