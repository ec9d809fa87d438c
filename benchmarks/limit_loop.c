/* The machine-code reference of bench_core.py ("limit"): the closed loop of the benchmark, the
 * plant (fmu_plant/physics.py advance and output_values) and the default adaptive law
 * (fmu_controller/adaptive.py, state_feedback = 0, with the prefilter of
 * fmu_controller/prefilter.py), written in C for speed alone: the state and the parameters on C
 * doubles, every function inlined, no allocation, ideal sensors (identities), the direct loop's
 * row convention (orchestrator/experiment/direct.py, Gauss-Seidel, controller first).
 *
 * The arithmetic is the product's, operation for operation in its order, compiled without
 * contraction (-ffp-contract=off), with C's exp, expm1, tanh, sqrt, pow and log, which CPython's
 * math functions and float power call too: the benchmark holds the result to the product's
 * (1e-12, and it prints whether the bits are equal). The prefilter's matrices (scipy's expm in
 * the product) are constants of the loop and come from the caller. What the product checks for
 * inputs it never sees here (the step refusal, NaN parameters) is left out: a step that would be
 * refused returns its row number.
 *
 * Built by the benchmark (cc -O2 -ffp-contract=off -shared -fPIC); no part of the product.
 */
#include <math.h>

/* the plant's parameters, in the order of bench_core.PLANT_ORDER */
typedef struct {
    double V_t, A_c, m_c, C_t, beta_e, K_m, D_p, sigma0, sigma1, sigma2, F_c, F_s, v_s, expo,
        m_r, m_l, b_r, b_l, max_substep;
} plant_t;

/* the law's parameters, in the order of bench_core.LAW_ORDER */
typedef struct {
    double ref_omega, v_max, A_c, m_c, V_t, beta_e, C_t, K_m, D_p, sigma0, sigma1, sigma2, F_c,
        F_s, v_s, expo, m_r, m_l, b_r, b_l, Kp, Ki, e0, omega_L, Gamma_u, learn_window,
        learn_dead_zone, proj_ratio, sample_delay;
} law_t;

typedef struct {
    double r[4];                                     /* prefilter: x_d and 3 derivatives */
    double v, v_last, x_last, p_L_last, dt_last, v_i, z_hat, u_ff, e, F_load_f, F_load_hat;
    double theta1, theta2, theta3, theta4, u_delivered;
    double win_count, win_volume, win_leak, win_v_sum, win_branch, win_span;
    double sigma0_hat, sigma1_hat, sigma2_hat, beta_hat, alpha2_hat, alpha3_hat, D_hat;
} law_state_t;

#define MAX_SUBSTEPS 20000
#define OMEGA_STEP 0.45
#define BRISTLE_STEP 1.0
#define BRISTLE_LIMIT 2.0
#define EXP_ZERO_ABOVE 750.0

static inline double exp_neg_power(double r, double exponent)
{
    if (r > 1.0 && exponent * log(r) > 709.0)
        return 0.0;
    return exp(-pow(r, exponent));
}

/* ---- the plant ------------------------------------------------------------------------------ */
static inline double dead_zone(double v, const plant_t* P)
{
    if (v >= P->b_r) return P->m_r * (v - P->b_r);
    if (v <= P->b_l) return P->m_l * (v - P->b_l);
    return 0.0;
}

static inline double friction_force(double xdot, double z, const plant_t* P)
{
    double g_sigma0 = P->F_c + (P->F_s - P->F_c) * exp_neg_power(fabs(xdot / P->v_s), P->expo);
    double zdot = xdot - fabs(xdot) * P->sigma0 * z / g_sigma0;
    return P->sigma0 * z + P->sigma1 * zdot + P->sigma2 * xdot;
}

static inline double stage_zdot(double w, double a, double zz, double sigma0, double F_c,
                                double dF, double inv_vs, double r_cap, double expo)
{
    double r = a * inv_vs;
    return w - a * sigma0 * zz / (F_c + dF * exp(-pow(r < r_cap ? r : r_cap, expo)));
}

