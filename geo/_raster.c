/* Rasterise building prisms into a 2.5-D column map (one blocked interval per column).
 *
 * rasterise(lo, hi, (nx, ny, nz), (ox, oy), r, d, coords, ring_start, part_ring, bottoms, tops) -> None
 *   lo, hi     : writable C-contiguous uint16 buffers of nx*ny columns, index ix*ny + iy; each
 *                part's interval is hull-merged in (lo = min, hi = max; an empty column has
 *                lo = 65535, hi = 0, which merges correctly as it is)
 *   (ox, oy)   : the corner of column (0, 0); r: cell size; d: inflation distance
 *   coords     : float64 (x, y) pairs of every ring vertex, rings closed (first = last)
 *   ring_start : int64, nrings + 1 offsets into coords (in vertices)
 *   part_ring  : int64, nparts + 1 offsets into the rings; a part is one polygon (exterior and
 *                holes), filled by the even-odd rule over its rings
 *   bottoms, tops : float64 per part
 * For each column whose closed square lies within d of a part, with dxy the exact 2D distance
 * from the square to the polygon: reach = sqrt(d^2 - dxy^2), and cells k_lo..k_hi with
 * k_lo = ceil((bottom - reach)/r - 1 - 1e-9), k_hi = floor((top + reach)/r + 1e-9), clipped to
 * [0, nz - 1], are blocked.
 *
 * column_distances((nx, ny), (ox, oy), r, limit, coords, ring_start) -> bytes
 *   nx*ny float64 distances from each column's square to the one polygon made of all the given
 *   rings, +inf where the distance exceeds limit: the rasteriser's own distance code, for tests.
 *
 * The distance of a square to a polygon is 0 when they meet (the square's centre is inside by
 * even-odd, or an edge meets the square), else the minimum over the edges of the
 * segment-to-square distance. Inside fills one scanline per row of centres; edges visit only
 * the columns within d of them, so the work follows the perimeter, not the bounding box.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>

#define BAND_CELLS (1 << 20) /* scratch per band of rows: a huge polygon is done a band at a time */
#define SLACK 1e-9           /* cells: a square exactly at the distance, or rounded past it, is still visited */

typedef struct {
    double ox, oy, r;
    Py_ssize_t nx, ny;
} Grid;

typedef struct {
    const double *xy;       /* vertices */
    const int64_t *ring;    /* ring offsets into xy */
    int64_t r0, r1;         /* this polygon's rings: ring[r0] .. ring[r1] */
} Polygon;

/* plain comparisons: the coordinates are finite, and fmin/fmax would be library calls here */
static inline double dmin(double a, double b) { return a < b ? a : b; }
static inline double dmax(double a, double b) { return a > b ? a : b; }

typedef struct {
    double ax, ay, bx, by, ex, ey, inv_len2; /* ends, direction, 1/|e|^2 (0 for a point) */
} Edge;

static Edge edge_of(const double *v) {
    Edge e = {v[0], v[1], v[2], v[3], v[2] - v[0], v[3] - v[1], 0.0};
    double len2 = e.ex * e.ex + e.ey * e.ey;
    e.inv_len2 = len2 > 0.0 ? 1.0 / len2 : 0.0;
    return e;
}

static inline double point_segment2(double px, double py, const Edge *e) {
    double t = ((px - e->ax) * e->ex + (py - e->ay) * e->ey) * e->inv_len2;
    t = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
    double dx = px - (e->ax + t * e->ex), dy = py - (e->ay + t * e->ey);
    return dx * dx + dy * dy;
}

static inline double point_box2(double px, double py, double x0, double y0, double x1, double y1) {
    double dx = px < x0 ? x0 - px : (px > x1 ? px - x1 : 0.0);
    double dy = py < y0 ? y0 - py : (py > y1 ? py - y1 : 0.0);
    return dx * dx + dy * dy;
}

/* Squared distance between an edge and the closed box [x0, x1] x [y0, y1]. Separating axes
 * decide whether they meet; if not, the closest pair has a vertex of one of them (both convex). */
