/* The ground in the column map: each column's exact bilinear extremes, floor and ceiling.
 *
 * extremes(tmax, tmin, z, (mx, my), (x0, y0, step), (ox, oy, r), (nx, ny)) -> None
 *   tmax, tmin : writable float64 buffers of nx*ny columns, index i*ny + j: the highest and
 *                lowest bilinear ground over the closed square [ox + i r, ox + (i + 1) r] x
 *                [oy + j r, oy + (j + 1) r]
 *   z          : float64 posts, mx*my, post (a, b) at (x0 + a step, y0 + b step); clamped outside
 *
 * columns(below, top, z, (mx, my), (x0, y0, step), (ox, oy, oz, r), (nx, ny, nz), q, clearance,
 *         min_alt, max_alt) -> None
 *   below, top : writable uint16 buffers of nx*ny columns. With T_max / T_min the extremes above
 *                and G the highest T_max of the columns within q of (i, j) in both directions:
 *                below = clip(max(ceil((max(T_max + min_alt, G + clearance) - oz)/r - 1e-9),
 *                                 ceiling < 0 ? 1 : 0), 0, nz),
 *                top = clip(ceiling, 0, nz - 1), ceiling = floor((T_min + max_alt - oz)/r + 1e-9) - 1:
 *                geo/terrain/columns.py's rule, computed the same way to the last bit.
 *
 * The extremes: between consecutive lattice lines (cell edges and post lines) the surface is
 * bilinear in one post cell, so its extremes over a square are over the lattice points inside it.
 * The lattice is swept one x line at a time: the surface along the line at every y edge and y
 * post line (from the two post rows' profiles along y, each computed once), reduced to the cells
 * of the line, then folded into the running cell of x lines. Every lattice value is computed with
 * the same operations, in the same order, as the numpy code (so -ffp-contract=off); extremes are
 * order-free, so the results are bitwise the same.
 *
 * The grown maximum G is separable: a sliding maximum along y on each padded row of T_max (by
 * doubling windows, which vectorises), then a van Herk / Gil-Werman one along x streamed over
 * the rows (blocks of 2q + 1 rows: the
 * previous block's suffix maxima and the running prefix maximum of the current one); a row's
 * T_max + min_alt waits in a ring of q + 1 rows until its G is known, q rows later. floor and
 * ceil are done inline on values first clamped to whole-number bounds, which commutes with them.
 * Work is O(columns log q + posts), memory O(q * ny + posts).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define EPS_CELLS 1e-9 /* the rounding slack of terrain_map.py's cell counts */

static inline double dmin(double a, double b) { return a < b ? a : b; }
static inline double dmax(double a, double b) { return a > b ? a : b; }

typedef struct {
    const double *z;
    Py_ssize_t mx, my;
    double x0, y0, step;
    double ox, oy, r;
    Py_ssize_t ix0, jy0; /* index of the first column / row of the sweep (negative: padding) */
    Py_ssize_t nx, ny;   /* columns and rows swept */
} Sweep;

/* a row of T_max and T_min (ny values each) for swept column ip */
typedef void (*EmitFn)(void *ctx, Py_ssize_t ip, const double *tmax, const double *tmin);

/* post cell and weight of coordinate c along an axis of m posts, clamped as GroundGrid does */
static inline void post_cell(double c, double p0, double step, Py_ssize_t m, Py_ssize_t *a, double *w) {
    double f = (c - p0) / step;
    if (f < 0.0) f = 0.0;
    if (f > (double)(m - 1)) f = (double)(m - 1);
    Py_ssize_t k = (Py_ssize_t)floor(f);
    if (k > m - 2) k = m - 2;
    *a = k;
    *w = f - (double)k;
}

/* The posts strictly inside (e[0], e[n]), each with the cell c of the edges e[c] <= post <= e[c + 1]
 * (edges non-decreasing); returns how many. post[] is the post index. */
