/*
 * The observer kernel on vectors of LANES samples, included by _rigid_baseline.c
 * (two lanes, SSE2 on x86-64, NEON on arm64) and _rigid_avx2.c (four, AVX2): each
 * defines LANES, ROWS_NAME and SINCOS_NAME first. The recursion is the numpy kernel's
 * (arcollide/robot/dynamics.py, _observer), operation for operation; see _rigid.c.
 */
#include <math.h>

#include "_rigid.h"

/* Everything on vectors inlined: a vector wider than the baseline's registers passed to a
 * function goes through memory. */
#define INLINE inline __attribute__((always_inline))

typedef double vd __attribute__((vector_size(LANES * sizeof(double))));

typedef struct {
    vd x, y, z;
} v3;

typedef struct {
    vd m[3][3];
} m33;


static INLINE vd splat(double a) { return a - (vd){0}; }

static INLINE v3 add3(v3 a, v3 b) { return (v3){a.x + b.x, a.y + b.y, a.z + b.z}; }
static INLINE v3 sub3(v3 a, v3 b) { return (v3){a.x - b.x, a.y - b.y, a.z - b.z}; }
static INLINE v3 scale3(v3 a, vd s) { return (v3){a.x * s, a.y * s, a.z * s}; }

static INLINE v3 cross3(v3 a, v3 b)
{
    return (v3){a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}

static INLINE vd dot3(v3 a, v3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }

static INLINE vd comp(v3 a, int i) { return i == 0 ? a.x : (i == 1 ? a.y : a.z); }

/* sum_k coef[k] * comp[k], skipping zero coefficients and multiplications by +-1,
 * in k order: what dynamics._lin_comb computes, so both kernels round alike. */
static INLINE vd lin_comb(const double coef[3], const vd comps[3])
{
    vd acc = splat(0.0);
    int started = 0;
    for (int k = 0; k < 3; k++) {
        double c = coef[k];
        vd term;
        if (c == 0.0)
            continue;
        if (c == 1.0)
            term = comps[k];
        else if (c == -1.0)
            term = -comps[k];
        else
            term = splat(c) * comps[k];
        acc = started ? acc + term : term;
        started = 1;
    }
    return acc;
}

/* rot @ const (const 3x3 constant). */
static INLINE m33 mat_const(const m33 *rot, const double c[3][3])
{
    m33 out;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            double coef[3] = {c[0][j], c[1][j], c[2][j]};
            out.m[i][j] = lin_comb(coef, rot->m[i]);
        }
    return out;
}

/* rot @ vec (vec a constant 3-vector). */
static INLINE v3 mat_vec_const(const m33 *rot, const double v[3])
{
    return (v3){lin_comb(v, rot->m[0]), lin_comb(v, rot->m[1]), lin_comb(v, rot->m[2])};
}

static INLINE v3 mat_vec(const m33 *rot, v3 v)
{
    vd r[3];
    for (int i = 0; i < 3; i++)
        r[i] = rot->m[i][0] * v.x + rot->m[i][1] * v.y + rot->m[i][2] * v.z;
    return (v3){r[0], r[1], r[2]};
}

static INLINE v3 mat_t_vec(const m33 *rot, v3 v)
{
    vd r[3];
    for (int i = 0; i < 3; i++)
        r[i] = rot->m[0][i] * v.x + rot->m[1][i] * v.y + rot->m[2][i] * v.z;
    return (v3){r[0], r[1], r[2]};
}

/* const @ v (const 3x3 constant). */
static INLINE v3 const_vec(const double c[3][3], v3 v)
{
    vd comps[3] = {v.x, v.y, v.z};
    return (v3){lin_comb(c[0], comps), lin_comb(c[1], comps), lin_comb(c[2], comps)};
}

/* -- sine and cosine of LANES angles ---------------------------------------------------
 *
 * numpy's float64 cos and sin are scalar loops (13-18 ns a value measured, against
 * 0.2-0.7 ns for a product or an exp): two of them per joint and sample cost more
 * than the whole recursion below. So they are computed here, on vectors:
 *
 * 1. k = nearest integer to x / (pi/2) and r = x - k pi/2, with pi/2 split into three
 *    parts (Cody and Waite): PIO2_1 and PIO2_2 have 33 significant bits, so k times
 *    each is exact for |k| < 2^20, and r carries the error of PIO2_3's product only.
 *    |r| <= pi/4 (a little more where k is rounded at a half).
 * 2. sin r and cos r by their Taylor series to r^17 and r^16: the first term left out,
 *    r^19/19! and r^18/18! at |r| = pi/4, is below 1e-17, a tenth of the last bit, so
 *    the coefficients are plain 1/n! (no fitted constants to trust).
 * 3. the quadrant k mod 4 swaps and negates them.
 *
 * Lanes beyond |x| <= TRIG_REDUCED_MAX (where 1. stays exact) or not finite go to
 * libm's cos and sin. The results are within a few units in the last place of libm's
 * (tests/test_robot_dynamics.py checks them against numpy's over many turns); they do
 * not depend on the CPU or the C library, as libm's may.
 */
