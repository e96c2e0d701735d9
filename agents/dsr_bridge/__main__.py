"""`python -m agents.dsr_bridge etc/dsr_bridge.toml`: runs the graph-store agent."""

from agents.dsr_bridge.agent import DsrBridge

if __name__ == "__main__":
    raise SystemExit(DsrBridge.main())
