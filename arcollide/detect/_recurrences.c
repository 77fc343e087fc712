/*
 * Three recurrences over the samples of a log, compiled: the first-order linear
 * recurrence y_i = a_i y_i-1 + b_i of every filter in arcollide/detect/filters.py
 * (observer, rate low-passes), the presliding state driven by joint travel
 * (filters.presliding_state) and the play operator y_i = clip(y_i-1, x_i - w,
 * x_i + w) of arcollide/friction/standstill.py.
 *
 * Why it is written by hand: all three are sequential, one sample after another,
 * and numpy has no loop for any of them. The numpy formulations (a blocked scan
 * with rescaling for the linear recurrence and, over cumulative travel, for the
 * presliding state; a doubling scan of composed clamps for the play) spend tens
 * of array passes per sample to avoid a Python loop; a plain loop here is one pass. The linear recurrence here is the exact
 * sequential one (filters._sequential), rounding once per step, which the
 * blocked scan approximates to a few units in the last place.
 *
 * What checks it: tests/test_detect_filters.py and tests/test_detect_presliding.py
 * compare them with the numpy formulations and with per-sample Python loops;
 * tests/test_compiled.py the presliding state's own exp(x) - 1 with the C library's.
 *
 * It is optional, as arcollide/robot/_rigid.c: without it arcollide runs the
 * numpy formulations (setup.py, arcollide/_compiled.py).
 *
 * Interface (C-contiguous float64 buffers through the buffer protocol):
 *   linear(a, b, y, out):  a of m rows of 1 or n values, b and out of m rows of n, y of n
 *                          (the state before the first row; left at the last row's)
 *   play(w, x, y, out):    w of n half-widths, x and out of m rows of n, y of n (the
 *                          output before the first row; left at the last row's)
 *   presliding(distance, q, s, out[, stuck, stuck_step]):
 *                          distance of n, q and out of m rows of n, s of n (the state
 *                          at q's first row; left at the last row's); out's first row
 *                          is s, each later row i the state after the move from q[i-1]
 *                          to q[i]: s <- sign(dx) + (s - sign(dx)) exp(-|dx| / distance),
 *                          or s <- s + stuck_step[i] where stuck[i] (bool, m rows of n)
 *   expm1(x, out):         exp(x) - 1 of every x <= 0 into out (the presliding state's own,
 *                          below), for the tests
 * out may be b (or x) of linear and play: each row is read before it is written.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

/* Raised whenever the interface or the results change (arcollide/_compiled.py checks it). */
#define KERNEL_VERSION 2

