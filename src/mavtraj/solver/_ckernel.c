/*
 * Optional C twin of mavtraj.solver._kernel and the free-time root search in _solve.py.
 *
 * Same formulas, same operation order and the same series coefficients as the Python
 * code, compiled with -ffp-contract=off so that no fused multiply-add changes a rounding:
 * the results agree with the pure-Python kernel to the last bit on the same libm (tested in
 * tests/unit/test_solver_ckernel.py). If this extension is not built, the Python kernel is
 * used; nothing else changes.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

#define NTERMS 17
#define NSHORT 11
#define SERIES_MAX_X 0.5
#define TF_RTOL 1e-13
#define MAX_STRETCH 1099511627776.0 /* 2^40 */

static double C11[NTERMS], C12[NTERMS];

static void init_series(void) {
    for (int j = 0; j < NTERMS; j++) {
        int k11 = j + 2, k12 = j + 1;
        double f11 = 1.0, f12 = 1.0;
        for (int i = 2; i <= k11 + 1; i++) f11 *= (double)i;
        for (int i = 2; i <= k12 + 1; i++) f12 *= (double)i;
        C11[j] = ((k11 % 2) ? -1.0 : 1.0) * (ldexp(1.0, k11) - 2.0) / f11;
        C12[j] = ((k12 % 2) ? 1.0 : -1.0) * (ldexp(1.0, k12) - 1.0) / f12;
    }
}

typedef struct { double f1, g11, g12, g22, e; } Gram;

static Gram gram(double x) {
    Gram g;
    if (x == 0.0) {
        g.f1 = 1.0; g.g11 = 1.0 / 3.0; g.g12 = 0.5; g.g22 = 1.0; g.e = 1.0;
        return g;
    }
    double em = expm1(-x);
    g.e = 1.0 + em;
    g.f1 = -em / x;
    g.g22 = -em * (2.0 + em) / (2.0 * x);
    if (x < SERIES_MAX_X) {
        int n = (x < 0.1) ? NSHORT : NTERMS;
        double a = C11[n - 1], b = C12[n - 1];
        for (int j = n - 2; j >= 0; j--) {
            a = C11[j] + x * a;
            b = C12[j] + x * b;
        }
        g.g11 = a;
        g.g12 = b;
    } else {
        g.g11 = (1.0 - 2.0 * g.f1 + g.g22) / (x * x);
        g.g12 = (g.f1 - g.g22) / x;
    }
    return g;
}

typedef struct { double p0[3], v0[3], pf[3], vf[3], m, kd; } Problem;

/* lam1, lam2, J_u and H_u at duration tf (the unrolled loop of _kernel.exact_axes). */
static void axes(const Problem *P, double tf, double *alpha_out, double *q_out, double *f1_out,
                 double l1[3], double l2[3], double *ju, double *hu) {
    double alpha = P->kd / P->m;
    double q = alpha * tf;
    Gram g = gram(q);
    double a11 = tf * tf * tf * g.g11, a12 = tf * tf * g.g12, a22 = tf * g.g22;
    double m2 = P->m * P->m;
    double inv = m2 / (a11 * a22 - a12 * a12);
    double tf1 = tf * g.f1;
    double d1[3], d2[3];
    for (int i = 0; i < 3; i++) {
        d1[i] = P->pf[i] - P->p0[i] - P->v0[i] * tf1;
        d2[i] = P->vf[i] - P->v0[i] * g.e;
        l1[i] = (a22 * d1[i] - a12 * d2[i]) * inv;
        l2[i] = (a11 * d2[i] - a12 * d1[i]) * inv;
    }
    *ju = 0.5 * (d1[0] * l1[0] + d1[1] * l1[1] + d1[2] * l1[2] + d2[0] * l2[0] + d2[1] * l2[1] +
                 d2[2] * l2[2]);
    *hu = -0.5 * (l2[0] * l2[0] + l2[1] * l2[1] + l2[2] * l2[2]) / m2 -
          (P->vf[0] * (l1[0] - alpha * l2[0]) + P->vf[1] * (l1[1] - alpha * l2[1]) +
           P->vf[2] * (l1[2] - alpha * l2[2]));
    *alpha_out = alpha;
    *q_out = q;
    *f1_out = g.f1;
}

