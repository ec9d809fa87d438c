r"""The roll stand with a coated electrode foil in the gap: pure functions of floats, free of FMI.

Geometry and sign (the AGC cylinder of :mod:`fmu_plant.physics` closes the gap as it extends;
its load ``F_load > 0`` opposes extension, so the roll force is that load)::

    S = gap_offset - x + e(s)                       unloaded roll gap [m]

``x`` the piston displacement, ``gap_offset`` the unloaded gap at ``x = 0`` (the zero-point of
the gap calibration), ``e(s)`` the backup-roll eccentricity (positive: opens the gap).

Mill stretch, the gaugemeter relation (mill modulus ``M`` [N/m], housing + rolls in series)::

    h_gap = S + F / M                               loaded gap = thickness in the gap

The coated foil (``sides`` = 1 or 2 coatings on a foil of thickness ``t_foil``): each coating
carries the solid thickness ``s_c`` (the coating weight over the solid density), which rolling
cannot change (mass conserved in the coating; the coating is thinned only by closing pores)::

    c(eps) = s_c / (1 - eps)                        coating thickness at porosity eps
    H      = t_foil + sides * s_c / (1 - eps_0)     entry thickness

Compaction by the line load ``q = F / width`` (Meyer, Bockholt, Haselrieder, Kwade, J. Mater.
Process. Technol. 249 (2017) 172-178, their eq. for the porosity against line load)::

    eps(q) = eps_min + (eps_0 - eps_min) exp(-q / gamma_c)
    h_mat(F) = t_foil + sides * s_c / (1 - eps(F / width))

The force is where the mill and the material agree, ``g(F) = S + F/M - h_mat(F) = 0``. ``g`` is
strictly increasing (``1/M > 0`` and ``h_mat`` falls with ``F``) and concave (``h_mat`` is
convex), so the root is unique; if ``g(0) = S - H >= 0`` the strip does not touch the rolls:
``F = 0``, ``h_gap = H`` (no contact, no force). Otherwise the root lies in
``(0, M (H - S)]`` (``h_mat > 0``) and :func:`solve_force` finds it to rounding by Newton's
method inside that bracket (from the left it converges monotonically on a concave ``g``; a
step out of the bracket is replaced by bisection). It is solved exactly at every communication
point, never lagged.

Stiffness for the coupling to the cylinder (``dS/dx = -1``)::

    k_F = dF/dx = 1 / (1/M + 1/K_s),    1/K_s = -dh_mat/dF
        = sides * s_c / (1 - eps)^2 * (eps - eps_min) / (gamma_c * width)

the mill and the strip as springs in series (``k_F = 0`` without contact). The plant applies
``F + k_F (x_c - x_F)`` inside its step (``x_F`` the ``x`` this ``F`` was solved at); the error
left is ``F''(x_F) (x_c - x_F)^2 / 2`` (see :func:`coupling_residual`), second order in the
motion over a step, so the stiff spring never sits one step behind the piston.

Elastic springback (optional, ``springback`` = r in [0, 1)): after the gap each coating recovers
the fraction ``r`` of its compaction, ``c_exit = c_gap + r (c_entry - c_gap)``; the porosity and
the thickness a gauge sees follow from the same solid thickness::

    h = t_foil + sides * c_exit,   eps_exit = 1 - s_c / c_exit,   rho_c = rho_solid (1 - eps_exit)

Disturbances, functions of the strip position ``s`` [m] at the gap (so they travel with the
material and stay exact when the speed changes):

* coating weight ``s_c(s) = s_c0 (1 + a w(s))``, ``a`` = ``cw_amplitude``; ``w = sin(2 pi s /
  cw_wavelength)`` for ``cw_seed = 0``, else a seeded random profile of 8 sines with wavelengths
  log-uniform in [wavelength/4, 4 wavelength] and random phases, scaled to ``|w| <= 1``;
* backup-roll eccentricity ``e(s) = ecc_amplitude sin(2 s / roll_diameter + ecc_phase)``: the roll
  turns ``ds / (D/2)`` radians while ``ds`` of strip passes (no slip).
"""
from __future__ import annotations

import math

