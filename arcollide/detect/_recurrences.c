/*
 * Three recurrences over the samples of a log, compiled: the first-order linear
 * recurrence y_i = a_i y_i-1 + b_i of every filter in arcollide/detect/filters.py
 * (observer, rate low-passes), the presliding state driven by joint travel
 * (filters.presliding_state) and the play operator y_i = clip(y_i-1, x_i - w,
 * x_i + w) of arcollide/friction/standstill.py.
 *
 * Why it is written by hand: both are sequential, one sample after another, and
 * numpy has no loop for either. The numpy formulations (a blocked scan with
 * rescaling for the linear recurrence, a doubling scan of composed clamps for
 * the play) spend tens of array passes per sample to avoid a Python loop; a
 * plain loop here is one pass. The linear recurrence here is the exact
 * sequential one (filters._sequential), rounding once per step, which the
 * blocked scan approximates to a few units in the last place.
 *
 * What checks it: tests/test_detect_filters.py and tests/test_detect_presliding.py
 * compare both with the numpy formulations and with per-sample Python loops.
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
 * out may be b (or x): each row is read before it is written.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

/* Raised whenever the interface changes (arcollide/_compiled.py checks it). */
#define KERNEL_VERSION 1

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

/* The four float64 buffers, the last two writable: the third holds the n values of the
 * state, the second and the fourth the same number of rows of n; the caller checks the
 * first. */
static int get_four(PyObject *args, const char *names[4], Py_buffer views[4], int *got)
{
    PyObject *objs[4];
    if (!PyArg_ParseTuple(args, "OOOO", &objs[0], &objs[1], &objs[2], &objs[3]))
        return -1;
    for (*got = 0; *got < 4; (*got)++)
        if (get_doubles(objs[*got], &views[*got], *got >= 2, names[*got]) < 0)
            return -1;
    Py_ssize_t n = count(&views[2]);
    if (n < 1 || count(&views[1]) % n != 0 || count(&views[3]) != count(&views[1])) {
        PyErr_Format(PyExc_ValueError, "recurrence kernel: %s (%zd values) and %s (%zd) are not rows of %s's %zd",
                     names[1], count(&views[1]), names[3], count(&views[3]), names[2], n);
        return -1;
    }
    return 0;
}

static void release(Py_buffer *views, int got)
{
    for (int k = 0; k < got; k++)
        PyBuffer_Release(&views[k]);
}

static PyObject *linear(PyObject *self, PyObject *args)
{
    static const char *names[4] = {"a", "b", "y", "out"};
    Py_buffer views[4];
    int got = 0;
    if (get_four(args, names, views, &got) < 0) {
        release(views, got);
        return NULL;
    }
    Py_ssize_t n = count(&views[2]), m = count(&views[1]) / n, na = m ? count(&views[0]) / m : 0;
    if (m && !(count(&views[0]) == m || count(&views[0]) == m * n)) {
        PyErr_Format(PyExc_ValueError, "recurrence kernel: a has %zd values, not %zd rows of 1 or %zd", count(&views[0]),
                     m, n);
        release(views, got);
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
    release(views, got);
    Py_RETURN_NONE;
}

static PyObject *play(PyObject *self, PyObject *args)
{
    static const char *names[4] = {"w", "x", "y", "out"};
    Py_buffer views[4];
    int got = 0;
    if (get_four(args, names, views, &got) < 0) {
        release(views, got);
        return NULL;
    }
    Py_ssize_t n = count(&views[2]), m = count(&views[1]) / n;
    if (count(&views[0]) != n) {
        PyErr_Format(PyExc_ValueError, "recurrence kernel: w has %zd values, y %zd", count(&views[0]), n);
        release(views, got);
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
    release(views, got);
    Py_RETURN_NONE;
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
    Py_BEGIN_ALLOW_THREADS
    if (m > 0)
        for (Py_ssize_t j = 0; j < n; j++)
            out[j] = state[j];
    for (Py_ssize_t i = 1; i < m; i++)
        for (Py_ssize_t j = 0; j < n; j++) {
            Py_ssize_t at = i * n + j;
            double s = state[j];
            if (stuck != NULL && stuck[at]) {
                s = s + stuck_step[at];
            } else {
                double dx = q[at] - q[at - n];
                if (dx != 0.0) {
                    /* a = exp(-|dx| / d) = 1 + e and the step toward sign(dx) is sign(dx) (1 - a) = -sign(dx) e:
                     * one expm1, exact for the small moves between samples */
                    double e = expm1(-fabs(dx) / distance[j]);
                    double drive = dx > 0.0 ? -e : e;
                    s = (1.0 + e) * s + drive;
                } else if (dx != dx) {
                    s = dx; /* NaN in, NaN on */
                }
            }
            out[at] = state[j] = s;
        }
    Py_END_ALLOW_THREADS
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