static Py_ssize_t inner_posts(const double *e, Py_ssize_t n, double p0, double step, Py_ssize_t m, Py_ssize_t *post,
                              Py_ssize_t *cell) {
    Py_ssize_t count = 0, c = 0;
    for (Py_ssize_t t = 0; t < m; t++) {
        double p = p0 + step * (double)t;
        if (!(p > e[0] && p < e[n])) continue;
        while (c + 1 < n && e[c + 1] <= p) c++;
        post[count] = t;
        cell[count] = c;
        count++;
    }
    return count;
}

typedef struct {
    /* y lattice: ny + 1 edges, then ni inner post lines; post row and weight of each */
    Py_ssize_t ly, ni;
    Py_ssize_t *jb, *icell;
    double *ty, *omt; /* weight and 1 - weight */
    /* the two post rows' profiles along the y lattice, and which post rows they hold */
    double *prof[2];
    Py_ssize_t key[2];
    double *line;                    /* the surface along one x line */
    double *rmax, *rmin;             /* the line reduced to the cells */
    double *amax, *amin;             /* the running cell */
    double *omax, *omin;             /* an emitted cell */
    double *ex;                      /* x edges */
    Py_ssize_t *xpost, *xcell, nxi;  /* inner x post lines */
    double *ey;                      /* y edges */
    Py_ssize_t *ypost;               /* scratch */
} Lattice;

static void lattice_free(Lattice *L) {
    free(L->jb), free(L->icell), free(L->ty), free(L->omt), free(L->prof[0]), free(L->prof[1]);
    free(L->line), free(L->rmax), free(L->rmin), free(L->amax), free(L->amin), free(L->omax), free(L->omin);
    free(L->ex), free(L->xpost), free(L->xcell), free(L->ey), free(L->ypost);
}

static int lattice_init(Lattice *L, const Sweep *s) {
    memset(L, 0, sizeof *L);
    Py_ssize_t ny = s->ny, nx = s->nx, cap = ny + 1 + s->my;
    L->jb = malloc(cap * sizeof(Py_ssize_t));
    L->icell = malloc((s->my + 1) * sizeof(Py_ssize_t));
    L->ypost = malloc((s->my + 1) * sizeof(Py_ssize_t));
    L->ty = malloc(cap * sizeof(double));
    L->omt = malloc(cap * sizeof(double));
    L->prof[0] = malloc(cap * sizeof(double));
    L->prof[1] = malloc(cap * sizeof(double));
    L->line = malloc(cap * sizeof(double));
    L->rmax = malloc(ny * sizeof(double)), L->rmin = malloc(ny * sizeof(double));
    L->amax = malloc(ny * sizeof(double)), L->amin = malloc(ny * sizeof(double));
    L->omax = malloc(ny * sizeof(double)), L->omin = malloc(ny * sizeof(double));
    L->ex = malloc((nx + 1) * sizeof(double));
    L->ey = malloc((ny + 1) * sizeof(double));
    L->xpost = malloc((s->mx + 1) * sizeof(Py_ssize_t));
    L->xcell = malloc((s->mx + 1) * sizeof(Py_ssize_t));
    if (!L->jb || !L->icell || !L->ypost || !L->ty || !L->omt || !L->prof[0] || !L->prof[1] || !L->line ||
        !L->rmax || !L->rmin || !L->amax || !L->amin || !L->omax || !L->omin || !L->ex || !L->ey || !L->xpost ||
        !L->xcell) {
        lattice_free(L);
        return -1;
    }
    for (Py_ssize_t k = 0; k <= nx; k++) L->ex[k] = s->ox + s->r * (double)(s->ix0 + k);
    for (Py_ssize_t k = 0; k <= ny; k++) L->ey[k] = s->oy + s->r * (double)(s->jy0 + k);
    L->nxi = inner_posts(L->ex, nx, s->x0, s->step, s->mx, L->xpost, L->xcell);
    L->ni = inner_posts(L->ey, ny, s->y0, s->step, s->my, L->ypost, L->icell);
    L->ly = ny + 1 + L->ni;
    for (Py_ssize_t k = 0; k < L->ly; k++) {
        double y = k <= ny ? L->ey[k] : s->y0 + s->step * (double)L->ypost[k - ny - 1];
        post_cell(y, s->y0, s->step, s->my, &L->jb[k], &L->ty[k]);
        L->omt[k] = 1.0 - L->ty[k];
    }
    L->key[0] = L->key[1] = -1;
    return 0;
}