from fmu_common.floats import bind_c_math
from fmu_common.variables import Var, check_parameters, defaults

# c_exp, c_sin: C's in the compiled core (stand.pxd), math's here (the same bits)
bind_c_math(globals())

#: Stand parameters (defaults: the graphite anode of ``orchestrator/data/electrodes``).
PARAMETERS = (
    Var("t_foil", "m", 10e-6, "Current-collector foil thickness", "positive"),
    Var("coating_thickness", "m", 80e-6, "Entry thickness of one coating layer", "positive"),
    Var("eps_0", "1", 0.50, "Entry (uncompacted) porosity of the coating, in (0, 1)", "positive"),
    Var("eps_min", "1", 0.18, "Least porosity under infinite line load (Meyer et al. 2017)",
        "nonnegative"),
    Var("gamma_c", "N/m", 1.0e6, "Compaction resistance (Meyer et al. 2017), line load scale",
        "positive"),
    Var("sides", "1", 2.0, "Coated sides of the foil: 1 or 2", "positive"),
    Var("width", "m", 0.30, "Coated width in the gap (line load q = F/width)", "positive"),
    Var("rho_solid", "kg/m3", 2240.0, "Density of the coating's solids (pore-free)", "positive"),
    Var("M", "N/m", 5.0e9, "Mill modulus: housing and roll stack stiffness (gaugemeter)",
        "positive"),
    Var("gap_offset", "m", 1.065e-3, "Unloaded roll gap at piston position x = 0 (S = gap_offset"
                                     " - x)"),
    Var("springback", "1", 0.0, "Elastic recovery of the compaction after the gap, in [0, 1)",
        "nonnegative"),
    Var("gauge_distance", "m", 1.0, "Gap-to-thickness-gauge distance downstream", "nonnegative"),
    Var("cw_amplitude", "1", 0.0, "Relative amplitude of the entry coating-weight variation",
        "nonnegative"),
    Var("cw_wavelength", "m", 5.0, "Wavelength of the coating-weight variation along the strip",
        "positive"),
    Var("cw_seed", "1", 0.0, "0: sine; > 0: seed of a random coating-weight profile",
        "nonnegative"),
    Var("ecc_amplitude", "m", 0.0, "Backup-roll eccentricity amplitude (gap opening)",
        "nonnegative"),
    Var("roll_diameter", "m", 0.5, "Backup-roll diameter (eccentricity period pi D / v)",
        "positive"),
    Var("ecc_phase", "1", 0.0, "Eccentricity phase at strip position 0 [rad]"),
    Var("s_start", "m", 0.0, "Strip position at the gap at the start"),
)
DEFAULTS = defaults(PARAMETERS)
PROFILE_SINES = 8


def validate_parameters(p) -> list[str]:
    """Every impossible value in ``p``: the domains, then the porosity and the side count."""
    errors = check_parameters(PARAMETERS, p)
    if errors:
        return errors
    if not 0.0 < p["eps_0"] < 1.0:
        errors.append(f"eps_0 = {p['eps_0']!r} must lie in (0, 1)")
    if not 0.0 <= p["eps_min"] < p["eps_0"]:
        errors.append(f"eps_min = {p['eps_min']!r} must be >= 0 and < eps_0 = {p['eps_0']!r}")
    if p["sides"] not in (1.0, 2.0):
        errors.append(f"sides = {p['sides']!r} must be 1 or 2")
    if not p["springback"] < 1.0:
        errors.append(f"springback = {p['springback']!r} must be < 1")
    if not p["cw_amplitude"] < 1.0:  # |w| <= 1: the coating weight would reach zero or below
        errors.append(f"cw_amplitude = {p['cw_amplitude']!r} must be < 1: the entry coating "
                      "weight (1 + cw_amplitude w(s)) times nominal, |w| <= 1, must stay > 0")
    return errors


def porosity(q, eps_0, eps_min, gamma_c):
    """Meyer et al. (2017): ``eps_min + (eps_0 - eps_min) exp(-q/gamma_c)`` for ``q >= 0``."""
    return eps_min + (eps_0 - eps_min) * math.exp(-max(q, 0.0) / gamma_c)


