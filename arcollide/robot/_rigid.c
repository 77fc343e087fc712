/*
 * The momentum observer's model terms (p = M(q) q', g(q), C(q, q')^T q') of a
 * serial arm, compiled: the same world-frame recursion, the same operations in
 * the same order as arcollide/robot/dynamics.py's _observer.
 *
 * Why it is written by hand: the model terms are the largest step of
 * `arcollide detect` (an hour of 1 kHz log is 3.6 million samples). The numpy
 * formulation spends a few thousand elementwise calls on every block of
 * samples, each one pass over memory for one multiplication or addition; here
 * every intermediate of a sample stays in registers, and four samples go
 * through each operation at once (GCC/Clang vector extensions: two SSE2
 * instructions on baseline x86-64, NEON pairs on arm64; no CPU-specific
 * flags, so the wheel runs on every CPU of its platform).
 *
 * What checks it: tests/test_robot_dynamics.py compares it with the numpy
 * kernel (to rounding: both take the same snapped constants and numpy's cos
 * and sin) and, through observer_terms, with pinocchio.
 *
 * It is optional: where it cannot be built (no C compiler, another compiler),
 * arcollide uses the numpy kernel and gives the same terms.
 *
 * Interface (all arrays C-contiguous float64, no numpy headers: the buffer
 * protocol): observer(constants, n_joints, q, dq, p, g, ct) with q, dq, p, g, ct of
 * N * n_joints values (row-major (N, n)), and
 * constants as packed by dynamics._packed_constants (layout below).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

/* Raised whenever the Python side packs its constants differently (arcollide/_compiled.py
 * holds the version its callers expect). */
#define KERNEL_VERSION 1
#define MAX_JOINTS 64
/* Per joint: offset 3, turn_frame 9, has_unalign 1, unalign 9, mass 1, com 3, inertia 9, reflected 1. */
#define JOINT_WORDS 36
/* Before the joints: base rotation 9, base position 3, gravity 3. */
#define HEAD_WORDS 15
#ifndef LANES
#define LANES 2
#endif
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

typedef struct {
    double offset[3];
    double turn[3][3];
    int has_unalign;
    double unalign[3][3];
    double mass;
    double com[3];
    double inertia[3][3];
    double reflected;
} joint_const;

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

static INLINE void sincos_lanes(vd x, vd *sin_out, vd *cos_out)
{
    /* x 2/pi + 1.5 2^52 holds k in its low mantissa bits (two's complement, so k mod 4
     * is its two lowest bits for negative k too) */
    vd shifted = x * splat(TWO_OVER_PI) + splat(ROUND_MAGIC);
    vd k = shifted - splat(ROUND_MAGIC);
    vd r = ((x - k * splat(PIO2_1)) - k * splat(PIO2_2)) - k * splat(PIO2_3);
    vd z = r * r;
    vd sin_poly = splat(1.0 / 355687428096000.0);
    sin_poly = sin_poly * z + splat(-1.0 / 1307674368000.0);
    sin_poly = sin_poly * z + splat(1.0 / 6227020800.0);
    sin_poly = sin_poly * z + splat(-1.0 / 39916800.0);
    sin_poly = sin_poly * z + splat(1.0 / 362880.0);
    sin_poly = sin_poly * z + splat(-1.0 / 5040.0);
    sin_poly = sin_poly * z + splat(1.0 / 120.0);
    sin_poly = sin_poly * z + splat(-1.0 / 6.0);
    vd sin_r = r + r * z * sin_poly;
    vd cos_poly = splat(1.0 / 20922789888000.0);
    cos_poly = cos_poly * z + splat(-1.0 / 87178291200.0);
    cos_poly = cos_poly * z + splat(1.0 / 479001600.0);
    cos_poly = cos_poly * z + splat(-1.0 / 3628800.0);
    cos_poly = cos_poly * z + splat(1.0 / 40320.0);
    cos_poly = cos_poly * z + splat(-1.0 / 720.0);
    cos_poly = cos_poly * z + splat(1.0 / 24.0);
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

static int unpack(const double *w, Py_ssize_t words, int n, joint_const *jc, m33 *base_rot, v3 *base_pos,
                  double gravity[3])
{
    if (n < 1 || n > MAX_JOINTS || words != HEAD_WORDS + (Py_ssize_t)n * JOINT_WORDS) {
        PyErr_Format(PyExc_ValueError, "observer kernel: %zd constants do not describe %d joints (at most %d)",
                     words, n, MAX_JOINTS);
        return -1;
    }
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++)
            base_rot->m[r][c] = splat(w[3 * r + c]);
    *base_pos = (v3){splat(w[9]), splat(w[10]), splat(w[11])};
    memcpy(gravity, w + 12, 3 * sizeof(double));
    for (int i = 0; i < n; i++) {
        const double *u = w + HEAD_WORDS + (Py_ssize_t)i * JOINT_WORDS;
        joint_const *j = &jc[i];
        memcpy(j->offset, u, 3 * sizeof(double));
        memcpy(j->turn, u + 3, 9 * sizeof(double));
        j->has_unalign = u[12] != 0.0;
        memcpy(j->unalign, u + 13, 9 * sizeof(double));
        j->mass = u[22];
        memcpy(j->com, u + 23, 3 * sizeof(double));
        memcpy(j->inertia, u + 26, 9 * sizeof(double));
        j->reflected = u[35];
    }
    return 0;
}