#define PIO2_1 0x1.921fb54400000p+0
#define PIO2_2 0x1.0b4611a600000p-34
#define PIO2_3 0x1.3198a2e037073p-69
#define TWO_OVER_PI 0.63661977236758134307553505349005744813783858296182579499
#define TRIG_REDUCED_MAX 1.0e5
/* adding and subtracting 1.5 * 2^52 rounds a double below 2^51 to an integer (to even) */
#define ROUND_MAGIC 0x1.8p52

typedef unsigned long long vu __attribute__((vector_size(LANES * sizeof(unsigned long long))));

/* Every lane operation below on 64-bit integers is an SSE2 one (and, or, xor, shifts,
 * subtraction): comparisons and conversions of 64-bit lanes are not, and compilers
 * emulate them with branches, which cost 2x on angles in random quadrants (measured). */
static INLINE vd select_vd(vu mask, vd yes, vd no)
{
    return (vd)(((vu)yes & mask) | ((vu)no & ~mask));
}

/* The series' coefficients from the highest power down: sin r = r + r z S(z) and
 * cos r = 1 - z/2 + z^2 C(z), z = r^2; 1/n! with alternating signs. */
static const double SIN_TAYLOR[] = {
    1.0 / 355687428096000.0, -1.0 / 1307674368000.0, 1.0 / 6227020800.0, -1.0 / 39916800.0,
    1.0 / 362880.0,          -1.0 / 5040.0,          1.0 / 120.0,        -1.0 / 6.0,
};
static const double COS_TAYLOR[] = {
    1.0 / 20922789888000.0, -1.0 / 87178291200.0, 1.0 / 479001600.0, -1.0 / 3628800.0,
    1.0 / 40320.0,          -1.0 / 720.0,         1.0 / 24.0,
};
#define TERMS(table) ((int)(sizeof(table) / sizeof(table[0])))

/* sum_k coef[k] z^(terms-1-k) by Horner's rule */
static INLINE vd horner(vd z, const double *coef, int terms)
{
    vd acc = splat(coef[0]);
    for (int k = 1; k < terms; k++)
        acc = acc * z + splat(coef[k]);
    return acc;
}

static INLINE void sincos_lanes(vd x, vd *sin_out, vd *cos_out)
{
    /* x 2/pi + 1.5 2^52 holds k in its low mantissa bits (two's complement, so k mod 4
     * is its two lowest bits for negative k too) */
    vd shifted = x * splat(TWO_OVER_PI) + splat(ROUND_MAGIC);
    vd k = shifted - splat(ROUND_MAGIC);
    vd r = ((x - k * splat(PIO2_1)) - k * splat(PIO2_2)) - k * splat(PIO2_3);
    vd z = r * r;
    vd sin_r = r + r * z * horner(z, SIN_TAYLOR, TERMS(SIN_TAYLOR));
    vd cos_poly = horner(z, COS_TAYLOR, TERMS(COS_TAYLOR));
    /* 1 - z/2 rounded once, then what that rounding lost (as libm's kernels do) */
    vd half_z = splat(0.5) * z;
    vd w = splat(1.0) - half_z;
    vd cos_r = w + (((splat(1.0) - w) - half_z) + z * z * cos_poly);

    vu quadrant = (vu)shifted;
    vu one = quadrant - quadrant + 1;
    vu odd = (vu){0} - (quadrant & one); /* all ones in odd quadrants */
    vd s = select_vd(odd, cos_r, sin_r);
    vd c = select_vd(odd, sin_r, cos_r);
    /* sin is negative in quadrants 2 and 3, cos in 1 and 2: their sign bits */
    s = (vd)((vu)s ^ (((quadrant >> 1) & one) << 63));
    c = (vd)((vu)c ^ ((((quadrant + one) >> 1) & one) << 63));
    for (int lane = 0; lane < LANES; lane++)
        if (!(x[lane] >= -TRIG_REDUCED_MAX && x[lane] <= TRIG_REDUCED_MAX)) { /* NaN too */
            s[lane] = sin(x[lane]);
            c[lane] = cos(x[lane]);
        }
    *sin_out = s;
    *cos_out = c;
}

/* The observer terms of LANES samples; q, dq and the outputs are per joint, one lane per
 * sample. */