/* (H_u, dH_u/dtf): _kernel.exact_hamiltonian_dt. */
static void hamiltonian_dt(const Problem *P, double tf, double *h_out, double *dh_out) {
    double alpha = P->kd / P->m;
    Gram g = gram(alpha * tf);
    double a11 = tf * tf * tf * g.g11, a12 = tf * tf * g.g12, a22 = tf * g.g22;
    double m2 = P->m * P->m;
    double inv = 1.0 / (a11 * a22 - a12 * a12);
    double tf1 = tf * g.f1, e = g.e;
    double h = 0.0, dh = 0.0;
    for (int i = 0; i < 3; i++) {
        double d1 = P->pf[i] - P->p0[i] - P->v0[i] * tf1;
        double d2 = P->vf[i] - P->v0[i] * e;
        double l1 = (a22 * d1 - a12 * d2) * inv * m2;
        double l2 = (a11 * d2 - a12 * d1) * inv * m2;
        double s = tf1 * l1 + e * l2;
        double r1 = -m2 * P->v0[i] * e - s * tf1;
        double r2 = m2 * alpha * P->v0[i] * e - s * e;
        double dl1 = (a22 * r1 - a12 * r2) * inv;
        double dl2 = (a11 * r2 - a12 * r1) * inv;
        h -= 0.5 * l2 * l2 / m2 + P->vf[i] * (l1 - alpha * l2);
        dh -= l2 * dl2 / m2 + P->vf[i] * (dl1 - alpha * dl2);
    }
    *h_out = h;
    *dh_out = dh;
}

/* _solve._quartic_bracketed */
static double quartic_bracketed(double a, double b, double d, double lo, double hi) {
    double t = hi;
    for (int it = 0; it < 100; it++) {
        double t2 = t * t;
        double f = (t2 - a) * t2 + b * t - d;
        if (f > 0.0) hi = t; else lo = t;
        double df = (4.0 * t2 - 2.0 * a) * t + b;
        double t_new = (df != 0.0) ? t - f / df : 0.5 * (lo + hi);
        if (!(lo < t_new && t_new < hi)) t_new = 0.5 * (lo + hi);
        if (fabs(t_new - t) <= 1e-10 * t_new || hi - lo <= 1e-12 * hi) return t_new;
        t = t_new;
    }
    return t;
}

/* _solve._quartic_minima: writes 1 or 2 seeds, returns their count. */
static int quartic_minima(double a, double b, double d, double seeds[2]) {
    double m1 = sqrt(a), m2 = pow(fabs(b), 1.0 / 3.0), m3 = sqrt(sqrt(d / 2.0));
    double mx = m1 > m2 ? m1 : m2;
    mx = mx > m3 ? mx : m3;
    double hi = 2.0 * mx + 1e-300;
    if (!(hi * hi < 1e150)) { /* as in _solve._quartic_minima */
        seeds[0] = isfinite(hi) ? hi : 1e75;
        return 1;
    }
    double r3 = quartic_bracketed(a, b, d, 0.0, hi);
    seeds[0] = r3;
    if (b <= 0.0 || a <= 0.0) return 1;
    double p = -0.5 * a, q = 0.25 * b;
    double disc = -(4.0 * p * p * p + 27.0 * q * q);
    if (disc <= 0.0) return 1;
    double r = 2.0 * sqrt(-p / 3.0);
    double arg = (3.0 * q / (2.0 * p)) * sqrt(-3.0 / p);
    if (arg > 1.0) arg = 1.0;
    if (arg < -1.0) arg = -1.0;
    double phi = acos(arg);
    double c[3];
    for (int k = 0; k < 3; k++) c[k] = r * cos(phi / 3.0 - 2.0 * M_PI * k / 3.0);
    /* sort ascending */
    for (int i = 0; i < 2; i++)
        for (int j = 0; j < 2 - i; j++)
            if (c[j] > c[j + 1]) { double tmp = c[j]; c[j] = c[j + 1]; c[j + 1] = tmp; }
    double t_max = c[1], t_min = c[2];
    if (t_max <= 0.0) return 1;
    double fmx = (t_max * t_max - a) * t_max * t_max + b * t_max - d;
    double fmn = (t_min * t_min - a) * t_min * t_min + b * t_min - d;
    if (fmx > 0.0 && fmn < 0.0) {
        seeds[0] = quartic_bracketed(a, b, d, 0.0, t_max);
        seeds[1] = r3;
        return 2;
    }
    return 1;
}