/* the surface along post row a at every y lattice line (numpy's along_y[a]) */
static void profile(const Lattice *L, const Sweep *s, Py_ssize_t a, double *out) {
    const double *row = s->z + a * s->my;
    for (Py_ssize_t k = 0; k < L->ly; k++) {
        Py_ssize_t b = L->jb[k];
        out[k] = row[b] * L->omt[k] + row[b + 1] * L->ty[k];
    }
}

/* the profiles of post rows a and a + 1 in prof[0] and prof[1] */
static void profiles(Lattice *L, const Sweep *s, Py_ssize_t a) {
    if (L->key[0] == a && L->key[1] == a + 1) return;
    if (L->key[1] == a) {
        double *t = L->prof[0];
        L->prof[0] = L->prof[1], L->prof[1] = t;
        L->key[0] = a;
    } else if (L->key[0] != a) {
        profile(L, s, a, L->prof[0]);
        L->key[0] = a;
    }
    if (L->key[1] != a + 1) {
        profile(L, s, a + 1, L->prof[1]);
        L->key[1] = a + 1;
    }
}

/* the surface along x line x, reduced to each y cell's extremes in rmax / rmin */
static void sweep_line(Lattice *L, const Sweep *s, double x) {
    Py_ssize_t a, ny = s->ny;
    double w;
    post_cell(x, s->x0, s->step, s->mx, &a, &w);
    profiles(L, s, a);
    const double *p0 = L->prof[0], *p1 = L->prof[1];
    double omw = 1.0 - w, *v = L->line;
    for (Py_ssize_t k = 0; k < L->ly; k++) v[k] = p0[k] * omw + p1[k] * w;
    for (Py_ssize_t j = 0; j < ny; j++) {
        L->rmax[j] = dmax(v[j], v[j + 1]);
        L->rmin[j] = dmin(v[j], v[j + 1]);
    }
    for (Py_ssize_t t = 0; t < L->ni; t++) {
        Py_ssize_t j = L->icell[t];
        double u = v[ny + 1 + t];
        L->rmax[j] = dmax(L->rmax[j], u);
        L->rmin[j] = dmin(L->rmin[j], u);
    }
}

/* sweep every column of s in order, emitting its rows of T_max and T_min */
static int sweep(const Sweep *s, EmitFn emit, void *ctx) {
    Lattice L;
    if (lattice_init(&L, s) != 0) return -1;
    Py_ssize_t ny = s->ny, t = 0;
    sweep_line(&L, s, L.ex[0]);
    memcpy(L.amax, L.rmax, ny * sizeof(double));
    memcpy(L.amin, L.rmin, ny * sizeof(double));
    for (Py_ssize_t c = 0; c < s->nx; c++) {
        for (; t < L.nxi && L.xcell[t] == c; t++) {
            sweep_line(&L, s, s->x0 + s->step * (double)L.xpost[t]);
            for (Py_ssize_t j = 0; j < ny; j++) {
                L.amax[j] = dmax(L.amax[j], L.rmax[j]);
                L.amin[j] = dmin(L.amin[j], L.rmin[j]);
            }
        }
        sweep_line(&L, s, L.ex[c + 1]);
        for (Py_ssize_t j = 0; j < ny; j++) {
            L.omax[j] = dmax(L.amax[j], L.rmax[j]);
            L.omin[j] = dmin(L.amin[j], L.rmin[j]);
        }
        emit(ctx, c, L.omax, L.omin);
        double *u = L.amax;  /* the closing edge opens the next cell */
        L.amax = L.rmax, L.rmax = u;
        u = L.amin;
        L.amin = L.rmin, L.rmin = u;
    }
    lattice_free(&L);
    return 0;
}