static double segment_box2(const Edge *e, double x0, double y0, double x1, double y1) {
    int apart = dmax(e->ax, e->bx) < x0 || dmin(e->ax, e->bx) > x1 || dmax(e->ay, e->by) < y0 ||
                dmin(e->ay, e->by) > y1;
    if (!apart) {
        double c0 = e->ex * (y0 - e->ay) - e->ey * (x0 - e->ax), c1 = c0 - e->ey * (x1 - x0);
        double c2 = c0 + e->ex * (y1 - y0), c3 = c2 - e->ey * (x1 - x0);
        apart = (c0 > 0 && c1 > 0 && c2 > 0 && c3 > 0) || (c0 < 0 && c1 < 0 && c2 < 0 && c3 < 0);
        if (!apart) return 0.0;
    }
    double best = dmin(point_box2(e->ax, e->ay, x0, y0, x1, y1), point_box2(e->bx, e->by, x0, y0, x1, y1));
    best = dmin(best, point_segment2(x0, y0, e));
    best = dmin(best, point_segment2(x1, y0, e));
    best = dmin(best, point_segment2(x0, y1, e));
    return dmin(best, point_segment2(x1, y1, e));
}

/* floor(v) clamped to [lo, hi], clamped before the cast so that far-off vertices cannot overflow it */
static Py_ssize_t cell_at(double v, Py_ssize_t lo, Py_ssize_t hi) {
    v = floor(v);
    return v < (double)lo ? lo : (v > (double)hi ? hi : (Py_ssize_t)v);
}

static Py_ssize_t cell_ceil(double v, Py_ssize_t lo, Py_ssize_t hi) { return -cell_at(-v, -hi, -lo); }

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Squared distances of the columns i0..i1 x j0..j1 (inclusive) to the polygon, row-major in j,
 * into win; +inf stays where a column is farther than pad from every edge and outside.
 * xs is scratch for one scanline's crossings (as many as the polygon has edges). */
static void distances(const Polygon *p, const Grid *g, Py_ssize_t i0, Py_ssize_t i1, Py_ssize_t j0, Py_ssize_t j1,
                      double pad, double *win, double *xs) {
    Py_ssize_t wi = i1 - i0 + 1;
    for (Py_ssize_t c = 0; c < wi * (j1 - j0 + 1); c++) win[c] = INFINITY;
    const double near = pad + SLACK * g->r; /* visit a little more: the exact distance decides */
    const double *xy = p->xy;
    /* inside: the scanline through each row's centres, crossings by the half-open rule */
    for (Py_ssize_t j = j0; j <= j1; j++) {
        double y = g->oy + ((double)j + 0.5) * g->r;
        Py_ssize_t n = 0;
        for (int64_t q = p->r0; q < p->r1; q++)
            for (int64_t v = p->ring[q]; v + 1 < p->ring[q + 1]; v++) {
                double ay = xy[2 * v + 1], by = xy[2 * v + 3];
                if ((ay <= y) == (by <= y)) continue;
                double ax = xy[2 * v], bx = xy[2 * v + 2];
                xs[n++] = ax + (y - ay) / (by - ay) * (bx - ax);
            }
        if (n < 2) continue;
        qsort(xs, (size_t)n, sizeof(double), cmp_double);
        double *row = win + (j - j0) * wi;
        for (Py_ssize_t m = 0; m + 1 < n; m += 2) {
            /* centres x with xs[m] <= x < xs[m+1]: i + 0.5 >= (xs - ox)/r */
            Py_ssize_t a = cell_ceil((xs[m] - g->ox) / g->r - 0.5, i0, i1 + 1);
            Py_ssize_t b = cell_ceil((xs[m + 1] - g->ox) / g->r - 0.5, i0, i1 + 1) - 1;
            for (Py_ssize_t i = a; i <= b; i++) row[i - i0] = 0.0;
        }
    }
    /* edges: in each row, only the columns whose x is within pad of the edge's part in the
     * row's strip widened by pad can be within pad of it */
    for (int64_t q = p->r0; q < p->r1; q++)
        for (int64_t v = p->ring[q]; v + 1 < p->ring[q + 1]; v++) {
            const Edge e = edge_of(xy + 2 * v);
            double ax = e.ax, ay = e.ay, bx = e.bx, by = e.by, dy = e.ey;
            Py_ssize_t ja = cell_at((dmin(ay, by) - near - g->oy) / g->r, j0, j1 + 1);
            Py_ssize_t jb = cell_at((dmax(ay, by) + near - g->oy) / g->r, j0 - 1, j1);
            for (Py_ssize_t j = ja; j <= jb; j++) {
                double y0 = g->oy + (double)j * g->r, y1 = y0 + g->r;
                double t0 = 0.0, t1 = 1.0;
                if (dy != 0.0) {
                    double ta = (y0 - near - ay) / dy, tb = (y1 + near - ay) / dy;
                    if (ta > tb) { double t = ta; ta = tb; tb = t; }
                    t0 = dmax(t0, ta), t1 = dmin(t1, tb);
                    if (t0 > t1) continue;
                }
                double xa = ax + t0 * (bx - ax), xb = ax + t1 * (bx - ax);
                Py_ssize_t ia = cell_at((dmin(xa, xb) - near - g->ox) / g->r, i0, i1 + 1);
                Py_ssize_t ib = cell_at((dmax(xa, xb) + near - g->ox) / g->r, i0 - 1, i1);
                double *row = win + (j - j0) * wi;
                for (Py_ssize_t i = ia; i <= ib; i++) {
                    if (row[i - i0] == 0.0) continue;
                    double x0 = g->ox + (double)i * g->r;
                    double d2 = segment_box2(&e, x0, y0, x0 + g->r, y1);
                    if (d2 < row[i - i0]) row[i - i0] = d2;
                }
            }
        }
}

