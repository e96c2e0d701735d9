"""mmr: the shared runtime of the multimodal recognition system.

Message schemas, the Zenoh transport wrapper, config loading, the component base, the launcher, the
simulator and the inspection tool live here; the `mmr` command is `mmr.cli`.
"""

__version__ = "0.1.0"