static int get_doubles(PyObject *obj, Py_buffer *view, int writable, const char *name)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) < 0)
        return -1;
    if (view->itemsize != sizeof(double) || view->format == NULL || strcmp(view->format, "d") != 0) {
        PyErr_Format(PyExc_TypeError, "recurrence kernel: %s must be C-contiguous float64", name);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

static Py_ssize_t count(const Py_buffer *view) { return view->len / (Py_ssize_t)sizeof(double); }

static void release(Py_buffer *views, int got)
{
    for (int k = 0; k < got; k++)
        PyBuffer_Release(&views[k]);
}

/* The four float64 buffers, the last two writable: the third holds the n values of the
 * state, the second and the fourth the same number of rows of n; the caller checks the
 * first. On failure none is left held. */
static int get_four(PyObject *args, const char *names[4], Py_buffer views[4])
{
    PyObject *objs[4];
    if (!PyArg_ParseTuple(args, "OOOO", &objs[0], &objs[1], &objs[2], &objs[3]))
        return -1;
    for (int got = 0; got < 4; got++)
        if (get_doubles(objs[got], &views[got], got >= 2, names[got]) < 0) {
            release(views, got);
            return -1;
        }
    Py_ssize_t n = count(&views[2]);
    if (n < 1 || count(&views[1]) % n != 0 || count(&views[3]) != count(&views[1])) {
        PyErr_Format(PyExc_ValueError, "recurrence kernel: %s (%zd values) and %s (%zd) are not rows of %s's %zd",
                     names[1], count(&views[1]), names[3], count(&views[3]), names[2], n);
        release(views, 4);
        return -1;
    }
    return 0;
}

static PyObject *linear(PyObject *self, PyObject *args)
{
    static const char *names[4] = {"a", "b", "y", "out"};
    Py_buffer views[4];
    if (get_four(args, names, views) < 0)
        return NULL;
    Py_ssize_t n = count(&views[2]), m = count(&views[1]) / n, na = m ? count(&views[0]) / m : 0;
    if (m && !(count(&views[0]) == m || count(&views[0]) == m * n)) {
        PyErr_Format(PyExc_ValueError, "recurrence kernel: a has %zd values, not %zd rows of 1 or %zd", count(&views[0]),
                     m, n);
        release(views, 4);
        return NULL;
    }
    const double *a = views[0].buf, *b = views[1].buf;
    double *y = views[2].buf, *out = views[3].buf;
    Py_BEGIN_ALLOW_THREADS
    if (na == 1)
        for (Py_ssize_t i = 0; i < m; i++)
            for (Py_ssize_t j = 0; j < n; j++)
                out[i * n + j] = y[j] = a[i] * y[j] + b[i * n + j];
    else
        for (Py_ssize_t i = 0; i < m; i++)
            for (Py_ssize_t j = 0; j < n; j++)
                out[i * n + j] = y[j] = a[i * n + j] * y[j] + b[i * n + j];
    Py_END_ALLOW_THREADS
    release(views, 4);
    Py_RETURN_NONE;
}

static PyObject *play(PyObject *self, PyObject *args)
{
    static const char *names[4] = {"w", "x", "y", "out"};
    Py_buffer views[4];
    if (get_four(args, names, views) < 0)
        return NULL;
    Py_ssize_t n = count(&views[2]), m = count(&views[1]) / n;
    if (count(&views[0]) != n) {
        PyErr_Format(PyExc_ValueError, "recurrence kernel: w has %zd values, y %zd", count(&views[0]), n);
        release(views, 4);
        return NULL;
    }
    const double *w = views[0].buf, *x = views[1].buf;
    double *y = views[2].buf, *out = views[3].buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < m; i++)
        for (Py_ssize_t j = 0; j < n; j++) {
            /* min(max(y, lo), hi) with numpy's NaN rule: a NaN bound makes the output NaN */
            double xi = x[i * n + j], lo = xi - w[j], hi = xi + w[j], v = y[j];
            v = (v < lo || lo != lo) ? lo : v;
            v = (v > hi || hi != hi) ? hi : v;
            out[i * n + j] = y[j] = v;
        }
    Py_END_ALLOW_THREADS
    release(views, 4);
    Py_RETURN_NONE;
}

/* -- exp(x) - 1 of x <= 0, two at a time ------------------------------------------------
 *
 * The presliding state steps by exp(-|dx| / distance) - 1 at every moving sample. With
 * libm's expm1, a scalar call, the state of the detect benchmark's hour (21.6 M moves, its
 * arrays in cache) took 0.30 s; with this one, 4 ns a value on vectors of two (SSE2 on
 * x86-64, NEON on arm64) without branches, 0.20 s (measured in one run). It is:
 *
 * 1. k = nearest integer to x / ln 2 and r = x - k ln 2, with ln 2 in two parts (Cody and
 *    Waite; fdlibm's): LN2_HI has 32 significant bits, so k LN2_HI is exact for the
 *    |k| <= 87 met here; |r| <= ln(2)/2 (a little more where k rounds at a half).
 * 2. expm1 r = r + r^2 P(r), P the Taylor series to r^14: the first term left out,
 *    r^15/15! at |r| = ln(2)/2, is 1e-19, about 1/580 of the last bit of expm1 r
 *    there, so the coefficients are plain 1/n! (no fitted constants to trust).
 * 3. expm1 x = 2^k expm1 r + (2^k - 1): 2^k made from k's bits, 2^k - 1 exact down to
 *    k = -53 (below, it and the result round to -1), one rounding in the sum. For
 *    k = 0 (|x| < 0.35, the small moves between samples) the result is expm1 r
 *    itself, accurate relative to x however small.
 *
 * x below EXPM1_FLOOR is taken as the floor, where exp(x) - 1 rounds to -1 already; NaN
 * stays NaN. tests/test_compiled.py checks the values against the C library's
 * extended-precision expm1: within 1 unit in the last place. Built without fused
 * multiply-adds (-ffp-contract=off), they do not depend on the CPU or the C library.
 */
#define LN2_HI 6.93147180369123816490e-01
#define LN2_LO 1.90821492927058770002e-10
#define INV_LN2 1.44269504088896338700e+00
#define EXPM1_FLOOR -60.0
/* adding and subtracting 1.5 * 2^52 rounds a double below 2^51 to an integer (to even) */
#define ROUND_MAGIC 0x1.8p52
/* rows of a presliding block whose exponentials are computed before their steps (in cache) */
#define EXPM1_ROWS 256

typedef double v2d __attribute__((vector_size(16)));
typedef long long v2i __attribute__((vector_size(16)));
typedef unsigned long long v2u __attribute__((vector_size(16)));