/* The columns a polygon's vertices span, widened by pad and clipped to the grid; 0 if none. */
static int window(const Polygon *p, const Grid *g, double pad, Py_ssize_t *w) {
    double xmin = INFINITY, ymin = INFINITY, xmax = -INFINITY, ymax = -INFINITY;
    for (int64_t v = p->ring[p->r0]; v < p->ring[p->r1]; v++) {
        xmin = dmin(xmin, p->xy[2 * v]), xmax = dmax(xmax, p->xy[2 * v]);
        ymin = dmin(ymin, p->xy[2 * v + 1]), ymax = dmax(ymax, p->xy[2 * v + 1]);
    }
    if (!(xmin <= xmax && ymin <= ymax)) return 0;
    pad += SLACK * g->r;
    double fi0 = floor((xmin - pad - g->ox) / g->r), fi1 = floor((xmax + pad - g->ox) / g->r);
    double fj0 = floor((ymin - pad - g->oy) / g->r), fj1 = floor((ymax + pad - g->oy) / g->r);
    if (fi1 < 0 || fj1 < 0 || fi0 >= (double)g->nx || fj0 >= (double)g->ny) return 0;
    w[0] = fi0 < 0 ? 0 : (Py_ssize_t)fi0;
    w[1] = fi1 >= (double)g->nx ? g->nx - 1 : (Py_ssize_t)fi1;
    w[2] = fj0 < 0 ? 0 : (Py_ssize_t)fj0;
    w[3] = fj1 >= (double)g->ny ? g->ny - 1 : (Py_ssize_t)fj1;
    return 1;
}

static int64_t edges_of(const Polygon *p) { return p->ring[p->r1] - p->ring[p->r0]; }

/* Grow a scratch buffer to n doubles; 0 when out of memory. */
static int reserve(double **buf, size_t *cap, size_t n) {
    if (n <= *cap) return 1;
    double *grown = realloc(*buf, n * sizeof(double));
    if (!grown) return 0;
    *buf = grown, *cap = n;
    return 1;
}

static void stamp_column(uint16_t *lo, uint16_t *hi, Py_ssize_t c, double kl, double kh, Py_ssize_t nz) {
    if (kl < 0) kl = 0;
    if (kh > (double)(nz - 1)) kh = (double)(nz - 1);
    if (kl > kh) return;
    if ((uint16_t)kl < lo[c]) lo[c] = (uint16_t)kl;
    if ((uint16_t)kh > hi[c]) hi[c] = (uint16_t)kh;
}

