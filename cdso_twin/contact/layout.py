"""The two arrays every wheel–roller kernel shares: the pair's parameter vector and the
diagnostics buffer. Each layout is named here once.

Every index is a module-level ``int``: numba freezes module-level globals into the compiled code
as constants, so ``out[o + D_DELTA]`` costs exactly what ``out[o + 13]`` costs (a NamedTuple
would cost ~1.2 µs per call from Python).

Parameter vector ``P``
----------------------
``WheelRollerPair.params``, float64[N_PARAMS], filled by ``WheelRollerPair.__post_init__``:

================================  =================================================================
``I_SIGMA``                       side: +1 left wheel (u = +(y_tape + s)), -1 right wheel
``I_RC``                          roller radius at the top of its profile (m); 0 for a straight rail
``I_XC``, ``I_YC``, ``I_ZC``      roller axis x (m, global); y of the roller-profile origin (m,
                                  global); roller axis height (rail: top height) (m, global)
``I_WY0``, ``I_WH``, ``I_WN``     wheel radius table r(u) (``WheelRollerPair.wheel_table``): first
                                  knot u (m), step (m), number of intervals (a float holding an int)
``I_RY0``, ``I_RH``, ``I_RN``     roller profile table f(y_p) (``roller_table``): the same
``I_SCAN``                        spacing of the scanned wheel slices (m)
``I_G``, ``I_ESTAR``              shear modulus G and effective modulus E* (Pa)
``I_DAMP``                        normal contact damping (N s/m)
``I_MU0``, ``I_FA``, ``I_FB``     friction mu = mu_0 [(1 - A) exp(-B w) + A]: mu_0, A (-), B (s/m)
``I_KA``, ``I_KS``                Polach's reduction factors k_A, k_S
``I_VMIN``                        floor of the rolling speed in the creepages (m/s)
``I_MARGIN``                      unused (0)
``I_YTAPE``                       lateral position of the tape circle from the wheelset centre (m)
================================  =================================================================

The spline tables are laid out in :mod:`.splines`, the Kalker table in :mod:`.kalker`.

Diagnostics buffer ``out``
--------------------------
float64[DIAG_SIZE] per wheel: NCONT blocks of ND entries, block k at ``out[k * ND:(k + 1) * ND]``
for the k-th contact (deepest first), named by ``DIAG_NAMES`` (``D[name]`` is the index of a name,
``D_<NAME>`` the same as a compile-time constant). The detection (:mod:`.geometry`) writes the
geometric entries and zeroes the force entries (``D_N`` ... ``D_MU``, ``D_K_N``); the force
evaluation (:mod:`.kernel`) fills these. Unused blocks are all zero (``D_ACTIVE`` = 0). During a
detection the last block holds the candidate list (see :mod:`.detection`).
"""

from __future__ import annotations

# -- parameter vector P ---------------------------------------------------------------------------
I_SIGMA, I_RC, I_XC, I_YC, I_ZC = 0, 1, 2, 3, 4
I_WY0, I_WH, I_WN, I_RY0, I_RH, I_RN = 5, 6, 7, 8, 9, 10
I_SCAN, I_G, I_ESTAR, I_DAMP = 11, 12, 13, 14
I_MU0, I_FA, I_FB, I_KA, I_KS, I_VMIN, I_MARGIN, I_YTAPE = 15, 16, 17, 18, 19, 20, 21, 22
N_PARAMS = 23

# -- diagnostics ----------------------------------------------------------------------------------
#: Most contact points of one wheel that carry a force. S1002 on the 60E1 1:20 roller touches at
#: three points at once between 6.06 and 6.37 mm lateral shift (tread, s = -16 mm and the flange
#: root at 24-33 deg): with only the two deepest kept, the third one's force (tens of kN) switched
#: on and off as the depths changed rank and the 3D solver diverged (docs/contact.md "Flange
#: contact"). Four leaves room for the flange itself.
NCONT = 4
#: Diagnostics written per contact (at most NCONT contacts per wheel) into the optional ``out`` buffer.
DIAG_NAMES = ("active", "u", "s_wheel", "y_roller", "x", "y", "z", "nx", "ny", "nz",
              "contact_angle", "rolling_radius", "gap", "delta", "N", "T_long", "T_lat",
              "xi", "eta", "phi", "a", "b", "p0", "mu", "theta", "A", "B",
              "roller_radius", "kw_roll", "kw_lat", "kr_roll", "kr_lat", "k_n")
ND = len(DIAG_NAMES)
D = {name: i for i, name in enumerate(DIAG_NAMES)}
#: Length of the diagnostics buffer for one wheel.
DIAG_SIZE = NCONT * ND

# geometry (written by the detection)
D_ACTIVE = 0            # 1.0 for a contact, 0.0 for an unused block
D_U = 1                 # body lateral coordinate u of the wheel point (m)
D_S_WHEEL = 2           # wheel profile coordinate s (m)
D_Y_ROLLER = 3          # roller profile coordinate y_p (m)
D_X, D_Y, D_Z = 4, 5, 6          # contact point, midway between the two surfaces (m, global)
D_NX, D_NY, D_NZ = 7, 8, 9       # normal, from the roller into the wheel (global)
D_CONTACT_ANGLE = 10    # sigma atan(f'(y_p)): positive on the gauge (flange) side, both wheels (rad)
D_ROLLING_RADIUS = 11   # wheel radius r(u) (m)
D_GAP = 12              # radial gap, negative when penetrating (m)
D_DELTA = 13            # normal approach -gap / sqrt(1 + f'^2) (m)
# forces (written by the force evaluation)
D_N = 14                # normal force (N)
D_T_LONG, D_T_LAT = 15, 16       # tangential forces on the wheel along t1, t2 (N)
D_XI, D_ETA, D_PHI = 17, 18, 19  # creepages (-, -, 1/m)
D_SEMI_A, D_SEMI_B = 20, 21      # Hertz semi-axes a (rolling), b (lateral) (m)
D_P0 = 22               # Hertz peak pressure (Pa)
D_MU = 23               # friction coefficient at the slip speed
# geometry again
D_THETA = 24            # wheel angle theta of the contact point (rad)
D_CURV_A, D_CURV_B = 25, 26      # Hertz A, B: half the curvature sums, rolling / lateral (1/m)
D_ROLLER_RADIUS = 27    # roller radius rho(y_p) at the contact (m; inf on a rail)
D_KW_ROLL, D_KW_LAT = 28, 29     # principal curvatures of the wheel, convex positive (1/m)
D_KR_ROLL, D_KR_LAT = 30, 31     # principal curvatures of the roller / rail (1/m)
# forces again
D_K_N = 32              # normal contact stiffness dN/d(delta) = 1.5 N_elastic / delta (N/m)

_D_CONSTANTS = (D_ACTIVE, D_U, D_S_WHEEL, D_Y_ROLLER, D_X, D_Y, D_Z, D_NX, D_NY, D_NZ,
                D_CONTACT_ANGLE, D_ROLLING_RADIUS, D_GAP, D_DELTA, D_N, D_T_LONG, D_T_LAT,
                D_XI, D_ETA, D_PHI, D_SEMI_A, D_SEMI_B, D_P0, D_MU, D_THETA, D_CURV_A, D_CURV_B,
                D_ROLLER_RADIUS, D_KW_ROLL, D_KW_LAT, D_KR_ROLL, D_KR_LAT, D_K_N)
assert _D_CONSTANTS == tuple(range(ND)), "D_* constants out of step with DIAG_NAMES"
