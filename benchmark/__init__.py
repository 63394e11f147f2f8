"""acord-bench: a benchmark for online behavior modification.

A simulated Kinova Gen3 paints a shape on its own while a simulated person changes its style
(brush height and pitch) in real time. Nothing heavy is imported here: PyBullet, torch and
gymnasium load only when the parts that need them are used.
"""

from __future__ import annotations

__version__ = "0.1.0"