/* 0 on success, -1 when out of memory. */
static int rasterise_parts(uint16_t *lo, uint16_t *hi, const Grid *g, Py_ssize_t nz, double d, const double *xy,
                           const int64_t *ring, const int64_t *part, Py_ssize_t nparts, const double *bottoms,
                           const double *tops) {
    double *win = NULL, *xs = NULL;
    size_t win_cap = 0, xs_cap = 0;
    const double r = g->r, d2 = d * d;
    int status = 0;
    for (Py_ssize_t p = 0; p < nparts && status == 0; p++) {
        Polygon poly = {xy, ring, part[p], part[p + 1]};
        Py_ssize_t w[4];
        if (poly.r0 >= poly.r1 || !window(&poly, g, d, w)) continue;
        Py_ssize_t wi = w[1] - w[0] + 1, band = BAND_CELLS / wi > 0 ? BAND_CELLS / wi : 1;
        if (!reserve(&xs, &xs_cap, (size_t)edges_of(&poly) + 1) ||
            !reserve(&win, &win_cap, (size_t)(wi * (band < w[3] - w[2] + 1 ? band : w[3] - w[2] + 1)))) {
            status = -1;
            break;
        }
        for (Py_ssize_t j0 = w[2]; j0 <= w[3]; j0 += band) {
            Py_ssize_t j1 = j0 + band - 1 < w[3] ? j0 + band - 1 : w[3];
            distances(&poly, g, w[0], w[1], j0, j1, d, win, xs);
            /* the columns the polygon meets have the full reach d */
            double kl0 = ceil((bottoms[p] - d) / r - 1.0 - 1e-9), kh0 = floor((tops[p] + d) / r + 1e-9);
            for (Py_ssize_t i = w[0]; i <= w[1]; i++)
                for (Py_ssize_t j = j0; j <= j1; j++) {
                    double e2 = win[(j - j0) * wi + (i - w[0])];
                    if (e2 == 0.0) {
                        stamp_column(lo, hi, i * g->ny + j, kl0, kh0, nz);
                    } else if (e2 <= d2) {
                        double reach = sqrt(dmax(d2 - e2, 0.0));
                        double kl = ceil((bottoms[p] - reach) / r - 1.0 - 1e-9);
                        double kh = floor((tops[p] + reach) / r + 1e-9);
                        stamp_column(lo, hi, i * g->ny + j, kl, kh, nz);
                    }
                }
        }
    }
    free(win);
    free(xs);
    return status;
}

static int check_len(Py_buffer *b, Py_ssize_t n, const char *what) {
    if (b->len == n) return 1;
    PyErr_Format(PyExc_ValueError, "%s buffer has %zd bytes, expected %zd", what, b->len, n);
    return 0;
}