/* physics.advance with u = (v, F_load, 0, 0): returns 0, or 1 where the product refuses */
static inline int advance(double s[4], double v, double F_load, double dt, const plant_t* P)
{
    double x_c = s[0], xdot = s[1], p_L = s[2], z = s[3];
    const double k_load = 0.0, x_load = 0.0;
    F_load -= k_load * x_load;
    double A_c = P->A_c, m_c = P->m_c, C_t = P->C_t;
    double sigma0 = P->sigma0, sigma1 = P->sigma1, sigma2 = P->sigma2;
    double F_c = P->F_c, dF = P->F_s - P->F_c;
    double inv_vs = 1.0 / P->v_s, expo = P->expo;
    double r_cap = expo > 1.0 ? pow(EXP_ZERO_ABOVE, 1.0 / expo) : INFINITY;
    double k_p = 4.0 * P->beta_e / P->V_t;
    double q_L = P->D_p * P->K_m * dead_zone(v, P);
    /* largest_substep */
    double k_p2 = 4.0 * P->beta_e / P->V_t;
    double omega = sqrt((k_p2 * pow(P->A_c, 2.0) + P->sigma0 + fabs(k_load)) / P->m_c);
    double damping = (P->sigma1 + P->sigma2) / P->m_c + k_p2 * P->C_t;
    double h_cap = P->max_substep;
    if (!(omega * h_cap <= OMEGA_STEP)) h_cap = OMEGA_STEP / omega;
    if (!(damping * h_cap <= 1.0)) h_cap = 1.0 / damping;
    if (!(h_cap > 0.0)) h_cap = 0.0;
    if (!(dt <= MAX_SUBSTEPS * h_cap)) return 1;
    double s_b = sigma0 / F_c;
    double b_step = BRISTLE_STEP / s_b;
    double n_left = ceil(dt / h_cap * (1.0 - 1e-12));
    double h_plan = dt / n_left, t_left = dt;
    long tries = 0;
    int replan = 0;
    while (t_left > 0.0) {
        double w = xdot, a = fabs(w);
        double zd1 = stage_zdot(w, a, z, sigma0, F_c, dF, inv_vs, r_cap, expo);
        double vd1 = (A_c * p_L - sigma0 * z - sigma1 * zd1 - sigma2 * w - F_load - k_load * x_c)
                     / m_c;
        double pd1 = k_p * (q_L - A_c * w - C_t * p_L);
        double acc = fabs(vd1), h = h_plan;
        if (replan || h * (a + acc * h) > b_step) {
            h = h_cap;
            if (h * (a + acc * h) > b_step)
                h = 2.0 * b_step / (a + sqrt(a * a + 4.0 * acc * b_step));
            n_left = ceil(t_left / h * (1.0 - 1e-12));
            h = h_plan = t_left / n_left;
            replan = h_plan < h_cap * (1.0 - 1e-9);
        } else if (n_left == 1.0) {
            h = t_left;
        }
        double a_limit = BRISTLE_LIMIT / (s_b * h);
        double zd2, vd2, pd2, zd3, vd3, pd3, zd4, vd4, pd4, x2, x3, h6;
        for (;;) {
            if (++tries > MAX_SUBSTEPS) return 1;
            double h2 = 0.5 * h;
            h6 = h / 6.0;
            w = xdot + h2 * vd1;
            double zz = z + h2 * zd1, pp = p_L + h2 * pd1, a2 = fabs(w);
            zd2 = stage_zdot(w, a2, zz, sigma0, F_c, dF, inv_vs, r_cap, expo);
            vd2 = (A_c * pp - sigma0 * zz - sigma1 * zd2 - sigma2 * w - F_load
                   - k_load * (x_c + h2 * xdot)) / m_c;
            pd2 = k_p * (q_L - A_c * w - C_t * pp);
            x2 = w;
            w = xdot + h2 * vd2;
            zz = z + h2 * zd2;
            pp = p_L + h2 * pd2;
            double a3 = fabs(w);
            zd3 = stage_zdot(w, a3, zz, sigma0, F_c, dF, inv_vs, r_cap, expo);
            vd3 = (A_c * pp - sigma0 * zz - sigma1 * zd3 - sigma2 * w - F_load
                   - k_load * (x_c + h2 * x2)) / m_c;
            pd3 = k_p * (q_L - A_c * w - C_t * pp);
            x3 = w;
            w = xdot + h * vd3;
            zz = z + h * zd3;
            pp = p_L + h * pd3;
            double a4 = fabs(w);
            zd4 = stage_zdot(w, a4, zz, sigma0, F_c, dF, inv_vs, r_cap, expo);
            vd4 = (A_c * pp - sigma0 * zz - sigma1 * zd4 - sigma2 * w - F_load
                   - k_load * (x_c + h * x3)) / m_c;
            pd4 = k_p * (q_L - A_c * w - C_t * pp);
            if (a2 <= a_limit && a3 <= a_limit && a4 <= a_limit)
                break;
            h *= 0.5;
            a_limit *= 2.0;
            replan = 1;
        }
        x_c += h6 * (xdot + 2.0 * x2 + 2.0 * x3 + w);
        xdot += h6 * (vd1 + 2.0 * vd2 + 2.0 * vd3 + vd4);
        p_L += h6 * (pd1 + 2.0 * pd2 + 2.0 * pd3 + pd4);
        z += h6 * (zd1 + 2.0 * zd2 + 2.0 * zd3 + zd4);
        t_left -= h;
        n_left -= 1.0;
    }
    s[0] = x_c; s[1] = xdot; s[2] = p_L; s[3] = z;
    return 0;
}

