"""socialrow: measure and train socially compliant driving.

Sub-packages: :mod:`socialrow.envs` (PettingZoo environments on highway-env),
:mod:`socialrow.metrics` (A_ROW geometry, right-of-way violations, surrogate safety),
:mod:`socialrow.agents` (the agent protocol, registry and built-in agents).
"""

__version__ = "0.1.0"
