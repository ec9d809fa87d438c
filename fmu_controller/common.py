"""What every controller shares: the contract's ports, the prefilter and shared parameters,
and the nominal plant parameters under the plant's names (INTERFACE.md).

The nominal values are repeated here, not imported from :mod:`fmu_plant`, so that a controller
FMU bundles only ``fmu_common`` and ``fmu_controller``; a test holds them equal to the plant's
defaults.
"""
from fmu_common.variables import Var

INPUTS = (
    Var("x_ref", "m", 0.0, "Position set-point, raw: the prefilter shapes it, starting at rest "
        "on the measured x (a start value is approached, not stepped)"),
    Var("x", "m", 0.0, "Measured piston displacement"),
    Var("xdot", "m/s", 0.0, "Measured piston velocity"),
    Var("p_L", "Pa", 0.0, "Measured load pressure"),
)


def inputs(notes=None):
    """:data:`INPUTS` with the descriptions in ``notes`` ({name: text}) for what a law needs."""
    notes = notes or {}
    return tuple(spec._replace(description=notes.get(spec.name, spec.description))
                 for spec in INPUTS)


#: Inputs larger than these are refused (an AGC stroke is centimetres, pressures < 1 GPa).
INPUT_LIMITS = {"x_ref": 10.0, "x": 10.0, "xdot": 100.0, "p_L": 1e10}

OUTPUTS = (
    Var("v", "V", 0.0, "Drive command voltage, saturated to +-v_max, held over the step"),
    Var("x_d", "m", 0.0, "Shaped reference the controller tracks, at the end of the step"),
    Var("e", "m", 0.0, "Tracking error x - x_d of the sample the command was computed from"),
)

SHARED_PARAMETERS = (
    Var("ref_omega", "rad/s", 10.0, "Bandwidth of the 4th-order reference prefilter "
                                    "ref_omega^4/(s+ref_omega)^4", "positive"),
    Var("v_max", "V", 10.0, "Drive command saturation +-v_max", "positive"),
)

NOMINAL_HYDRAULICS = (
    Var("A_c", "m2", 0.113354, "Nominal effective piston area", "positive"),
    Var("m_c", "kg", 2000.0, "Nominal mass referred to the piston", "positive"),
    Var("V_t", "m3", 3.96739e-3, "Nominal total compressed oil volume", "positive"),
    Var("beta_e", "Pa", 7e8, "Nominal effective bulk modulus", "positive"),
    Var("C_t", "m3/(s.Pa)", 9e-11, "Nominal total leakage coefficient", "nonnegative"),
    Var("K_m", "1/(s.V)", 5.0, "Nominal servo motor gain (rev/(s.V))", "positive"),
    Var("D_p", "m3", 1.9e-5, "Nominal pump displacement per revolution", "positive"),
)

NOMINAL_FRICTION_AND_DEAD_ZONE = (
    Var("sigma0", "N/m", 5.0e8, "Nominal LuGre bristle stiffness (initial estimate)", "positive"),
    Var("sigma1", "N.s/m", 3.0e5, "Nominal LuGre bristle damping (initial estimate)",
        "nonnegative"),
    Var("sigma2", "N.s/m", 3.45e4, "Nominal viscous friction (initial estimate)", "nonnegative"),
    Var("F_c", "N", 2500.0, "Nominal Coulomb friction", "positive"),
    Var("F_s", "N", 3500.0, "Nominal static friction", "positive"),
    Var("v_s", "m/s", 2.0e-3, "Nominal Stribeck velocity", "positive"),
    Var("stribeck_exponent", "1", 2.0, "Nominal Stribeck exponent", "positive"),
    Var("m_r", "1", 1.00, "Nominal dead-zone slope for v >= b_r (initial estimate)", "positive"),
    Var("m_l", "1", 0.95, "Nominal dead-zone slope for v <= b_l (initial estimate)", "positive"),
    Var("b_r", "V", 0.25, "Nominal dead-zone right break point (initial estimate)",
        "nonnegative"),
    Var("b_l", "V", -0.30, "Nominal dead-zone left break point (initial estimate)",
        "nonpositive"),
)

#: Prefilter states beyond x_d (an output): registered as locals so getFMUstate keeps them.
PREFILTER_STATES = (
    Var("x_d_dot", "m/s", 0.0, "Prefilter state: first derivative of x_d"),
    Var("x_d_ddot", "m/s2", 0.0, "Prefilter state: second derivative of x_d"),
    Var("x_d_dddot", "m/s3", 0.0, "Prefilter state: third derivative of x_d"),
)


def coefficients(p):
    """``(alpha1, alpha2, alpha3)`` of the paper's ``x3' = alpha1 u - alpha2 x2 - alpha3 x3``.

    ``alpha1 = 4 beta_e A_c D_p K_m/(m_c V_t)``, ``alpha2 = 4 beta_e A_c^2/(m_c V_t)``,
    ``alpha3 = 4 beta_e C_t/V_t``, from the nominal values in ``p``.
    """
    c = 4.0 * p["beta_e"] / (p["m_c"] * p["V_t"])
    return (c * p["A_c"] * p["D_p"] * p["K_m"], c * p["A_c"] ** 2,
            4.0 * p["beta_e"] * p["C_t"] / p["V_t"])


def coefficient_errors(p) -> list[str]:
    """Messages when the nominal values give an ``alpha1`` or ``alpha2`` that is not a positive
    finite number, or an ``alpha3`` that is not finite: the backstepping laws divide by them.
    Each value can be inside its domain and the product still under- or overflow (``A_c`` and
    ``beta_e`` of 1e-200 make ``alpha1`` 0)."""
    alpha1, alpha2, alpha3 = coefficients(p)
    errors = [f"the nominal plant parameters give {name} = {value!r}, which must be a positive "
              "finite number" for name, value in (("alpha1", alpha1), ("alpha2", alpha2))
              if not 0.0 < value < float("inf")]
    if not abs(alpha3) < float("inf"):
        errors.append(f"the nominal plant parameters give alpha3 = {alpha3!r}, not finite")
    return errors


def slave_step(slave, current_time, step_size):
    """A controller FMU's step (bound as ``ControllerSlave.step``): its law's ``update`` (or
    what it comes to with the slave's parameters: ``slave._update``, set by
    ``ControllerSlave.after_restore``) on the slave, its parameters and its inputs; the law's
    refusal, if any. A compiled function, where a method of the slave module would run as
    Python."""
    return slave._update(slave, slave.params, slave.x_ref, slave.x, slave.xdot, slave.p_L,
                         step_size)
