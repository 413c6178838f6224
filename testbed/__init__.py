"""UAV velocity-planning testbed: speed-only multi-UAV collision avoidance under uncertainty.

The method follows Alejo, Conde, Cobano and Ollero (particle prediction, a 3-D conflict grid
with uncertainty-grown separation, an arrival-order search tree and a stay-time QP); JSBSim
flies the truth. See README.md and docs/.
"""

__version__ = "0.1.0"
