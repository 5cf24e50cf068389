/* Segment checks against a 2.5-D column map (Amanatides & Woo traversal).
 *
 * segments_free / segments_reach / segments_blocked(lo, hi, shape, ground, origin, resolution, segments,
 *                                                  top=None) -> bytes
 *   lo, hi    : C-contiguous uint16 buffers of nx*ny columns, index ix*ny + iy: cell (ix, iy, iz) is
 *               blocked when lo <= iz <= hi (an empty column has lo = 65535 > hi) or iz < ground
 *   top       : None, or a uint16 buffer like lo: the column's ceiling, cells iz > top are blocked
 *               (terrain maps: the above-ground altitude limit). Each kernel is compiled twice,
 *               with and without the ceiling test, so flat maps run the same code as before.
 *   shape     : (nx, ny, nz)
 *   ground    : cells below this layer are blocked (the minimum-altitude rule)
 *   origin    : (x0, y0, z0), the corner of cell (0, 0, 0)
 *   segments  : C-contiguous float64 buffer of M*6 values (ax, ay, az, bx, by, bz)
 * Each returns M float64 values: free, 1 where every cell the segment passes through is free
 * and both ends lie inside the grid, else 0; reach, the fraction of the segment before its
 * first blocked cell; blocked, the metres of it in blocked cells or off the grid. Every point
 * of the segment lies in one of the visited (closed) cells, so a free answer holds for the
 * whole segment, not only its samples.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdint.h>
#include <unistd.h>

#define TIE_CELLS 1e-9 /* how close two boundary crossings count as one; see segment_free */

/* The tie tolerance in units of the segment's parameter t: TIE_CELLS cells along it. */
static double tie_of(const double *a, const double *b) {
    double len = sqrt((b[0] - a[0]) * (b[0] - a[0]) + (b[1] - a[1]) * (b[1] - a[1]) + (b[2] - a[2]) * (b[2] - a[2]));
    return TIE_CELLS / (len > 1.0 ? len : 1.0);
}

static int inside(double u, Py_ssize_t n) { return u >= 0.0 && u < (double)n; }

typedef struct {
    const uint16_t *lo, *hi, *top; /* top: NULL when there is no ceiling */
    Py_ssize_t nx, ny, nz, ground;
} Columns;

#define SPECIALISED static inline __attribute__((always_inline))

/* has_top is a literal at every call site (the kernels below are instantiated twice). */
SPECIALISED int blocked(const Columns *g, const Py_ssize_t *cell, const int has_top) {
    Py_ssize_t c = cell[0] * g->ny + cell[1], k = cell[2];
    return k < g->ground || (g->lo[c] <= k && k <= g->hi[c]) || (has_top && k > g->top[c]);
}

SPECIALISED int segment_free(const Columns *g, const double *a, const double *b, const int has_top) {
    Py_ssize_t nx = g->nx, ny = g->ny, nz = g->nz;
    if (!inside(a[0], nx) || !inside(a[1], ny) || !inside(a[2], nz) || !inside(b[0], nx) || !inside(b[1], ny) ||
        !inside(b[2], nz))
        return 0;
    Py_ssize_t n[3] = {nx, ny, nz};
    Py_ssize_t cell[3], last[3], step[3];
    double tmax[3], tdelta[3];
    Py_ssize_t budget = 3;
    const double tie = tie_of(a, b);
    for (int k = 0; k < 3; k++) {
        cell[k] = (Py_ssize_t)floor(a[k]);
        last[k] = (Py_ssize_t)floor(b[k]);
        double d = b[k] - a[k];
        if (d > 0) {
            step[k] = 1;
            tdelta[k] = 1.0 / d;
            tmax[k] = ((double)(cell[k] + 1) - a[k]) / d;
        } else if (d < 0) {
            step[k] = -1;
            tdelta[k] = -1.0 / d;
            tmax[k] = (a[k] - (double)cell[k]) / -d;
        } else {
            step[k] = 0;
            tdelta[k] = INFINITY;
            tmax[k] = INFINITY;
        }
        budget += last[k] > cell[k] ? last[k] - cell[k] : cell[k] - last[k];
    }
    for (;;) {
        if (blocked(g, cell, has_top)) return 0;
        if (cell[0] == last[0] && cell[1] == last[1] && cell[2] == last[2]) return 1;
        if (--budget < 0) break; /* rounding near a tie: finish by checking the end cell */
        double t = fmin(tmax[0], fmin(tmax[1], tmax[2]));
        if (t > 1.0) break;
        /* Axes that tie are crossed together: the segment passes through the shared edge or
         * corner, which lies in the closed boxes of the cells before and after it. A tie is
         * within TIE_CELLS (rounding of cell centres), so a side cell is clipped by at most
         * 1e-9 cells; the map is inflated by a micrometre more than asked to cover that. */
        for (int k = 0; k < 3; k++) {
            /* an axis at its last cell has no crossing left: a tie at t ~ 1 is rounding */
            if (tmax[k] - t > tie || cell[k] == last[k]) continue;
            cell[k] += step[k];
            if (cell[k] < 0 || cell[k] >= n[k]) return 0;
            tmax[k] += tdelta[k];
        }
    }
    return !blocked(g, last, has_top);
}

