/*
 * The momentum observer's model terms (p = M(q) q', g(q), C(q, q')^T q') of a
 * serial arm, compiled: the same world-frame recursion, the same operations in
 * the same order as arcollide/robot/dynamics.py's _observer.
 *
 * Why it is written by hand: the model terms are the largest step of
 * `arcollide detect` (an hour of 1 kHz log is 3.6 million samples). The numpy
 * formulation spends a few thousand elementwise calls on every block of
 * samples, each one pass over memory for one multiplication or addition. Here
 * every intermediate of a sample stays in registers, and several samples go
 * through each operation at once (GCC/Clang vector extensions): two on any CPU
 * of the platform (SSE2 on x86-64, NEON on arm64), four where an x86-64 CPU has
 * AVX2, chosen at run time. No fused multiply-adds and no CPU-specific build
 * flags: one build runs on every CPU of its platform and rounds alike on all.
 *
 * What checks it: tests/test_robot_dynamics.py compares it with the numpy kernel
 * (to a few units in the last place: the same snapped constants, its own sine and
 * cosine against numpy's), its sine and cosine with an extended-precision
 * reference, both lane widths with each other (bit for bit), and, through
 * observer_terms, with pinocchio.
 *
 * It is optional: where it cannot be built (no C compiler, another compiler),
 * arcollide uses the numpy kernel and gives the same terms.
 *
 * Files: this one (the Python module), _rigid.h (what the units share),
 * _rigid_lanes.h (the vector code, included by _rigid_baseline.c and _rigid_avx2.c).
 *
 * Interface (all arrays C-contiguous float64, no numpy headers: the buffer
 * protocol): observer(constants, n_joints, q, dq, p, g, ct[, path]) with q, dq, p,
 * g, ct of N * n_joints values (row-major (N, n)); path "baseline" or "avx2" (one
 * of PATHS; PATH is the one used by default) for tests; and constants as packed
 * by dynamics._packed_constants (layout below).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <string.h>

#include "_rigid.h"

/* Raised whenever the Python side packs its constants differently (arcollide/_compiled.py
 * holds the version its callers expect). */
#define KERNEL_VERSION 1
/* Per joint: offset 3, turn_frame 9, has_unalign 1, unalign 9, mass 1, com 3, inertia 9, reflected 1. */
#define JOINT_WORDS 36
/* Before the joints: base rotation 9, base position 3, gravity 3. */
#define HEAD_WORDS 15

typedef void (*rows_fn)(const rigid_model *, const double *, const double *, double *, double *, double *,
                        ptrdiff_t);
typedef void (*sincos_fn)(const double *, double *, double *, ptrdiff_t);

typedef struct {
    const char *name;
    rows_fn rows;
    sincos_fn sincos;
} kernel_path;

static const kernel_path baseline_path = {"baseline", observer_rows_baseline, sincos_values_baseline};
#ifdef RIGID_HAVE_AVX2
static const kernel_path avx2_path = {"avx2", observer_rows_avx2, sincos_values_avx2};
#endif

static int cpu_has_avx2(void)
{
#ifdef RIGID_HAVE_AVX2
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") != 0;
#else
    return 0;
#endif
}

/* The path named `name` (NULL: the CPU's best), or NULL with an exception set. */
static const kernel_path *choose(const char *name)
{
    if (name == NULL) {
#ifdef RIGID_HAVE_AVX2
        if (cpu_has_avx2())
            return &avx2_path;
#endif
        return &baseline_path;
    }
    if (strcmp(name, "baseline") == 0)
        return &baseline_path;
#ifdef RIGID_HAVE_AVX2
    if (strcmp(name, "avx2") == 0 && cpu_has_avx2())
        return &avx2_path;
#endif
    PyErr_Format(PyExc_ValueError, "observer kernel: path '%s' is not available here", name);
    return NULL;
}

