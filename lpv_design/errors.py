"""Exceptions raised by the design toolchain.

Every error carries the numbers or names that matter, so a user can act on
the message alone. They subclass built-ins so that generic handlers
(``except ValueError``) keep working.
"""


class LPVError(Exception):
    """Base class of every error the toolchain raises on purpose."""


class ModelFileError(LPVError, ValueError):
    """A model, controller or weights file is malformed (names file and field)."""


class WellPosednessError(LPVError, ValueError):
    """``I - D_blk Theta`` is singular (or nearly) at some parameter value."""


class SynthesisError(LPVError, RuntimeError):
    """A synthesis step failed: infeasible LMIs, solver failure, bad plant."""


class InfeasibleError(SynthesisError):
    """The LMI conditions are infeasible over the requested gamma range."""


class TrimError(LPVError, ValueError):
    """No trim exists at the requested flight condition (names the residual)."""


class DataError(LPVError, ValueError):
    """Recorded data are unusable: missing topics, gaps, NaN, mismatched lengths."""