/* ---- the law -------------------------------------------------------------------------------- */
static inline void filter_step(const double r[4], double x_ref, const double* ad,
                               const double* bd, double out[4])
{
    double r0 = r[0], r1 = r[1], r2 = r[2], r3 = r[3];
    for (int i = 0; i < 4; i++) {
        const double* a = ad + 4 * i;
        out[i] = a[0] * r0 + a[1] * r1 + a[2] * r2 + a[3] * r3 + bd[i] * x_ref;
    }
}

static inline double stribeck_g(double w, const law_t* p)
{
    return (p->F_c + (p->F_s - p->F_c) * exp_neg_power(fabs(w / p->v_s), p->expo)) / p->sigma0;
}

static inline double friction_along_reference(double z, double w, const law_t* p)
{
    return p->sigma0 * z + p->sigma1 * (w - fabs(w) / stribeck_g(w, p) * z) + p->sigma2 * w;
}

static inline double volume(const law_t* p, double x, double p_L)
{
    return p->A_c * x + p_L * p->V_t / (4.0 * p->beta_e);
}

static inline double clip(double value, double low, double high)
{
    return value < low ? low : value > high ? high : value;
}

static inline void restart_window(law_state_t* s, const law_t* p, double x, double p_L)
{
    s->win_count = 0.0; s->win_leak = 0.0; s->win_v_sum = 0.0; s->win_branch = 0.0;
    s->win_span = 0.0;
    s->win_volume = volume(p, x, p_L);
}

static inline void learn_dead_zone(law_state_t* s, const law_t* p, double v, double u_meas,
                                   double gain)
{
    double r = p->proj_ratio;
    if (v >= s->theta2 / s->theta1) {
        double err = u_meas - (s->theta1 * v - s->theta2);
        double g = gain * err / (1.0 + v * v);
        double m = clip(s->theta1 + g * v, p->m_r / r, p->m_r * r);
        double b = clip((s->theta2 - g) / m, 0.0, p->b_r * r);
        s->theta1 = m; s->theta2 = m * b;
    } else if (v <= s->theta4 / s->theta3) {
        double err = u_meas - (s->theta3 * v - s->theta4);
        double g = gain * err / (1.0 + v * v);
        double m = clip(s->theta3 + g * v, p->m_l / r, p->m_l * r);
        double b = clip((s->theta4 - g) / m, p->b_l * r, 0.0);
        s->theta3 = m; s->theta4 = m * b;
    }
}