/* ---------------------------------------------------------------- extremes */

typedef struct {
    double *tmax, *tmin;
    Py_ssize_t ny;
} ExtremesOut;

static void emit_extremes(void *ctx, Py_ssize_t ip, const double *tmax, const double *tmin) {
    ExtremesOut *o = ctx;
    memcpy(o->tmax + ip * o->ny, tmax, o->ny * sizeof(double));
    memcpy(o->tmin + ip * o->ny, tmin, o->ny * sizeof(double));
}

/* ---------------------------------------------------------------- floors and ceilings */

typedef struct {
    uint16_t *below, *top;
    Py_ssize_t nx, ny, nz, q, w;
    double oz, r, clearance, min_alt, max_alt;
    double *raw;          /* q + 1 rows of T_max + min_alt, until their grown maximum is known */
    double *g, *h;        /* scratch of ny + 2q values */
    double *rows, *prev;  /* w rows each: the current block's rows, the previous block's suffix maxima */
    double *prefix;       /* the running maximum of the current block */
} ColumnsOut;

/* floor and ceil of x first clamped to [-1, hi], hi whole: the same as clamping floor(x) or ceil(x)
 * since the bounds are whole. Adding and taking away 1.5 * 2^52 rounds to a whole number (the
 * values are far below 2^51), which is then corrected by one: plain double arithmetic, so the
 * loops vectorise (SSE2 has no floor instruction, and libm's is a call). */
#define ROUNDER 6755399441055744.0
static inline double clamp(double x, double hi) { return dmin(dmax(x, -1.0), hi); }
/* the corrections as selects of constants: nothing computed conditionally, so no control flow */
static inline double floor_clamped(double x, double hi) {
    x = clamp(x, hi);
    double t = (x + ROUNDER) - ROUNDER;
    return t - (t > x ? 1.0 : 0.0);
}
static inline double ceil_clamped(double x, double hi) {
    x = clamp(x, hi);
    double t = (x + ROUNDER) - ROUNDER;
    return t + (t < x ? 1.0 : 0.0);
}

/* column row i's floors: the higher of T_max + min_alt (in raw) and g (its grown maximum) plus
 * the clearance, as blocked cells: ceil((bound - oz)/r - 1e-9) clipped to [0, nz], and at least
 * the 0 or 1 already there */
static void finish_floors(ColumnsOut *o, Py_ssize_t i, const double *g) {
    uint16_t *restrict below = o->below + i * o->ny;
    const double *restrict raw = o->raw + (i % (o->q + 1)) * o->ny;
    double nz = (double)o->nz, oz = o->oz, r = o->r, clearance = o->clearance;
    for (Py_ssize_t j = 0; j < o->ny; j++) {
        double bound = dmax(raw[j], g[j] + clearance);
        double k = dmax(ceil_clamped((bound - oz) / r - EPS_CELLS, nz), (double)below[j]);
        below[j] = (uint16_t)(int32_t)k;
    }
}

/* out[j] = max(a[j .. j + w - 1]) for j < n - w + 1, by doubling windows: O(n log w), vectorised;
 * s and t are scratch of n values */
static void window_max(const double *a, Py_ssize_t n, Py_ssize_t w, double *out, double *s, double *t) {
    const double *src = a;
    Py_ssize_t span = 1;
    for (; 2 * span <= w; span *= 2) { /* t[j] = max(a[j .. j + 2 span - 1]) */
        for (Py_ssize_t j = 0; j + 2 * span <= n; j++) t[j] = dmax(src[j], src[j + span]);
        src = t, t = s, s = (double *)src;
    }
    for (Py_ssize_t j = 0; j + w <= n; j++) out[j] = dmax(src[j], src[j + w - span]);
}