static int unpack(const double *w, Py_ssize_t words, int n, rigid_model *model)
{
    if (n < 1 || n > MAX_JOINTS || words != HEAD_WORDS + (Py_ssize_t)n * JOINT_WORDS) {
        PyErr_Format(PyExc_ValueError, "observer kernel: %zd constants do not describe %d joints (at most %d)",
                     words, n, MAX_JOINTS);
        return -1;
    }
    model->n = n;
    memcpy(model->base_rot, w, 9 * sizeof(double));
    memcpy(model->base_pos, w + 9, 3 * sizeof(double));
    memcpy(model->gravity, w + 12, 3 * sizeof(double));
    for (int i = 0; i < n; i++) {
        const double *u = w + HEAD_WORDS + (Py_ssize_t)i * JOINT_WORDS;
        joint_const *j = &model->joints[i];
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
    const char *path_name = NULL;
    static const char *names[6] = {"constants", "q", "dq", "p", "g", "ct"};
    if (!PyArg_ParseTuple(args, "OiOOOOO|z", &objs[0], &n, &objs[1], &objs[2], &objs[3], &objs[4], &objs[5],
                          &path_name))
        return NULL;
    const kernel_path *path = choose(path_name);
    if (path == NULL)
        return NULL;
    Py_buffer views[6];
    int got = 0;
    PyObject *result = NULL;
    rigid_model *model = NULL;
    if (get_all(objs, names, 6, 3, views, &got) < 0)
        goto done;
    model = PyMem_Malloc(sizeof(rigid_model));
    if (model == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    if (unpack(views[0].buf, views[0].len / (Py_ssize_t)sizeof(double), n, model) < 0)
        goto done;
    Py_ssize_t values = views[1].len / (Py_ssize_t)sizeof(double);
    if (values % n != 0) {
        PyErr_Format(PyExc_ValueError, "observer kernel: %zd values are not rows of %d joints", values, n);
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS
    path->rows(model, views[1].buf, views[2].buf, views[3].buf, views[4].buf, views[5].buf, values / n);
    Py_END_ALLOW_THREADS
    result = Py_None;
    Py_INCREF(result);
done:
    PyMem_Free(model);
    for (int k = 0; k < got; k++)
        PyBuffer_Release(&views[k]);
    return result;
}

static PyObject *sincos_values(PyObject *self, PyObject *args)
{
    PyObject *objs[4];
    const char *path_name = NULL;
    static const char *names[4] = {"", "x", "sin", "cos"};
    if (!PyArg_ParseTuple(args, "OOO|z", &objs[1], &objs[2], &objs[3], &path_name))
        return NULL;
    const kernel_path *path = choose(path_name);
    if (path == NULL)
        return NULL;
    objs[0] = objs[1]; /* get_all compares lengths with views[1] */
    Py_buffer views[4];
    int got = 0;
    PyObject *result = NULL;
    if (get_all(objs, names, 4, 2, views, &got) < 0)
        goto done;
    path->sincos(views[1].buf, views[2].buf, views[3].buf, views[1].len / (Py_ssize_t)sizeof(double));
    result = Py_None;
    Py_INCREF(result);
done:
    for (int k = 0; k < got; k++)
        PyBuffer_Release(&views[k]);
    return result;
}

static PyMethodDef methods[] = {
    {"observer", observer, METH_VARARGS,
     "observer(constants, n_joints, q, dq, p, g, ct[, path]): the observer's model terms into p, g, ct."},
    {"sincos", sincos_values, METH_VARARGS, "sincos(x, sin, cos[, path]): the kernel's sine and cosine of x."},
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
    PyObject *paths = cpu_has_avx2() ? Py_BuildValue("(ss)", "baseline", "avx2") : Py_BuildValue("(s)", "baseline");
    if (paths == NULL || PyModule_AddObject(m, "PATHS", paths) < 0) {
        Py_XDECREF(paths);
        Py_DECREF(m);
        return NULL;
    }
    if (PyModule_AddIntConstant(m, "KERNEL_VERSION", KERNEL_VERSION) < 0 ||
        PyModule_AddIntConstant(m, "MAX_JOINTS", MAX_JOINTS) < 0 ||
        PyModule_AddIntConstant(m, "JOINT_WORDS", JOINT_WORDS) < 0 ||
        PyModule_AddStringConstant(m, "PATH", choose(NULL)->name) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
