"""harc-marl's algorithm library: HARC (and the HIL-SERL baseline) on the shared agent core (DESIGN §3-§5).

This package never imports `envs`; the trainers join the two.
"""

__version__ = "0.1.0"