static void emit_columns(void *ctx, Py_ssize_t ip, const double *tmax, const double *tmin) {
    ColumnsOut *o = ctx;
    Py_ssize_t q = o->q, w = o->w, ny = o->ny, n = ny + 2 * q, i = ip - q;
    if (i >= 0 && i < o->nx) { /* the ceiling, and the floor's first part */
        uint16_t *restrict below = o->below + i * ny, *restrict top = o->top + i * ny;
        double *restrict raw = o->raw + (i % (q + 1)) * ny;
        const double *restrict low = tmin + q, *restrict high = tmax + q;
        double nz = (double)o->nz, oz = o->oz, r = o->r, max_alt = o->max_alt, min_alt = o->min_alt;
        double *restrict ceiling = o->h; /* floor(...) - 1, in [-2, nz - 1] */
        for (Py_ssize_t j = 0; j < ny; j++)
            ceiling[j] = floor_clamped((low[j] + max_alt - oz) / r + EPS_CELLS, nz) - 1.0;
        for (Py_ssize_t j = 0; j < ny; j++) top[j] = (uint16_t)(int32_t)dmax(ceiling[j], 0.0);
        for (Py_ssize_t j = 0; j < ny; j++) below[j] = (uint16_t)(int32_t)(ceiling[j] < 0.0 ? 1.0 : 0.0);
        for (Py_ssize_t j = 0; j < ny; j++) raw[j] = high[j] + min_alt;
    }
    if (q == 0) {
        finish_floors(o, ip, tmax);
        return;
    }
    double *row = o->rows + (ip % w) * ny, *prefix = o->prefix;
    window_max(tmax, n, w, row, o->g, o->h); /* along y */
    Py_ssize_t t = ip % w; /* along x: this row's place in its block of w rows */
    if (t == 0)
        memcpy(prefix, row, ny * sizeof(double));
    else
        for (Py_ssize_t j = 0; j < ny; j++) prefix[j] = dmax(prefix[j], row[j]);
    Py_ssize_t out = ip - (w - 1); /* the window [out, ip] is complete */
    if (t == w - 1) {              /* the window is this block: then keep its suffix maxima */
        finish_floors(o, out, prefix);
        for (Py_ssize_t u = w - 2; u >= 0; u--) {
            double *a = o->rows + u * ny, *b = a + ny;
            for (Py_ssize_t j = 0; j < ny; j++) a[j] = dmax(a[j], b[j]);
        }
        double *swap = o->prev;
        o->prev = o->rows, o->rows = swap;
    } else if (out >= 0) { /* the previous block from row out, then this one up to ip */
        const double *suffix = o->prev + (t + 1) * ny;
        double *m = o->g; /* free again: reuse as scratch */
        for (Py_ssize_t j = 0; j < ny; j++) m[j] = dmax(suffix[j], prefix[j]);
        finish_floors(o, out, m);
    }
}

/* ---------------------------------------------------------------- Python */

static int check_posts(const Py_buffer *z, Py_ssize_t mx, Py_ssize_t my, double step) {
    if (mx < 2 || my < 2 || mx > PY_SSIZE_T_MAX / 8 / my || z->len != mx * my * (Py_ssize_t)sizeof(double) ||
        !(step > 0.0) || !isfinite(step)) {
        PyErr_SetString(PyExc_ValueError, "bad ground posts");
        return -1;
    }
    return 0;
}

static int check_cells(Py_ssize_t nx, Py_ssize_t ny, double r) {
    if (nx < 1 || ny < 1 || nx > (PY_SSIZE_T_MAX / 16) / ny || !(r > 0.0) || !isfinite(r)) {
        PyErr_SetString(PyExc_ValueError, "bad column grid");
        return -1;
    }
    return 0;
}