static INLINE void observer_lanes(const joint_const *jc, int n, const m33 *base_rot, v3 base_pos,
                           const double gravity[3], const vd *q, const vd *dq,
                           vd *p_out, vd *g_out, vd *ct_out)
{
    v3 origin[MAX_JOINTS], axis[MAX_JOINTS], com[MAX_JOINTS], s_v[MAX_JOINTS];
    v3 omega_prev[MAX_JOINTS], v_prev[MAX_JOINTS], ang[MAX_JOINTS], lin[MAX_JOINTS];
    m33 rot = *base_rot;
    v3 pos = base_pos;
    m33 rots[MAX_JOINTS];

    /* _frames */
    for (int i = 0; i < n; i++) {
        const joint_const *j = &jc[i];
        pos = add3(pos, mat_vec_const(&rot, j->offset));
        m33 rj = mat_const(&rot, j->turn);
        origin[i] = pos;
        axis[i] = (v3){rj.m[0][2], rj.m[1][2], rj.m[2][2]};
        vd c, s;
        sincos_lanes(q[i], &s, &c);
        for (int r = 0; r < 3; r++) {
            vd r0 = rj.m[r][0], r1 = rj.m[r][1];
            rot.m[r][0] = r0 * c + r1 * s;
            rot.m[r][1] = r1 * c - r0 * s;
            rot.m[r][2] = rj.m[r][2];
        }
        if (j->has_unalign)
            rot = mat_const(&rot, j->unalign);
        rots[i] = rot;
        com[i] = add3(pos, mat_vec_const(&rot, j->com));
    }

    /* _velocities */
    v3 omega = {splat(0.0), splat(0.0), splat(0.0)};
    v3 v_origin = omega;
    for (int i = 0; i < n; i++) {
        const joint_const *j = &jc[i];
        v3 z = axis[i], o = origin[i];
        s_v[i] = cross3(o, z);
        omega_prev[i] = omega;
        v_prev[i] = v_origin;
        omega = add3(omega, scale3(z, dq[i]));
        v_origin = add3(v_origin, scale3(s_v[i], dq[i]));
        v3 c = com[i];
        lin[i] = scale3(add3(v_origin, cross3(omega, c)), splat(j->mass));
        v3 inertia_omega = mat_vec(&rots[i], const_vec(j->inertia, mat_t_vec(&rots[i], omega)));
        ang[i] = add3(inertia_omega, cross3(c, lin[i]));
    }

    /* suffix sums and the terms; _gravity's sums alongside */
    v3 ang_sum = ang[n - 1], lin_sum = lin[n - 1];
    v3 mc_sum = scale3(com[n - 1], splat(jc[n - 1].mass));
    double m_sum = jc[n - 1].mass;
    v3 g_vec = {splat(gravity[0]), splat(gravity[1]), splat(gravity[2])};
    for (int i = n - 1; i >= 0; i--) {
        if (i < n - 1) {
            /* _suffix_sums adds the outer sum to the item: acc + items[i] */
            ang_sum = add3(ang_sum, ang[i]);
            lin_sum = add3(lin_sum, lin[i]);
            mc_sum = add3(mc_sum, scale3(com[i], splat(jc[i].mass)));
            m_sum = m_sum + jc[i].mass;
        }
        v3 z = axis[i], o = origin[i];
        p_out[i] = dot3(z, sub3(ang_sum, cross3(o, lin_sum))) + splat(jc[i].reflected) * dq[i];
        ct_out[i] = dot3(ang_sum, cross3(omega_prev[i], z))
                    + dot3(lin_sum, add3(cross3(omega_prev[i], s_v[i]), cross3(v_prev[i], z)));
        v3 moment = sub3(mc_sum, scale3(o, splat(m_sum)));
        g_out[i] = -dot3(z, cross3(moment, g_vec));
    }
}


/* The row loops of this lane width: LANES samples through each operation. */
void ROWS_NAME(const rigid_model *model, const double *q, const double *dq, double *p, double *g, double *ct,
               ptrdiff_t samples)
{
    int n = model->n;
    m33 base_rot;
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++)
            base_rot.m[r][c] = splat(model->base_rot[r][c]);
    v3 base_pos = {splat(model->base_pos[0]), splat(model->base_pos[1]), splat(model->base_pos[2])};
    vd ql[MAX_JOINTS], dl[MAX_JOINTS], pl[MAX_JOINTS], gl[MAX_JOINTS], tl[MAX_JOINTS];
    for (ptrdiff_t s0 = 0; s0 < samples; s0 += LANES) {
        int lanes = samples - s0 < LANES ? (int)(samples - s0) : LANES;
        for (int i = 0; i < n; i++)
            for (int k = 0; k < LANES; k++) {
                /* a short last group repeats its last sample in the spare lanes */
                ptrdiff_t at = (s0 + (k < lanes ? k : lanes - 1)) * n + i;
                ql[i][k] = q[at];
                dl[i][k] = dq[at];
            }
        observer_lanes(model->joints, n, &base_rot, base_pos, model->gravity, ql, dl, pl, gl, tl);
        for (int k = 0; k < lanes; k++)
            for (int i = 0; i < n; i++) {
                ptrdiff_t at = (s0 + k) * n + i;
                p[at] = pl[i][k];
                g[at] = gl[i][k];
                ct[at] = tl[i][k];
            }
    }
}

void SINCOS_NAME(const double *x, double *s, double *c, ptrdiff_t count)
{
    for (ptrdiff_t i0 = 0; i0 < count; i0 += LANES) {
        vd xl = splat(0.0), sl, cl;
        for (int k = 0; k < LANES && i0 + k < count; k++)
            xl[k] = x[i0 + k];
        sincos_lanes(xl, &sl, &cl);
        for (int k = 0; k < LANES && i0 + k < count; k++) {
            s[i0 + k] = sl[k];
            c[i0 + k] = cl[k];
        }
    }
}