/* How far along a-b (a fraction of its length) one can go before entering a blocked cell or
 * leaving the grid: 1 when the whole segment is free, 0 when a itself is not. */
SPECIALISED double reach(const Columns *g, const double *a, const double *b, const int has_top) {
    Py_ssize_t n[3] = {g->nx, g->ny, g->nz};
    for (int k = 0; k < 3; k++)
        if (!inside(a[k], n[k])) return 0.0;
    const double tie = tie_of(a, b);
    Py_ssize_t cell[3], last[3], step[3];
    double tmax[3], tdelta[3];
    for (int k = 0; k < 3; k++) {
        double d = b[k] - a[k];
        cell[k] = (Py_ssize_t)floor(a[k]);
        last[k] = (Py_ssize_t)floor(b[k]);
        if (d > 0) {
            step[k] = 1, tdelta[k] = 1.0 / d, tmax[k] = ((double)(cell[k] + 1) - a[k]) / d;
        } else if (d < 0) {
            step[k] = -1, tdelta[k] = -1.0 / d, tmax[k] = (a[k] - (double)cell[k]) / -d;
        } else {
            step[k] = 0, tdelta[k] = INFINITY, tmax[k] = INFINITY;
        }
    }
    double t = 0.0;
    for (;;) {
        if (blocked(g, cell, has_top)) return t;
        double next = fmin(tmax[0], fmin(tmax[1], tmax[2]));
        if (next >= 1.0 || (cell[0] == last[0] && cell[1] == last[1] && cell[2] == last[2])) return 1.0;
        t = next;
        for (int k = 0; k < 3; k++) {
            if (tmax[k] - next > tie || cell[k] == last[k]) continue;
            cell[k] += step[k];
            if (cell[k] < 0 || cell[k] >= n[k]) return t;
            tmax[k] += tdelta[k];
        }
    }
}

/* Length (in cell units) of the part of segment a-b that lies in blocked cells or outside the
 * grid: a smooth measure of how badly a path collides, for optimisers such as PSO. */
SPECIALISED double blocked_length(const Columns *g, const double *a, const double *b, const int has_top) {
    Py_ssize_t n[3] = {g->nx, g->ny, g->nz};
    double d[3], length = 0.0;
    for (int k = 0; k < 3; k++) {
        d[k] = b[k] - a[k];
        length += d[k] * d[k];
    }
    length = sqrt(length);
    if (length == 0.0) return 0.0; /* a point has no length to block */
    /* clip to the grid box (slabs); what lies outside counts as blocked */
    double t0 = 0.0, t1 = 1.0;
    for (int k = 0; k < 3; k++) {
        if (d[k] == 0.0) {
            if (!inside(a[k], n[k])) return length;
            continue;
        }
        double ta = (0.0 - a[k]) / d[k], tb = ((double)n[k] - a[k]) / d[k];
        if (ta > tb) { double t = ta; ta = tb; tb = t; }
        if (ta > t0) t0 = ta;
        if (tb < t1) t1 = tb;
    }
    if (t0 >= t1) return length;
    double total = (t0 + (1.0 - t1)) * length;
    Py_ssize_t cell[3], step[3];
    double tmax[3], tdelta[3];
    for (int k = 0; k < 3; k++) {
        double p = a[k] + (t0 + 1e-12) * d[k];
        cell[k] = (Py_ssize_t)floor(p);
        if (cell[k] < 0) cell[k] = 0;
        if (cell[k] >= n[k]) cell[k] = n[k] - 1;
        if (d[k] > 0) {
            step[k] = 1, tdelta[k] = 1.0 / d[k], tmax[k] = ((double)(cell[k] + 1) - a[k]) / d[k];
        } else if (d[k] < 0) {
            step[k] = -1, tdelta[k] = -1.0 / d[k], tmax[k] = (a[k] - (double)cell[k]) / -d[k];
        } else {
            step[k] = 0, tdelta[k] = INFINITY, tmax[k] = INFINITY;
        }
    }
    double t = t0;
    for (;;) {
        double next = fmin(t1, fmin(tmax[0], fmin(tmax[1], tmax[2])));
        if (blocked(g, cell, has_top)) total += (next - t) * length;
        if (next >= t1) break;
        t = next;
        int k = tmax[0] <= tmax[1] ? (tmax[0] <= tmax[2] ? 0 : 2) : (tmax[1] <= tmax[2] ? 1 : 2);
        cell[k] += step[k];
        if (cell[k] < 0 || cell[k] >= n[k]) break;
        tmax[k] += tdelta[k];
    }
    return total;
}