static PyObject *py_extremes(PyObject *self, PyObject *args) {
    Py_buffer tmax, tmin, z;
    Sweep s = {0};
    if (!PyArg_ParseTuple(args, "w*w*y*(nn)(ddd)(ddd)(nn)", &tmax, &tmin, &z, &s.mx, &s.my, &s.x0, &s.y0, &s.step,
                          &s.ox, &s.oy, &s.r, &s.nx, &s.ny))
        return NULL;
    PyObject *result = NULL;
    if (check_posts(&z, s.mx, s.my, s.step) || check_cells(s.nx, s.ny, s.r)) goto done;
    if (tmax.len != s.nx * s.ny * (Py_ssize_t)sizeof(double) || tmin.len != tmax.len) {
        PyErr_SetString(PyExc_ValueError, "the outputs must hold nx * ny float64");
        goto done;
    }
    s.z = z.buf;
    ExtremesOut o = {tmax.buf, tmin.buf, s.ny};
    int status;
    Py_BEGIN_ALLOW_THREADS;
    status = sweep(&s, emit_extremes, &o);
    Py_END_ALLOW_THREADS;
    if (status != 0) {
        PyErr_NoMemory();
        goto done;
    }
    result = Py_None;
    Py_INCREF(result);
done:
    PyBuffer_Release(&tmax), PyBuffer_Release(&tmin), PyBuffer_Release(&z);
    return result;
}

static PyObject *py_columns(PyObject *self, PyObject *args) {
    Py_buffer below, top, z;
    Sweep s = {0};
    ColumnsOut o = {0};
    if (!PyArg_ParseTuple(args, "w*w*y*(nn)(ddd)(dddd)(nnn)nddd", &below, &top, &z, &s.mx, &s.my, &s.x0, &s.y0,
                          &s.step, &s.ox, &s.oy, &o.oz, &o.r, &o.nx, &o.ny, &o.nz, &o.q, &o.clearance, &o.min_alt,
                          &o.max_alt))
        return NULL;
    PyObject *result = NULL;
    int status = -1;
    if (check_posts(&z, s.mx, s.my, s.step) || check_cells(o.nx, o.ny, o.r)) goto done;
    if (o.nz < 1 || o.nz > 65535 || o.q < 0 || o.q > (1 << 20) ||
        below.len != o.nx * o.ny * (Py_ssize_t)sizeof(uint16_t) || top.len != below.len ||
        !isfinite(o.oz) || isnan(o.clearance) || isnan(o.min_alt) || isnan(o.max_alt)) {
        PyErr_SetString(PyExc_ValueError, "bad layers, window, limits or outputs");
        goto done;
    }
    s.z = z.buf, s.r = o.r;
    s.ix0 = -o.q, s.jy0 = -o.q, s.nx = o.nx + 2 * o.q, s.ny = o.ny + 2 * o.q;
    o.below = below.buf, o.top = top.buf, o.w = 2 * o.q + 1;
    o.raw = malloc((size_t)(o.q + 1) * o.ny * sizeof(double));
    o.g = malloc(s.ny * sizeof(double)), o.h = malloc(s.ny * sizeof(double));
    if (!o.raw || !o.g || !o.h) goto nomem;
    if (o.q > 0) {
        o.rows = malloc((size_t)o.w * o.ny * sizeof(double)), o.prev = malloc((size_t)o.w * o.ny * sizeof(double));
        o.prefix = malloc(o.ny * sizeof(double));
        if (!o.rows || !o.prev || !o.prefix) goto nomem;
    }
    Py_BEGIN_ALLOW_THREADS;
    status = sweep(&s, emit_columns, &o);
    Py_END_ALLOW_THREADS;
nomem:
    if (status != 0) {
        PyErr_NoMemory();
        goto done;
    }
    result = Py_None;
    Py_INCREF(result);
done:
    free(o.raw), free(o.g), free(o.h), free(o.rows), free(o.prev), free(o.prefix);
    PyBuffer_Release(&below), PyBuffer_Release(&top), PyBuffer_Release(&z);
    return result;
}

static PyMethodDef methods[] = {
    {"extremes", py_extremes, METH_VARARGS, "Exact highest and lowest bilinear ground over each column square."},
    {"columns", py_columns, METH_VARARGS, "Each column's floor and ceiling cells from the bilinear ground."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_terrain", "Terrain floors and ceilings.", -1, methods};

PyMODINIT_FUNC PyInit__terrain(void) { return PyModule_Create(&module); }