def solid_thickness(p) -> float:
    """Nominal solid thickness of one coating: ``coating_thickness (1 - eps_0)`` [m]."""
    return p["coating_thickness"] * (1.0 - p["eps_0"])


def entry_thickness(s_c, p) -> float:
    """``H = t_foil + sides s_c / (1 - eps_0)`` [m]."""
    return p["t_foil"] + p["sides"] * s_c / (1.0 - p["eps_0"])


def material_thickness(F, s_c, p):
    """``(h_mat, dh_mat/dF)`` of the strip compacted by the roll force ``F >= 0``."""
    decay = c_exp(-F / (p["gamma_c"] * p["width"]))  # F >= 0: no overflow
    excess = (p["eps_0"] - p["eps_min"]) * decay
    solid_fraction = 1.0 - p["eps_min"] - excess
    coat = p["sides"] * s_c / solid_fraction
    return p["t_foil"] + coat, -coat / solid_fraction * excess / (p["gamma_c"] * p["width"])


def solve_force(S, s_c, p, guess=0.0):
    """The roll force and loaded gap where mill and strip agree, and the stiffness ``dF/dx``.

    Parameters
    ----------
    S : float
        Unloaded gap [m].
    s_c : float
        Solid thickness of one coating [m] (coating weight / rho_solid).
    p : mapping
        Stand parameters.
    guess : float
        A starting force [N] (the last one); any value, it is clamped into the bracket.

    Returns
    -------
    (F, h_gap, k_F) : tuple of floats
        Force [N] >= 0, thickness in the gap [m], ``dF/dx`` [N/m] (0 without contact).
    """
    H = entry_thickness(s_c, p)
    if S >= H:
        return 0.0, H, 0.0
    inv_M = 1.0 / p["M"]
    low, high = 0.0, (H - S) * p["M"]
    F = min(max(guess, low), high)
    for _ in range(100):
        h_mat, slope = material_thickness(F, s_c, p)
        g = S + F * inv_M - h_mat
        if g < 0.0:
            low = F
        else:
            high = F
        new = F - g / (inv_M - slope)
        if not low <= new <= high:
            new = 0.5 * (low + high)
        converged = abs(new - F) <= 1e-15 * high or high - low <= 1e-15 * high
        F = new
        if converged:
            break
    # the slope of the last evaluation: F moved by ~1e-15 relative since, far below its accuracy
    return F, S + F * inv_M, 1.0 / (inv_M - slope)


def coupling_residual(S, s_c, p, dx):
    """Error of the linearised load after the piston moved ``dx`` from where F was solved.

    ``F(x + dx) - (F(x) + k_F dx)`` [N]: what the plant's ``F_load + k_load (x - x_load)``
    misses; second order in ``dx``.
    """
    F0, _, k = solve_force(S, s_c, p)
    F1, _, _ = solve_force(S - dx, s_c, p, F0)
    return F1 - (F0 + k * dx)


def exit_state(F, h_gap, s_c, p):
    """After the gap: ``(h, eps, rho_c)``, thickness [m], porosity [1], coating density [kg/m3].

    Without springback the porosity follows from the gap, ``1 - sides s_c / (h_gap - t_foil)``
    (equal to ``eps(F/width)`` at the solution), and the thickness is ``h_gap``.
    """
    c_gap = (h_gap - p["t_foil"]) / p["sides"]
    c_entry = s_c / (1.0 - p["eps_0"])
    c_exit = c_gap + p["springback"] * (c_entry - c_gap) if F > 0.0 else c_entry
    eps = 1.0 - s_c / c_exit
    return p["t_foil"] + p["sides"] * c_exit, eps, p["rho_solid"] * (1.0 - eps)


def eccentricity(s, p) -> float:
    """Gap opening by the backup roll at strip position ``s``: ``A sin(2 s / D + phase)`` [m]."""
    return p["ecc_amplitude"] * c_sin(2.0 * s / p["roll_diameter"] + p["ecc_phase"])


