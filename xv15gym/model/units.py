"""Unit conversion factors to SI (exact definitions, NIST SP 811), defined once for the package,
its tools and its tests.

Used only at the edges: the data loader, displays, logs and the CLI.
"""

import math

G0 = 9.80665  # m/s^2, standard gravity (ISO 80000-3)
FT = 0.3048  # m, international foot
IN = 0.0254  # m
FT2 = FT * FT  # m^2
FT3 = FT2 * FT  # m^3
LB = 0.45359237  # kg, avoirdupois pound (mass)
LBF = LB * G0  # N (4.4482216152605 N), pound-force: the weight of 1 lb under G0
SLUG = LBF / FT  # kg (14.5939 kg)
SLUGFT2 = SLUG * FT2  # kg m^2
SLUG_FT3 = SLUG / FT3  # kg/m^3 per slug/ft^3
FTLBF = LBF * FT  # N m
INLBF = LBF * IN  # N m
DEG = math.pi / 180.0  # rad
RPM = 2.0 * math.pi / 60.0  # rad/s
SHP = 550.0 * FTLBF  # W (745.70 W), shaft horsepower: 1 hp = 550 ft lbf/s
KT = 1852.0 / 3600.0  # m/s, knot: 1 nautical mile (1852 m) per hour
FPM = FT / 60.0  # m/s
