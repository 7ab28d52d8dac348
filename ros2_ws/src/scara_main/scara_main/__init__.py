"""Main controller: teach/program/playback of job programs, third-order trajectory generation, inverse
kinematics, encoder-pulse setpoints every 16 ms.
"""

from pathlib import Path


def jobs_dir() -> Path:
    """The shipped job files (fig7.yaml, fig8.yaml, lin_circ.yaml)."""
    return Path(__file__).resolve().parent / "jobs"