/* _solve._newton_root on h + c; returns NaN for "no root". */
static double newton_root(const Problem *P, double c, double guess, long *n) {
    double lo = NAN, hi = NAN, t = guess;
    for (int it = 0; it < 200; it++) {
        double h, dh;
        hamiltonian_dt(P, t, &h, &dh);
        (*n)++;
        h += c;
        if (h == 0.0) return t;
        if (h < 0.0) lo = isnan(lo) ? t : (lo > t ? lo : t);
        else hi = isnan(hi) ? t : (hi < t ? hi : t);
        int have = !isnan(lo) && !isnan(hi);
        if (have && hi - lo <= TF_RTOL * lo) return 0.5 * (lo + hi);
        double t_new = dh > 0.0 ? t - h / dh : NAN;
        if (have) {
            if (!(lo < t_new && t_new < hi)) t_new = sqrt(lo * hi);
        } else if (!(0.25 * t < t_new && t_new < 4.0 * t)) {
            t_new = h < 0.0 ? 2.0 * t : 0.5 * t;
            if (t_new > guess * MAX_STRETCH || t_new < guess / MAX_STRETCH) return NAN;
        }
        if (fabs(t_new - t) <= TF_RTOL * t) return t_new;
        t = t_new;
    }
    return NAN;
}

static int parse3(PyObject *o, double out[3]) {
    if (!PyTuple_CheckExact(o) || PyTuple_GET_SIZE(o) != 3) {
        PyErr_SetString(PyExc_TypeError, "expected a tuple of 3 floats");
        return -1;
    }
    for (int i = 0; i < 3; i++) {
        out[i] = PyFloat_AsDouble(PyTuple_GET_ITEM(o, i));
        if (out[i] == -1.0 && PyErr_Occurred()) return -1;
    }
    return 0;
}

static int parse_problem(PyObject *const *args, Problem *P) {
    if (parse3(args[0], P->p0) || parse3(args[1], P->v0) || parse3(args[2], P->pf) ||
        parse3(args[3], P->vf))
        return -1;
    P->m = PyFloat_AsDouble(args[4]);
    P->kd = PyFloat_AsDouble(args[5]);
    if (PyErr_Occurred()) return -1;
    return 0;
}

static PyObject *axes_tuple(const Problem *P, double tf) {
    double alpha, q, f1, l1[3], l2[3], ju, hu;
    axes(P, tf, &alpha, &q, &f1, l1, l2, &ju, &hu);
    return Py_BuildValue("ddd(ddd)(ddd)dd", alpha, q, f1, l1[0], l1[1], l1[2], l2[0], l2[1],
                         l2[2], ju, hu);
}

/* exact_axes(p0, v0, pf, vf, m, kd, tf) -> (alpha, q, f1q, lam1, lam2, j_u, h_u) */
static PyObject *py_exact_axes(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 7) {
        PyErr_SetString(PyExc_TypeError, "exact_axes takes 7 arguments");
        return NULL;
    }
    Problem P;
    if (parse_problem(args, &P)) return NULL;
    double tf = PyFloat_AsDouble(args[6]);
    if (PyErr_Occurred()) return NULL;
    return axes_tuple(&P, tf);
}

/* exact_fixed(p0, v0, pf, vf, m, kd, tf, g, time_weight) -> (alpha, q, f1q, lam1, lam2, j_u,
 * h_u, cost): exact_axes plus the total cost J = J_u - m g.(m dv + kd dp)
 * + (1/2 m^2 |g|^2 + C_I) tf, in the operation order of _solve._fast_exact. */