static inline void learn(law_state_t* s, const law_t* p, double x, double p_L, double dt)
{
    double d = p->sample_delay;
    double applied = (1.0 - d) * s->v + d * s->v_last;
    double branch = applied >= s->theta2 / s->theta1 ? 1.0
                    : applied <= s->theta4 / s->theta3 ? -1.0 : 0.0;
    if (s->win_count == 0.0) s->win_branch = branch;
    else if (branch != s->win_branch) s->win_branch = 0.0;
    s->win_count += 1.0;
    s->win_leak += p->C_t * 0.5 * (s->p_L_last + p_L) * dt;
    s->win_v_sum += applied * dt;
    s->win_span += dt;
    if (s->win_count < p->learn_window) return;
    double span = s->win_span;
    s->u_delivered = ((volume(p, x, p_L) - s->win_volume + s->win_leak)
                      / (span * p->D_p * p->K_m));
    if (s->win_branch != 0.0 && p->Gamma_u > 0.0) {
        double v_mean = s->win_v_sum / span, error;
        if (s->win_branch > 0.0) error = s->u_delivered - (s->theta1 * v_mean - s->theta2);
        else error = s->u_delivered - (s->theta3 * v_mean - s->theta4);
        if (fabs(error) > p->learn_dead_zone)
            learn_dead_zone(s, p, v_mean, s->u_delivered, -expm1(-p->Gamma_u * span));
    }
    restart_window(s, p, x, p_L);
}

static inline void law_reset(law_state_t* s, const law_t* p, double x, double xdot, double p_L)
{
    s->r[0] = x; s->r[1] = 0.0; s->r[2] = 0.0; s->r[3] = 0.0;
    double c = 4.0 * p->beta_e / (p->m_c * p->V_t);
    s->z_hat = 0.0; s->D_hat = 0.0; s->F_load_hat = 0.0; s->u_delivered = 0.0; s->u_ff = 0.0;
    s->sigma0_hat = p->sigma0; s->sigma1_hat = p->sigma1; s->sigma2_hat = p->sigma2;
    s->beta_hat = 1.0 / (c * p->A_c * p->D_p * p->K_m);
    s->alpha2_hat = c * pow(p->A_c, 2.0);
    s->alpha3_hat = 4.0 * p->beta_e * p->C_t / p->V_t;
    s->theta1 = p->m_r; s->theta2 = p->m_r * p->b_r;
    s->theta3 = p->m_l; s->theta4 = p->m_l * p->b_l;
    s->x_last = x; s->p_L_last = p_L; s->v_last = 0.0; s->dt_last = 0.0;
    (void)xdot;
    s->F_load_f = 0.0;
    s->v_i = 0.0;
    restart_window(s, p, x, p_L);
    s->v = 0.0;
    s->e = x - s->r[0];
}