/* Work is split over a few threads when there is enough of it (each segment's answer is
 * independent of the others, so the split changes no result). */
#define MAX_THREADS 4
#define PARALLEL_SEGMENTS 2048 /* segments_* calls with fewer run on the calling thread */
#define PARALLEL_POINTS 128    /* farthest_free calls with fewer candidates run on the calling thread */

static int thread_count(void) {
    static int count = 0;
    if (count == 0) {
        long n = sysconf(_SC_NPROCESSORS_ONLN);
        count = n < 1 ? 1 : (n > MAX_THREADS ? MAX_THREADS : (int)n);
    }
    return count;
}

/* Run work(job[t]) for t < n, job[0] on the calling thread; a thread that cannot be started runs
 * its part there too. */
static void run_parallel(void *(*work)(void *), void *jobs, size_t job_size, int n) {
    pthread_t threads[MAX_THREADS];
    int started[MAX_THREADS] = {0};
    for (int t = 1; t < n; t++) started[t] = pthread_create(&threads[t], NULL, work, (char *)jobs + t * job_size) == 0;
    work(jobs);
    for (int t = 1; t < n; t++) {
        if (started[t])
            pthread_join(threads[t], NULL);
        else
            work((char *)jobs + t * job_size);
    }
}

/* The three questions, each answered per segment as a double. */
typedef double (*Kernel)(const Columns *, const double *, const double *);

static double free_flat(const Columns *g, const double *a, const double *b) { return (double)segment_free(g, a, b, 0); }
static double free_top(const Columns *g, const double *a, const double *b) { return (double)segment_free(g, a, b, 1); }
static double reach_flat(const Columns *g, const double *a, const double *b) { return reach(g, a, b, 0); }
static double reach_top(const Columns *g, const double *a, const double *b) { return reach(g, a, b, 1); }
static double blocked_flat(const Columns *g, const double *a, const double *b) { return blocked_length(g, a, b, 0); }
static double blocked_top(const Columns *g, const double *a, const double *b) { return blocked_length(g, a, b, 1); }

/* Segments first, first + stride, ... of M, each answered into out. */
typedef struct {
    const Columns *g;
    Kernel kernel;
    const double *s;
    double *out;
    const double *origin;
    double res, scale;
    Py_ssize_t first, stride, m;
} SegmentJob;

static void *segment_work(void *arg) {
    const SegmentJob *job = arg;
    const double *s = job->s, *origin = job->origin;
    for (Py_ssize_t i = job->first; i < job->m; i += job->stride) {
        double a[3], b[3];
        for (int k = 0; k < 3; k++) {
            a[k] = (s[6 * i + k] - origin[k]) / job->res;
            b[k] = (s[6 * i + 3 + k] - origin[k]) / job->res;
        }
        job->out[i] = job->kernel(job->g, a, b) * job->scale;
    }
    return NULL;
}

/* The grid's columns from the parsed buffers (and the ceiling, when top_obj is not None), checked
 * against the shape; 0, or -1 with the exception set (the caller still releases every buffer). */
