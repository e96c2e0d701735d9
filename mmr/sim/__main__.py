"""`python -m mmr.sim etc/sim.toml`: the simulated robot (see mmr.sim.component)."""

from mmr.sim.component import SimComponent

if __name__ == "__main__":
    raise SystemExit(SimComponent.main())
