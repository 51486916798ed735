"""SI units used at the FMU boundaries and the report's US customary conversions.

The report (NCEER-88-0025) works in lb, in and s. Every FMU boundary is SI; these factors
convert the report's values. 1 in = 0.0254 m exactly, 1 lbf = 4.4482216152605 N exactly.
"""

from __future__ import annotations

INCH = 0.0254  # m
LBF = 4.4482216152605  # N
G0 = 9.80665  # m/s^2, standard gravity (records are in g)

LB_PER_IN = LBF / INCH  # N/m per lb/in
LB_S_PER_IN = LBF / INCH  # N s/m per lb s/in
LB_S2_PER_IN = LBF / INCH  # kg per lb s^2/in
LB2_S2_PER_IN2 = (LBF / INCH) ** 2  # N^2 s^2/m^2 per lb^2 s^2/in^2 (IOC weight ratio Q/R)

#: Unit name -> SI base-unit exponents, for the modelDescription's UnitDefinitions.
UNITS: dict[str, dict[str, int]] = {
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "s": {"s": 1},
    "Hz": {"s": -1},
    "rad": {"rad": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "kg": {"kg": 1},
    "N2.s2/m2": {"kg": 2, "s": -2},
    "1/s": {"s": -1},
    "1/m": {"m": -1},
    "m2": {"m": 2},
    "m3": {"m": 3},
    "m3/s": {"m": 3, "s": -1},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "m3/(s.Pa)": {"kg": -1, "m": 4, "s": 1},
    "J": {"kg": 1, "m": 2, "s": -2},
    "1": {},
}