static int open_columns(Columns *g, const Py_buffer *lo, const Py_buffer *hi, Py_buffer *top, PyObject *top_obj,
                        double res) {
    Py_ssize_t columns = g->nx * g->ny * (Py_ssize_t)sizeof(uint16_t);
    g->top = NULL;
    if (top_obj != Py_None) {
        if (PyObject_GetBuffer(top_obj, top, PyBUF_C_CONTIGUOUS) < 0) return -1;
        g->top = (const uint16_t *)top->buf;
    }
    if (g->nx <= 0 || g->ny <= 0 || g->nz <= 0 || lo->len != columns || hi->len != columns ||
        (g->top && top->len != columns)) {
        PyErr_SetString(PyExc_ValueError, "column buffers do not match shape");
        return -1;
    }
    g->lo = (const uint16_t *)lo->buf, g->hi = (const uint16_t *)hi->buf;
    if (!(res > 0)) {
        PyErr_SetString(PyExc_ValueError, "resolution must be positive");
        return -1;
    }
    return 0;
}

/* Parse (lo, hi, shape, ground, origin, resolution, segments, top=None), run the kernel (the one
 * with the ceiling test when top is given) on every segment in cell coordinates, and return M
 * float64 values (times the resolution when they are lengths). */
static PyObject *run_kernel(PyObject *args, PyObject *kwargs, Kernel flat, Kernel with_top, int in_metres) {
    static char *keywords[] = {"lo", "hi", "shape", "ground", "origin", "resolution", "segments", "top", NULL};
    Py_buffer lo, hi, seg, top = {0};
    PyObject *top_obj = Py_None;
    Columns g;
    double ox, oy, oz, res;
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "y*y*(nnn)n(ddd)dy*|$O", keywords, &lo, &hi, &g.nx, &g.ny, &g.nz,
                                     &g.ground, &ox, &oy, &oz, &res, &seg, &top_obj))
        return NULL;
    PyObject *result = NULL;
    if (open_columns(&g, &lo, &hi, &top, top_obj, res) < 0) goto done;
    Kernel kernel = g.top ? with_top : flat;
    if (seg.len % (6 * (Py_ssize_t)sizeof(double)) != 0) {
        PyErr_SetString(PyExc_ValueError, "segments buffer must hold M*6 float64 values");
        goto done;
    }
    Py_ssize_t m = seg.len / (6 * (Py_ssize_t)sizeof(double));
    result = PyBytes_FromStringAndSize(NULL, m * (Py_ssize_t)sizeof(double));
    if (!result) goto done;
    double *out = (double *)PyBytes_AS_STRING(result);
    const double *s = (const double *)seg.buf;
    double origin[3] = {ox, oy, oz};
    double scale = in_metres ? res : 1.0;
    int n = m >= PARALLEL_SEGMENTS ? thread_count() : 1;
    SegmentJob jobs[MAX_THREADS];
    for (int t = 0; t < n; t++)
        jobs[t] = (SegmentJob){&g, kernel, s, out, origin, res, scale, t, n, m};
    Py_BEGIN_ALLOW_THREADS;
    run_parallel(segment_work, jobs, sizeof(SegmentJob), n);
    Py_END_ALLOW_THREADS;
done:
    PyBuffer_Release(&lo);
    PyBuffer_Release(&hi);
    PyBuffer_Release(&seg);
    if (top.obj) PyBuffer_Release(&top);
    return result;
}

typedef _Atomic Py_ssize_t atomic_ssize;

/* Candidates j = last, last - stride, ... > first, from the far end: the first free one is raised
 * into *best, and the scan stops there or once *best is beyond j (another thread found a farther
 * free one), so the largest free j over all threads is the answer of a single scan. */
typedef struct {
    const Columns *g;
    const double *s, *origin;
    double res;
    Py_ssize_t first, last, stride;
    atomic_ssize *best;
} FarJob;

static void *far_work(void *arg) {
    const FarJob *job = arg;
    const double *s = job->s, *origin = job->origin;
    double a[3];
    for (int k = 0; k < 3; k++) a[k] = (s[3 * job->first + k] - origin[k]) / job->res;
    for (Py_ssize_t j = job->last; j > job->first; j -= job->stride) {
        if (atomic_load_explicit(job->best, memory_order_relaxed) > j) break;
        double b[3];
        for (int k = 0; k < 3; k++) b[k] = (s[3 * j + k] - origin[k]) / job->res;
        if (job->g->top ? segment_free(job->g, a, b, 1) : segment_free(job->g, a, b, 0)) {
            Py_ssize_t seen = atomic_load(job->best);
            while (seen < j && !atomic_compare_exchange_weak(job->best, &seen, j)) {
            }
            break;
        }
    }
    return NULL;
}