static PyObject *py_exact_fixed(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 9) {
        PyErr_SetString(PyExc_TypeError, "exact_fixed takes 9 arguments");
        return NULL;
    }
    Problem P;
    double g[3];
    if (parse_problem(args, &P) || parse3(args[7], g)) return NULL;
    double tf = PyFloat_AsDouble(args[6]), ci = PyFloat_AsDouble(args[8]);
    if (PyErr_Occurred()) return NULL;
    double alpha, q, f1, l1[3], l2[3], ju, hu;
    axes(&P, tf, &alpha, &q, &f1, l1, l2, &ju, &hu);
    double m = P.m, kd = P.kd;
    double bnd = g[0] * (m * (P.vf[0] - P.v0[0]) + kd * (P.pf[0] - P.p0[0])) +
                 g[1] * (m * (P.vf[1] - P.v0[1]) + kd * (P.pf[1] - P.p0[1])) +
                 g[2] * (m * (P.vf[2] - P.v0[2]) + kd * (P.pf[2] - P.p0[2]));
    double cost = ju - m * bnd + (0.5 * m * m * (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]) + ci) * tf;
    return Py_BuildValue("ddd(ddd)(ddd)ddd", alpha, q, f1, l1[0], l1[1], l1[2], l2[0], l2[1],
                         l2[2], ju, hu, cost);
}

/* exact_hamiltonian_dt(p0, v0, pf, vf, m, kd, tf) -> (h_u, dh_u/dtf) */
static PyObject *py_hamiltonian_dt(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 7) {
        PyErr_SetString(PyExc_TypeError, "exact_hamiltonian_dt takes 7 arguments");
        return NULL;
    }
    Problem P;
    if (parse_problem(args, &P)) return NULL;
    double tf = PyFloat_AsDouble(args[6]), h, dh;
    if (PyErr_Occurred()) return NULL;
    hamiltonian_dt(&P, tf, &h, &dh);
    return Py_BuildValue("dd", h, dh);
}

/* free_time(p0, v0, pf, vf, m, kd, c, qa, qb, qd) -> (tf or None, evaluations): seeds from
 * the drag-free quartic t^4 - qa t^2 + qb t - qd, Newton from each, cheapest root wins. */
static PyObject *py_free_time(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 10) {
        PyErr_SetString(PyExc_TypeError, "free_time takes 10 arguments");
        return NULL;
    }
    Problem P;
    if (parse_problem(args, &P)) return NULL;
    double c = PyFloat_AsDouble(args[6]), qa = PyFloat_AsDouble(args[7]);
    double qb = PyFloat_AsDouble(args[8]), qd = PyFloat_AsDouble(args[9]);
    if (PyErr_Occurred()) return NULL;
    double seeds[2], roots[2];
    int ns = quartic_minima(qa, qb, qd, seeds), nr = 0;
    long n = 0;
    for (int i = 0; i < ns; i++) {
        double tf = newton_root(&P, c, seeds[i], &n);
        if (!isnan(tf) && (nr == 0 || fabs(tf - roots[0]) > 1e-9 * tf)) roots[nr++] = tf;
    }
    if (nr == 0) return Py_BuildValue("Ol", Py_None, n);
    double best = roots[0];
    if (nr == 2) {
        double alpha, q, f1, l1[3], l2[3], ju0, ju1, hu;
        axes(&P, roots[0], &alpha, &q, &f1, l1, l2, &ju0, &hu);
        axes(&P, roots[1], &alpha, &q, &f1, l1, l2, &ju1, &hu);
        if (ju1 + c * roots[1] < ju0 + c * roots[0]) best = roots[1];
    }
    return Py_BuildValue("dl", best, n);
}

static PyMethodDef methods[] = {
    {"exact_axes", (PyCFunction)(void (*)(void))py_exact_axes, METH_FASTCALL,
     "(alpha, q, f1q, lam1, lam2, j_u, h_u) at duration tf"},
    {"exact_fixed", (PyCFunction)(void (*)(void))py_exact_fixed, METH_FASTCALL,
     "exact_axes plus the total cost at duration tf"},
    {"exact_hamiltonian_dt", (PyCFunction)(void (*)(void))py_hamiltonian_dt, METH_FASTCALL,
     "(H_u, dH_u/dtf) at duration tf"},
    {"free_time", (PyCFunction)(void (*)(void))py_free_time, METH_FASTCALL,
     "(tf or None, evaluations): the cheapest root of dJ/dtf = 0"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_ckernel", "C twin of mavtraj.solver._kernel", -1, methods,
    NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__ckernel(void) {
    init_series();
    return PyModule_Create(&module);
}