static PyObject *py_rasterise(PyObject *self, PyObject *args) {
    Py_buffer lo, hi, xy, ring, part, bot, top;
    Grid g;
    Py_ssize_t nz;
    double d;
    if (!PyArg_ParseTuple(args, "w*w*(nnn)(dd)ddy*y*y*y*y*", &lo, &hi, &g.nx, &g.ny, &nz, &g.ox, &g.oy, &g.r, &d, &xy,
                          &ring, &part, &bot, &top))
        return NULL;
    PyObject *result = NULL;
    Py_ssize_t nrings = ring.len / 8 - 1, nparts = part.len / 8 - 1;
    if (g.nx <= 0 || g.ny <= 0 || nz <= 0 || nz >= 65535 || !(g.r > 0) || !(d >= 0)) {
        PyErr_SetString(PyExc_ValueError, "bad grid: need nx, ny > 0, 0 < nz < 65535, r > 0, d >= 0");
        goto done;
    }
    if (!check_len(&lo, g.nx * g.ny * 2, "lo") || !check_len(&hi, g.nx * g.ny * 2, "hi") || nrings < 0 ||
        nparts < 0 || !check_len(&bot, nparts * 8, "bottoms") || !check_len(&top, nparts * 8, "tops"))
        goto done;
    const int64_t *rs = ring.buf, *ps = part.buf;
    /* the offsets must index inside their arrays, or the loops would read out of bounds */
    for (Py_ssize_t q = 0; q < nrings; q++)
        if (rs[q] < 0 || rs[q] > rs[q + 1] || rs[q + 1] * 16 > xy.len) {
            PyErr_SetString(PyExc_ValueError, "ring offsets do not fit the coordinates");
            goto done;
        }
    for (Py_ssize_t p = 0; p < nparts; p++)
        if (ps[p] < 0 || ps[p] > ps[p + 1] || ps[p + 1] > nrings) {
            PyErr_SetString(PyExc_ValueError, "part offsets do not fit the rings");
            goto done;
        }
    int status;
    Py_BEGIN_ALLOW_THREADS;
    status = rasterise_parts(lo.buf, hi.buf, &g, nz, d, xy.buf, rs, ps, nparts, bot.buf, top.buf);
    Py_END_ALLOW_THREADS;
    if (status != 0) {
        PyErr_NoMemory();
        goto done;
    }
    result = Py_None;
    Py_INCREF(result);
done:
    PyBuffer_Release(&lo), PyBuffer_Release(&hi), PyBuffer_Release(&xy), PyBuffer_Release(&ring);
    PyBuffer_Release(&part), PyBuffer_Release(&bot), PyBuffer_Release(&top);
    return result;
}

static PyObject *py_column_distances(PyObject *self, PyObject *args) {
    Py_buffer xy, ring;
    Grid g;
    double limit;
    if (!PyArg_ParseTuple(args, "(nn)(dd)ddy*y*", &g.nx, &g.ny, &g.ox, &g.oy, &g.r, &limit, &xy, &ring)) return NULL;
    PyObject *result = NULL;
    Py_ssize_t nrings = ring.len / 8 - 1;
    const int64_t *rs = ring.buf;
    if (g.nx <= 0 || g.ny <= 0 || !(g.r > 0) || !(limit >= 0) || nrings < 1 || rs[0] != 0 ||
        rs[nrings] * 16 > xy.len) {
        PyErr_SetString(PyExc_ValueError, "bad grid, limit or rings");
        goto done;
    }
    for (Py_ssize_t q = 0; q < nrings; q++)
        if (rs[q] > rs[q + 1]) {
            PyErr_SetString(PyExc_ValueError, "ring offsets must not decrease");
            goto done;
        }
    result = PyBytes_FromStringAndSize(NULL, g.nx * g.ny * (Py_ssize_t)sizeof(double));
    if (!result) goto done;
    double *out = (double *)PyBytes_AS_STRING(result);
    double *xs = malloc(((size_t)rs[nrings] + 1) * sizeof(double));
    double *win = malloc((size_t)(g.nx * g.ny) * sizeof(double));
    if (!xs || !win) {
        free(xs), free(win);
        Py_CLEAR(result);
        PyErr_NoMemory();
        goto done;
    }
    Polygon poly = {xy.buf, rs, 0, nrings};
    distances(&poly, &g, 0, g.nx - 1, 0, g.ny - 1, limit, win, xs);
    for (Py_ssize_t i = 0; i < g.nx; i++)
        for (Py_ssize_t j = 0; j < g.ny; j++) {
            double e2 = win[j * g.nx + i];
            out[i * g.ny + j] = e2 <= limit * limit ? sqrt(e2) : INFINITY;
        }
    free(xs), free(win);
done:
    PyBuffer_Release(&xy), PyBuffer_Release(&ring);
    return result;
}

static PyMethodDef methods[] = {
    {"rasterise", py_rasterise, METH_VARARGS, "Hull-merge building prisms, inflated by d, into column intervals."},
    {"column_distances", py_column_distances, METH_VARARGS, "Exact distance of each column's square to a polygon."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_raster", "Column-map rasteriser.", -1, methods};

PyMODINIT_FUNC PyInit__raster(void) { return PyModule_Create(&module); }