/* P's coefficients from the highest power down: 1/14!, ..., 1/3!, 1/2! */
static const double EXPM1_TAYLOR[] = {
    1.0 / 87178291200.0, 1.0 / 6227020800.0, 1.0 / 479001600.0, 1.0 / 39916800.0, 1.0 / 3628800.0,
    1.0 / 362880.0,      1.0 / 40320.0,      1.0 / 5040.0,      1.0 / 720.0,      1.0 / 120.0,
    1.0 / 24.0,          1.0 / 6.0,          1.0 / 2.0,
};

static inline v2d expm1_pair(v2d x)
{
    const v2d floor_ = {EXPM1_FLOOR, EXPM1_FLOOR}, magic = {ROUND_MAGIC, ROUND_MAGIC};
    v2i below = x < floor_; /* a double comparison: SSE2's cmppd */
    x = (v2d)(((v2i)floor_ & below) | ((v2i)x & ~below));
    v2d shifted = x * (v2d){INV_LN2, INV_LN2} + magic;
    v2d k = shifted - magic;
    v2d r = (x - k * (v2d){LN2_HI, LN2_HI}) - k * (v2d){LN2_LO, LN2_LO};
    v2d poly = (v2d){EXPM1_TAYLOR[0], EXPM1_TAYLOR[0]};
    for (int c = 1; c < (int)(sizeof(EXPM1_TAYLOR) / sizeof(EXPM1_TAYLOR[0])); c++)
        poly = poly * r + (v2d){EXPM1_TAYLOR[c], EXPM1_TAYLOR[c]};
    v2d em1 = r + (r * r) * poly;
    /* shifted's low mantissa bits hold k (two's complement): its bits less magic's are k;
     * unsigned, so that a NaN's bits wrap instead of overflowing */
    v2u k_bits = (v2u)shifted - (v2u)magic;
    v2d scale = (v2d)((k_bits + 1023) << 52);
    return scale * em1 + (scale - (v2d){1.0, 1.0});
}

/* out[i] = expm1(x[i]) for i < len (x <= 0) */
static void expm1_array(const double *x, double *out, Py_ssize_t len)
{
    Py_ssize_t i = 0;
    for (; i + 2 <= len; i += 2) {
        v2d e = expm1_pair((v2d){x[i], x[i + 1]});
        out[i] = e[0];
        out[i + 1] = e[1];
    }
    if (i < len)
        out[i] = expm1_pair((v2d){x[i], 0.0})[0];
}

static PyObject *expm1_(PyObject *self, PyObject *args)
{
    PyObject *objs[2];
    if (!PyArg_ParseTuple(args, "OO", &objs[0], &objs[1]))
        return NULL;
    Py_buffer views[2];
    int got = 0;
    PyObject *result = NULL;
    for (; got < 2; got++)
        if (get_doubles(objs[got], &views[got], got == 1, got ? "out" : "x") < 0)
            goto done;
    if (count(&views[0]) != count(&views[1])) {
        PyErr_Format(PyExc_ValueError, "recurrence kernel: x has %zd values, out %zd", count(&views[0]),
                     count(&views[1]));
        goto done;
    }
    const double *x = views[0].buf;
    for (Py_ssize_t i = 0; i < count(&views[0]); i++)
        if (x[i] > 0.0) { /* the presliding state's steps are all <= 0; 2^k would run into the sign bit */
            PyErr_SetString(PyExc_ValueError, "recurrence kernel: expm1 takes x <= 0 (or NaN)");
            goto done;
        }
    Py_BEGIN_ALLOW_THREADS
    expm1_array(x, views[1].buf, count(&views[0]));
    Py_END_ALLOW_THREADS
    result = Py_None;
    Py_INCREF(result);
done:
    release(views, got);
    return result;
}