def coating_profile(p) -> tuple:
    """``((wavenumber [rad/m], phase, weight), ...)`` of the coating-weight shape ``w(s)``."""
    k0 = 2.0 * math.pi / p["cw_wavelength"]
    if p["cw_seed"] == 0.0:
        return ((k0, 0.0, 1.0),)
    import random  # the standard library's generator: the same profile in every host

    rng = random.Random(int(p["cw_seed"]))
    terms = [(k0 * 4.0 ** rng.uniform(-1.0, 1.0), rng.uniform(0.0, 2.0 * math.pi), 1.0)
             for _ in range(PROFILE_SINES)]
    return tuple((k, phase, 1.0 / PROFILE_SINES) for k, phase, _ in terms)


def solid_at(s, p, profile) -> float:
    """Solid thickness of one coating at strip position ``s`` [m] (entry coating weight)."""
    w = 0.0  # summed left to right, as sum() does
    for k, phase, weight in profile:
        w += weight * c_sin(k * s + phase)
    return solid_thickness(p) * (1.0 + p["cw_amplitude"] * w)


#: the outputs of :func:`roll`, in order (the FMU's output names)
ROLL_OUTPUTS = ("F", "k_F", "x_F", "h", "h_gap", "eps", "rho_c", "S", "H", "w_c", "q", "ecc")


def roll(x, s, p, profile, guess=0.0) -> tuple:
    """Everything the stand outputs at piston position ``x`` and strip position ``s``, as a
    tuple in the order of :data:`ROLL_OUTPUTS` (a tuple: this runs every communication step)."""
    ecc = eccentricity(s, p)
    S = p["gap_offset"] - x + ecc
    s_c = solid_at(s, p, profile)
    F, h_gap, k_F = solve_force(S, s_c, p, guess)
    h, eps, rho_c = exit_state(F, h_gap, s_c, p)
    return (F, k_F, x, h, h_gap, eps, rho_c, S, entry_thickness(s_c, p), p["rho_solid"] * s_c,
            F / p["width"], ecc)


def roll_dict(x, s, p, profile, guess=0.0) -> dict:
    """:func:`roll` as ``{name: value}``."""
    return dict(zip(ROLL_OUTPUTS, roll(x, s, p, profile, guess)))


def setup_point(h_target, p):
    """The set-up of a pass: the piston position for ``h_target`` on the nominal strip.

    Returns ``(x, F, dh/dx)``: position [m], force [N] and the thickness sensitivity to the
    position at that point [1] (negative: extending thins). Solved on the nominal coating with
    no eccentricity and no springback (``h_target`` is the thickness in the gap).
    """
    s_c = solid_thickness(p)
    H = entry_thickness(s_c, p)
    if not t_min(p) < h_target <= H:
        raise ValueError(f"h_target = {h_target!r} m outside ({t_min(p)!r}, {H!r}]")
    # h_mat(F) = h_target: eps = 1 - sides s_c / (h_target - t_foil), then q from Meyer's law
    eps = 1.0 - p["sides"] * s_c / (h_target - p["t_foil"])
    F = -p["gamma_c"] * p["width"] * math.log((eps - p["eps_min"]) / (p["eps_0"] - p["eps_min"]))
    S = h_target - F / p["M"]
    _, slope = material_thickness(F, s_c, p)
    k_F = 1.0 / (1.0 / p["M"] - slope)
    return p["gap_offset"] - S, F, slope * k_F


def target_problem(h_target, p) -> str | None:
    """Why the nominal strip cannot be rolled to ``h_target`` (None when it can): thinner than
    the strip at infinite line load, or thicker than the entry strip."""
    H, thinnest = entry_thickness(solid_thickness(p), p), t_min(p)
    if not h_target > thinnest:
        return (f"thinner than the strip at infinite line load, {thinnest * 1e6:.4g} um "
                f"(eps_min = {p['eps_min']:g})")
    if not h_target <= H:
        return f"thicker than the entry strip, {H * 1e6:.4g} um (no contact, no rolling)"
    return None


def t_min(p) -> float:
    """The thinnest strip (infinite line load): ``t_foil + sides s_c / (1 - eps_min)`` [m]."""
    return p["t_foil"] + p["sides"] * solid_thickness(p) / (1.0 - p["eps_min"])
