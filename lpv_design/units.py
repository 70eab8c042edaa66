"""Unit constants shared by the whole project (SI is the rule; docs/file_format.md, "Units and signs").

Feet appear only where a source states its formulas in feet (the paper's F-16 polynomials, the
handling-quality limits in ft/s, the Stevens & Lewis tables); convert at that boundary with
these constants, never with a local copy.
"""

import math

#: metres per international foot (exact)
FT = 0.3048
#: radians per degree
DEG = math.pi / 180.0
#: standard gravity, m/s^2 (exact)
G0 = 9.80665

__all__ = ["FT", "DEG", "G0"]