static inline void law_update(law_state_t* s, const law_t* p, double x_ref, double x, double p_L,
                              double dt, const double* ad_lead, const double* bd_lead,
                              const double* ad, const double* bd)
{
    double r[4] = {s->r[0], s->r[1], s->r[2], s->r[3]};
    if (s->dt_last > 0.0) learn(s, p, x, p_L, s->dt_last);
    const double F_load = 0.0, k_load = 0.0;
    if (p->omega_L > 0.0) s->F_load_f += -expm1(-p->omega_L * dt) * (F_load - s->F_load_f);
    else s->F_load_f = F_load;
    /* feedforward */
    double r_a[4], r_b[4];
    double lead = p->sample_delay * dt;
    if (lead > 0.0) filter_step(r, x_ref, ad_lead, bd_lead, r_a);
    else for (int i = 0; i < 4; i++) r_a[i] = r[i];
    filter_step(r_a, x_ref, ad, bd, r_b);
    double A_c = p->A_c, m_c = p->m_c;
    double w = (r_b[0] - r_a[0]) / dt;
    double decay = fabs(w) / stribeck_g(w, p) * dt;
    double z = s->z_hat;
    double z_b = z * exp(-decay) + (decay > 1e-12 ? w * dt * -expm1(-decay) / decay : w * dt);
    double F_a = friction_along_reference(z, r_a[1], p);
    double p_a = (m_c * r_a[2] + F_a + s->F_load_f + k_load * (r_a[0] - r[0])) / A_c;
    double p_b = (m_c * r_b[2] + friction_along_reference(z_b, r_b[1], p) + s->F_load_f
                  + k_load * (r_b[0] - r[0])) / A_c;
    double k_p = 4.0 * p->beta_e / p->V_t;
    double q = (A_c * (r_b[0] - r_a[0]) + (p_b - p_a) / k_p) / dt + p->C_t * 0.5 * (p_a + p_b);
    double u_ff = q / (p->D_p * p->K_m);
    /* position feedback, dead-zone inverse, saturation, conditional integration */
    double eps = r[0] - x;
    double u_d = u_ff + p->Kp * eps + s->v_i;
    double phi_r = 0.5 * (1.0 + tanh(u_ff / p->e0));
    double v = (phi_r * (u_d + s->theta2) / s->theta1
                + (1.0 - phi_r) * (u_d + s->theta4) / s->theta3);
    double v_max = p->v_max;
    s->v_last = s->v;
    s->v = v < -v_max ? -v_max : v > v_max ? v_max : v;
    if (fabs(v) <= v_max || (eps > 0.0) != (v > 0.0)) s->v_i += p->Ki * eps * dt;
    if (p->omega_L > 0.0) {
        double F_meas = p->A_c * p_L - F_a - p->m_c * r[2];
        s->F_load_hat += -expm1(-p->omega_L * dt) * (F_meas - s->F_load_hat);
    }
    s->u_ff = u_ff; s->z_hat = z_b; s->e = -eps;
    s->x_last = x; s->p_L_last = p_L; s->dt_last = dt;
    double next[4];
    filter_step(r, x_ref, ad, bd, next);
    for (int i = 0; i < 4; i++) s->r[i] = next[i];
}

/* The loop of orchestrator.experiment.direct.simulate (Gauss-Seidel, ideal sensors, x_ref held,
 * F_load = 0): rows 0 .. n-1 of ``out`` (n x 25, C order) get time, x, xdot, p_L, z, F_f, u, v,
 * x_d, e, and the law's outputs z_hat, sigma0_hat, sigma1_hat, sigma2_hat, beta_hat,
 * alpha2_hat, alpha3_hat, D_hat, theta1_hat .. theta4_hat, F_load_hat, u_delivered, u_ff.
 * Returns -1, or the row whose plant step the product would refuse. */
long run_loop(const double* plant, const double* law, const double* ad_lead,
              const double* bd_lead, const double* ad, const double* bd, double x_ref,
              double x_ref0, double dt, long n, double* out)
{
    const plant_t* P = (const plant_t*)plant;
    const law_t* p = (const law_t*)law;
    double state[4] = {0.0, 0.0, 0.0, 0.0};
    law_state_t s;
    (void)x_ref0;  /* the prefilter starts at rest on the measured x (bumpless) */
    law_reset(&s, p, state[0], state[1], state[2]);
    for (long k = 0; k < n; k++) {
        double t = k * dt;
        double x = state[0], xdot = state[1], p_L = state[2], z = state[3];
        double x_d = s.r[0];
        law_update(&s, p, x_ref, x, p_L, dt, ad_lead, bd_lead, ad, bd);
        double v = s.v;
        double* row = out + 25 * k;
        row[0] = t; row[1] = x; row[2] = xdot; row[3] = p_L; row[4] = z;
        row[5] = friction_force(xdot, z, P); row[6] = dead_zone(v, P); row[7] = s.v;
        row[8] = x_d; row[9] = x - x_d;
        row[10] = s.z_hat; row[11] = s.sigma0_hat; row[12] = s.sigma1_hat;
        row[13] = s.sigma2_hat; row[14] = s.beta_hat; row[15] = s.alpha2_hat;
        row[16] = s.alpha3_hat; row[17] = s.D_hat; row[18] = s.theta1; row[19] = s.theta2;
        row[20] = s.theta3; row[21] = s.theta4; row[22] = s.F_load_hat;
        row[23] = s.u_delivered; row[24] = s.u_ff;
        if (k < n - 1 && advance(state, v, 0.0, dt, P)) return k;
    }
    return -1;
}