static int get_doubles(PyObject *obj, Py_buffer *view, int writable, const char *name)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) < 0)
        return -1;
    if (view->itemsize != sizeof(double) || view->format == NULL || strcmp(view->format, "d") != 0) {
        PyErr_Format(PyExc_TypeError, "observer kernel: %s must be C-contiguous float64", name);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

/* Buffers of float64 named by names[k]; the last `outputs` writable; all of views[1]'s
 * length. Returns how many were acquired (all: count), releasing none on failure. */
static int get_all(PyObject **objs, const char **names, int count, int outputs, Py_buffer *views, int *got)
{
    for (*got = 0; *got < count; (*got)++)
        if (get_doubles(objs[*got], &views[*got], *got >= count - outputs, names[*got]) < 0)
            return -1;
    for (int k = 2; k < count; k++)
        if (views[k].len != views[1].len) {
            PyErr_Format(PyExc_ValueError, "observer kernel: %s has %zd values, %s %zd", names[k],
                         views[k].len / (Py_ssize_t)sizeof(double), names[1],
                         views[1].len / (Py_ssize_t)sizeof(double));
            return -1;
        }
    return 0;
}

static PyObject *observer(PyObject *self, PyObject *args)
{
    PyObject *objs[6];
    int n;
    static const char *names[6] = {"constants", "q", "dq", "p", "g", "ct"};
    if (!PyArg_ParseTuple(args, "OiOOOOO", &objs[0], &n, &objs[1], &objs[2], &objs[3], &objs[4], &objs[5]))
        return NULL;
    Py_buffer views[6];
    int got = 0;
    PyObject *result = NULL;
    if (get_all(objs, names, 6, 3, views, &got) < 0)
        goto done;

    joint_const jc[MAX_JOINTS];
    m33 base_rot;
    v3 base_pos;
    double gravity[3];
    if (unpack(views[0].buf, views[0].len / (Py_ssize_t)sizeof(double), n, jc, &base_rot, &base_pos, gravity) < 0)
        goto done;
    Py_ssize_t values = views[1].len / (Py_ssize_t)sizeof(double);
    if (values % n != 0) {
        PyErr_Format(PyExc_ValueError, "observer kernel: %zd values are not rows of %d joints", values, n);
        goto done;
    }
    Py_ssize_t samples = values / n;
    const double *q = views[1].buf, *dq = views[2].buf;
    double *p = views[3].buf, *g = views[4].buf, *ct = views[5].buf;

    Py_BEGIN_ALLOW_THREADS
    vd ql[MAX_JOINTS], dl[MAX_JOINTS], pl[MAX_JOINTS], gl[MAX_JOINTS], tl[MAX_JOINTS];
    for (Py_ssize_t s0 = 0; s0 < samples; s0 += LANES) {
        int lanes = samples - s0 < LANES ? (int)(samples - s0) : LANES;
        for (int i = 0; i < n; i++)
            for (int k = 0; k < LANES; k++) {
                /* a short last group repeats its last sample in the spare lanes */
                Py_ssize_t at = (s0 + (k < lanes ? k : lanes - 1)) * n + i;
                ql[i][k] = q[at];
                dl[i][k] = dq[at];
            }
        observer_lanes(jc, n, &base_rot, base_pos, gravity, ql, dl, pl, gl, tl);
        for (int k = 0; k < lanes; k++)
            for (int i = 0; i < n; i++) {
                Py_ssize_t at = (s0 + k) * n + i;
                p[at] = pl[i][k];
                g[at] = gl[i][k];
                ct[at] = tl[i][k];
            }
    }
    Py_END_ALLOW_THREADS
    result = Py_None;
    Py_INCREF(result);
done:
    for (int k = 0; k < got; k++)
        PyBuffer_Release(&views[k]);
    return result;
}

static PyObject *sincos_values(PyObject *self, PyObject *args)
{
    PyObject *objs[4];
    static const char *names[4] = {"", "x", "sin", "cos"};
    if (!PyArg_ParseTuple(args, "OOO", &objs[1], &objs[2], &objs[3]))
        return NULL;
    objs[0] = objs[1]; /* get_all compares lengths with views[1] */
    Py_buffer views[4];
    int got = 0;
    PyObject *result = NULL;
    if (get_all(objs, names, 4, 2, views, &got) < 0)
        goto done;
    const double *x = views[1].buf;
    double *s = views[2].buf, *c = views[3].buf;
    Py_ssize_t count = views[1].len / (Py_ssize_t)sizeof(double);
    for (Py_ssize_t i0 = 0; i0 < count; i0 += LANES) {
        vd xl = splat(0.0), sl, cl;
        for (int k = 0; k < LANES && i0 + k < count; k++)
            xl[k] = x[i0 + k];
        sincos_lanes(xl, &sl, &cl);
        for (int k = 0; k < LANES && i0 + k < count; k++) {
            s[i0 + k] = sl[k];
            c[i0 + k] = cl[k];
        }
    }
    result = Py_None;
    Py_INCREF(result);
done:
    for (int k = 0; k < got; k++)
        PyBuffer_Release(&views[k]);
    return result;
}

static PyMethodDef methods[] = {
    {"observer", observer, METH_VARARGS,
     "observer(constants, n_joints, q, dq, p, g, ct): the observer's model terms into p, g, ct."},
    {"sincos", sincos_values, METH_VARARGS, "sincos(x, sin, cos): the kernel's sine and cosine of x."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_arcollide_rigid", "Compiled observer terms of arcollide.robot.dynamics.", -1,
    methods,
};

PyMODINIT_FUNC PyInit__arcollide_rigid(void)
{
    PyObject *m = PyModule_Create(&module);
    if (m == NULL)
        return NULL;
    if (PyModule_AddIntConstant(m, "KERNEL_VERSION", KERNEL_VERSION) < 0 ||
        PyModule_AddIntConstant(m, "MAX_JOINTS", MAX_JOINTS) < 0 ||
        PyModule_AddIntConstant(m, "JOINT_WORDS", JOINT_WORDS) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
