"""The graph-store agent (`python -m agents.dsr_bridge etc/dsr_bridge.toml`); see agent.py."""
