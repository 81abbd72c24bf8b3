"""The paper's Sec. 4 experiments as one command: ``fairwalk sim``."""