/* farthest_free(lo, hi, shape, ground, origin, resolution, points, first, top=None) -> int
 *   points : C-contiguous float64 buffer of N*3 values (a path)
 * The largest j > first such that the segment points[first]-points[j] is free (as segments_free
 * answers it, bit for bit), else -1. Asked from the far end back, one segment at a time, so no
 * free sight line behind the answer is traversed (line-of-sight pruning of a raw grid path). */
static PyObject *py_farthest_free(PyObject *self, PyObject *args, PyObject *kwargs) {
    static char *keywords[] = {"lo", "hi", "shape", "ground", "origin", "resolution", "points", "first", "top", NULL};
    Py_buffer lo, hi, pts, top = {0};
    PyObject *top_obj = Py_None;
    Columns g;
    double ox, oy, oz, res;
    Py_ssize_t first;
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "y*y*(nnn)n(ddd)dy*n|$O", keywords, &lo, &hi, &g.nx, &g.ny, &g.nz,
                                     &g.ground, &ox, &oy, &oz, &res, &pts, &first, &top_obj))
        return NULL;
    PyObject *result = NULL;
    if (open_columns(&g, &lo, &hi, &top, top_obj, res) < 0) goto done;
    if (pts.len % (3 * (Py_ssize_t)sizeof(double)) != 0) {
        PyErr_SetString(PyExc_ValueError, "points buffer must hold N*3 float64 values");
        goto done;
    }
    Py_ssize_t m = pts.len / (3 * (Py_ssize_t)sizeof(double));
    if (first < 0 || first >= m) {
        PyErr_SetString(PyExc_IndexError, "first is not a point of the path");
        goto done;
    }
    const double *s = (const double *)pts.buf;
    double origin[3] = {ox, oy, oz};
    atomic_ssize best = -1;
    int n = m - 1 - first >= PARALLEL_POINTS ? thread_count() : 1;
    FarJob jobs[MAX_THREADS];
    for (int t = 0; t < n; t++) jobs[t] = (FarJob){&g, s, origin, res, first, m - 1 - t, n, &best};
    Py_BEGIN_ALLOW_THREADS;
    run_parallel(far_work, jobs, sizeof(FarJob), n);
    Py_END_ALLOW_THREADS;
    result = PyLong_FromSsize_t(atomic_load(&best));
done:
    PyBuffer_Release(&lo);
    PyBuffer_Release(&hi);
    PyBuffer_Release(&pts);
    if (top.obj) PyBuffer_Release(&top);
    return result;
}

static PyObject *py_segments_free(PyObject *self, PyObject *args, PyObject *kw) {
    return run_kernel(args, kw, free_flat, free_top, 0);
}
static PyObject *py_segments_reach(PyObject *self, PyObject *args, PyObject *kw) {
    return run_kernel(args, kw, reach_flat, reach_top, 0);
}
static PyObject *py_segments_blocked(PyObject *self, PyObject *args, PyObject *kw) {
    return run_kernel(args, kw, blocked_flat, blocked_top, 1);
}

#define KW (PyCFunction)(void (*)(void))
static PyMethodDef methods[] = {
    {"segments_free", KW py_segments_free, METH_VARARGS | METH_KEYWORDS, "Which segments pass only through free cells."},
    {"farthest_free", KW py_farthest_free, METH_VARARGS | METH_KEYWORDS,
     "The last point of a path that a given point of it sees, or -1."},
    {"segments_reach", KW py_segments_reach, METH_VARARGS | METH_KEYWORDS,
     "Fraction of each segment before its first blocked cell."},
    {"segments_blocked", KW py_segments_blocked, METH_VARARGS | METH_KEYWORDS,
     "Length of each segment in blocked cells or off the grid."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_raycast", "Voxel segment traversal.", -1, methods};

PyMODINIT_FUNC PyInit__raycast(void) { return PyModule_Create(&module); }