static PyObject *presliding(PyObject *self, PyObject *args)
{
    static const char *names[6] = {"distance", "q", "s", "out", "stuck_step", "stuck"};
    PyObject *objs[6] = {NULL, NULL, NULL, NULL, Py_None, Py_None};
    if (!PyArg_ParseTuple(args, "OOOO|OO", &objs[0], &objs[1], &objs[2], &objs[3], &objs[5], &objs[4]))
        return NULL;
    Py_buffer views[6];
    int got = 0;
    PyObject *result = NULL;
    for (; got < 5; got++) {
        if (got == 4 && objs[4] == Py_None)
            break;
        if (get_doubles(objs[got], &views[got], got == 2 || got == 3, names[got]) < 0)
            goto done;
    }
    Py_ssize_t n = count(&views[2]);
    if (n < 1 || count(&views[0]) != n || count(&views[1]) % n != 0 || count(&views[3]) != count(&views[1])) {
        PyErr_Format(PyExc_ValueError, "recurrence kernel: distance (%zd), q (%zd), s (%zd) and out (%zd) do not "
                     "describe rows of the same joints", count(&views[0]), count(&views[1]), n, count(&views[3]));
        goto done;
    }
    Py_ssize_t m = count(&views[1]) / n;
    const unsigned char *stuck = NULL;
    const double *stuck_step = NULL;
    if ((objs[4] == Py_None) != (objs[5] == Py_None)) {
        PyErr_SetString(PyExc_ValueError, "recurrence kernel: stuck and stuck_step go together");
        goto done;
    }
    if (objs[5] != Py_None) {
        if (PyObject_GetBuffer(objs[5], &views[5], PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0)
            goto done;
        got = 6;
        if (views[5].itemsize != 1 || views[5].format == NULL || strcmp(views[5].format, "?") != 0 ||
            views[5].len != count(&views[1]) || count(&views[4]) != count(&views[1])) {
            PyErr_SetString(PyExc_ValueError, "recurrence kernel: stuck (bool) and stuck_step must be q's shape");
            goto done;
        }
        stuck = views[5].buf;
        stuck_step = views[4].buf;
    }
    const double *distance = views[0].buf, *q = views[1].buf;
    double *state = views[2].buf, *out = views[3].buf;
    for (Py_ssize_t j = 0; j < n; j++)
        if (!(distance[j] > 0.0)) {
            PyErr_SetString(PyExc_ValueError, "recurrence kernel: presliding distance must be positive");
            goto done;
        }
    /* a block's exponents, then their exponentials (two at a time), then its steps */
    double *exponent = PyMem_Malloc(2 * EXPM1_ROWS * n * sizeof(double));
    if (exponent == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    double *decay = exponent + EXPM1_ROWS * n;
    Py_BEGIN_ALLOW_THREADS
    if (m > 0)
        for (Py_ssize_t j = 0; j < n; j++)
            out[j] = state[j];
    for (Py_ssize_t first = 1; first < m; first += EXPM1_ROWS) {
        Py_ssize_t rows = m - first < EXPM1_ROWS ? m - first : EXPM1_ROWS;
        for (Py_ssize_t i = 0; i < rows; i++)
            for (Py_ssize_t j = 0; j < n; j++) {
                Py_ssize_t at = (first + i) * n + j;
                exponent[i * n + j] = -fabs(q[at] - q[at - n]) / distance[j];
            }
        expm1_array(exponent, decay, rows * n);
        for (Py_ssize_t i = 0; i < rows; i++)
            for (Py_ssize_t j = 0; j < n; j++) {
                Py_ssize_t at = (first + i) * n + j;
                double s = state[j];
                if (stuck != NULL && stuck[at]) {
                    s = s + stuck_step[at];
                } else {
                    double dx = q[at] - q[at - n];
                    if (dx != 0.0) {
                        /* a = exp(-|dx| / d) = 1 + e and the step toward sign(dx) is sign(dx) (1 - a) =
                         * -sign(dx) e: expm1, exact for the small moves between samples; NaN in, NaN on */
                        double e = decay[i * n + j];
                        double drive = dx > 0.0 ? -e : e;
                        s = (1.0 + e) * s + drive;
                    }
                }
                out[at] = state[j] = s;
            }
    }
    Py_END_ALLOW_THREADS
    PyMem_Free(exponent);
    result = Py_None;
    Py_INCREF(result);
done:
    release(views, got);
    return result;
}

static PyMethodDef methods[] = {
    {"linear", linear, METH_VARARGS, "linear(a, b, y, out): y_i = a_i y_i-1 + b_i row by row into out."},
    {"play", play, METH_VARARGS, "play(w, x, y, out): y_i = clip(y_i-1, x_i - w, x_i + w) row by row into out."},
    {"presliding", presliding, METH_VARARGS,
     "presliding(distance, q, s, out[, stuck, stuck_step]): the presliding state row by row into out."},
    {"expm1", expm1_, METH_VARARGS, "expm1(x, out): exp(x) - 1 of every x <= 0 into out (the presliding state's)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_arcollide_recurrences", "Compiled recurrences of arcollide's filters.", -1, methods,
};

PyMODINIT_FUNC PyInit__arcollide_recurrences(void)
{
    PyObject *m = PyModule_Create(&module);
    if (m == NULL)
        return NULL;
    if (PyModule_AddIntConstant(m, "KERNEL_VERSION", KERNEL_VERSION) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
