/* A* on a 26-connected voxel grid, optimal on the grid.
 *
 * search(occupancy, shape, start, goal, heuristic, progress, progress_every)
 *   occupancy : C-contiguous uint8 buffer, index (ix*ny + iy)*nz + iz, nonzero = blocked
 *   heuristic : 0 = Euclidean (the paper's), 1 = octile (the exact obstacle-free 26-grid
 *               distance: admissible, consistent and never below Euclidean, so fewer expansions)
 *   progress  : None or a callable taking the number of expanded nodes, called every
 *               progress_every expansions; Ctrl-C is honoured at the same points.
 * Returns (cells, cost, expanded): cells a flat list [x0, y0, z0, x1, ...] from start to
 * goal (None when the goal is unreachable), cost in cell units.
 *
 * Why it is fast: a one-cell blocked border removes bounds checks from the inner loop,
 * neighbour offsets and step costs are precomputed, per-cell state is one byte plus a
 * parent direction byte and a double g, the open list is a bucketed heap (below) with
 * lazy deletion, and ties on f go to the larger g (the node nearer the goal), which keeps
 * the search from widening across plateaus of equal f.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define BLOCKED 1
#define CLOSED 2
#define SEEN 4 /* g and parent are set; an unseen cell's g is infinite (g is never cleared) */
#define NO_PARENT 255

typedef struct {
    double f;
    float h;
    uint32_t cell;
} Entry;

typedef struct {
    Entry *items;
    size_t size, capacity;
} Vec;

static int vec_push(Vec *v, Entry e) {
    if (v->size == v->capacity) {
        size_t cap = v->capacity ? v->capacity * 2 : 64;
        Entry *items = realloc(v->items, cap * sizeof(Entry));
        if (!items) return -1;
        v->items = items;
        v->capacity = cap;
    }
    v->items[v->size++] = e;
    return 0;
}

static inline int before(const Entry *a, const Entry *b) { return a->f < b->f || (a->f == b->f && a->h < b->h); }

/* Binary heap over a Vec, for the entries of the current bucket only. */
static void sift_up(Entry *items, size_t i) {
    Entry e = items[i];
    while (i > 0) {
        size_t parent = (i - 1) / 2;
        if (!before(&e, &items[parent])) break;
        items[i] = items[parent];
        i = parent;
    }
    items[i] = e;
}

static void sift_down(Entry *items, size_t n, size_t i) {
    Entry e = items[i];
    for (;;) {
        size_t child = 2 * i + 1;
        if (child >= n) break;
        if (child + 1 < n && before(&items[child + 1], &items[child])) child++;
        if (!before(&items[child], &e)) break;
        items[i] = items[child];
        i = child;
    }
    items[i] = e;
}

/* The open list. With a consistent heuristic the popped f never decreases, so entries are
 * kept in buckets of f (width BUCKET_WIDTH cells, counted from the start's f) and only
 * entries of the lowest non-empty bucket are ordered: that bucket is sorted once when it
 * becomes current (sequential, cache-friendly), and entries pushed into it meanwhile go to
 * a small heap beside it; a pop takes the smaller of the two heads. Order stays exact, ties
 * included, and entries beyond the final cost are only ever appended. */
#define BUCKET_WIDTH 0.002
typedef struct {
    Vec *buckets;
    size_t count, current;
    size_t next; /* entries of the current bucket's sorted run not yet popped start here */
    Vec late;    /* heap of entries pushed into the current bucket after it was sorted */
    double f0;
} Open;

/* Quicksort (median of three, insertion sort below 16) with the comparison inlined:
 * qsort's callback per comparison cost more than the search itself. */
static void sort_entries(Entry *a, size_t n) {
    while (n > 16) {
        size_t mid = n / 2, last = n - 1;
        if (before(&a[mid], &a[0])) { Entry t = a[mid]; a[mid] = a[0]; a[0] = t; }
        if (before(&a[last], &a[0])) { Entry t = a[last]; a[last] = a[0]; a[0] = t; }
        if (before(&a[last], &a[mid])) { Entry t = a[last]; a[last] = a[mid]; a[mid] = t; }
        Entry pivot = a[mid];
        size_t i = 0, j = last;
        for (;;) {
            while (before(&a[i], &pivot)) i++;
            while (before(&pivot, &a[j])) j--;
            if (i >= j) break;
            Entry t = a[i]; a[i] = a[j]; a[j] = t;
            i++, j--;
        }
        /* recurse into the smaller part, loop on the larger */
        if (j + 1 < n - j - 1) {
            sort_entries(a, j + 1);
            a += j + 1, n -= j + 1;
        } else {
            sort_entries(a + j + 1, n - j - 1);
            n = j + 1;
        }
    }
    for (size_t i = 1; i < n; i++) {
        Entry e = a[i];
        size_t j = i;
        while (j > 0 && before(&e, &a[j - 1])) { a[j] = a[j - 1]; j--; }
        a[j] = e;
    }
}

static int open_push(Open *o, Entry e) {
    double k = (e.f - o->f0) / BUCKET_WIDTH;
    size_t b = k <= (double)o->current ? o->current : (size_t)k;
    if (b == o->current && o->count) {
        if (vec_push(&o->late, e) < 0) return -1;
        sift_up(o->late.items, o->late.size - 1);
        return 0;
    }
    if (b >= o->count) {
        size_t count = o->count ? o->count : 1024;
        while (count <= b) count *= 2;
        Vec *buckets = realloc(o->buckets, count * sizeof(Vec));
        if (!buckets) return -1;
        memset(buckets + o->count, 0, (count - o->count) * sizeof(Vec));
        o->buckets = buckets;
        o->count = count;
    }
    return vec_push(&o->buckets[b], e);
}

/* Pops the smallest entry into *e; returns 0 when the open list is empty. */
static int open_pop(Open *o, Entry *e) {
    for (;;) {
        Vec *run = o->current < o->count ? &o->buckets[o->current] : NULL;
        int have_run = run && o->next < run->size;
        if (have_run || o->late.size) {
            if (have_run && (!o->late.size || !before(&o->late.items[0], &run->items[o->next]))) {
                *e = run->items[o->next++];
            } else {
                *e = o->late.items[0];
                o->late.items[0] = o->late.items[--o->late.size];
                if (o->late.size) sift_down(o->late.items, o->late.size, 0);
            }
            return 1;
        }
        if (!run) return 0;
        free(run->items);
        *run = (Vec){NULL, 0, 0};
        o->next = 0;
        if (++o->current < o->count) {
            run = &o->buckets[o->current];
            sort_entries(run->items, run->size);
        }
    }
}

static void open_free(Open *o) {
    for (size_t i = 0; i < o->count; i++) free(o->buckets[i].items);
    free(o->buckets);
    free(o->late.items);
}

static const double SQRT2 = 1.4142135623730951;
static const double SQRT3 = 1.7320508075688772;

static inline double heuristic(int kind, long dx, long dy, long dz) {
    double a = labs(dx), b = labs(dy), c = labs(dz);
    if (kind == 0) return sqrt(a * a + b * b + c * c);
    double t;
    if (a < b) { t = a; a = b; b = t; }
    if (b < c) { t = b; b = c; c = t; }
    if (a < b) { t = a; a = b; b = t; }
    return SQRT3 * c + SQRT2 * (b - c) + (a - b);
}

static PyObject *py_search(PyObject *self, PyObject *args) {
    Py_buffer occ;
    Py_ssize_t nx, ny, nz, sx, sy, sz, gx, gy, gz, progress_every;
    int kind;
    PyObject *progress;
    if (!PyArg_ParseTuple(args, "y*(nnn)(nnn)(nnn)iOn", &occ, &nx, &ny, &nz, &sx, &sy, &sz, &gx, &gy, &gz, &kind,
                          &progress, &progress_every))
        return NULL;

    PyObject *result = NULL;
    uint8_t *state = NULL, *parent = NULL;
    double *g = NULL;
    Open open = {NULL, 0, 0, 0, {NULL, 0, 0}, 0.0};

    if (nx <= 0 || ny <= 0 || nz <= 0 || occ.len != nx * ny * nz) {
        PyErr_SetString(PyExc_ValueError, "occupancy buffer does not match shape");
        goto done;
    }
    if (sx < 0 || sy < 0 || sz < 0 || sx >= nx || sy >= ny || sz >= nz || gx < 0 || gy < 0 || gz < 0 || gx >= nx ||
        gy >= ny || gz >= nz) {
        PyErr_SetString(PyExc_ValueError, "start or goal cell outside the grid");
        goto done;
    }
    if (kind != 0 && kind != 1) {
        PyErr_SetString(PyExc_ValueError, "heuristic must be 0 (euclidean) or 1 (octile)");
        goto done;
    }
    if (progress_every <= 0) progress_every = 1 << 18;

    /* Padded grid: cell (x, y, z) lives at ((x+1)*PY + (y+1))*PZ + (z+1). */
    const int64_t PY = ny + 2, PZ = nz + 2, PX = nx + 2;
    const int64_t total = PX * PY * PZ;
    if (total >= (int64_t)UINT32_MAX) {
        PyErr_SetString(PyExc_ValueError, "grid too large for A* (over 4 billion cells)");
        goto done;
    }
    state = malloc((size_t)total);
    parent = malloc((size_t)total);
    g = malloc((size_t)total * sizeof(double));
    if (!state || !parent || !g) {
        PyErr_NoMemory();
        goto done;
    }
    memset(state, BLOCKED, (size_t)total);
    const uint8_t *src = (const uint8_t *)occ.buf;
    for (Py_ssize_t x = 0; x < nx; x++)
        for (Py_ssize_t y = 0; y < ny; y++) {
            const uint8_t *row = src + (x * ny + y) * nz;
            uint8_t *dst = state + ((x + 1) * PY + (y + 1)) * PZ + 1;
            for (Py_ssize_t z = 0; z < nz; z++) dst[z] = row[z] ? BLOCKED : 0;
        }

    int64_t offset[26];
    double step[26];
    int dxs[26], dys[26], dzs[26];
    int n = 0;
    for (int dx = -1; dx <= 1; dx++)
        for (int dy = -1; dy <= 1; dy++)
            for (int dz = -1; dz <= 1; dz++) {
                int moved = (dx != 0) + (dy != 0) + (dz != 0);
                if (!moved) continue;
                dxs[n] = dx, dys[n] = dy, dzs[n] = dz;
                offset[n] = (dx * PY + dy) * PZ + dz;
                step[n] = moved == 1 ? 1.0 : moved == 2 ? SQRT2 : SQRT3;
                n++;
            }

    const int64_t start = ((sx + 1) * PY + (sy + 1)) * PZ + (sz + 1);
    const int64_t goal = ((gx + 1) * PY + (gy + 1)) * PZ + (gz + 1);
    long long expanded = 0;
    int found = 0;
    if (!(state[start] & BLOCKED) && !(state[goal] & BLOCKED)) {
        g[start] = 0.0;
        state[start] |= SEEN;
        parent[start] = NO_PARENT;
        double h0 = heuristic(kind, gx - sx, gy - sy, gz - sz);
        open.f0 = h0;
        if (open_push(&open, (Entry){h0, (float)h0, (uint32_t)start}) < 0) {
            PyErr_NoMemory();
            goto done;
        }
        Entry e;
        while (open_pop(&open, &e)) {
            int64_t cell = e.cell;
            if (state[cell] & CLOSED) continue;
            state[cell] |= CLOSED;
            if (cell == goal) {
                found = 1;
                break;
            }
            if (++expanded % progress_every == 0) {
                if (PyErr_CheckSignals() < 0) goto done;
                if (progress != Py_None) {
                    PyObject *r = PyObject_CallFunction(progress, "L", expanded);
                    if (!r) goto done;
                    Py_DECREF(r);
                }
            }
            const long cx = (long)(cell / (PY * PZ)) - 1, cy = (long)((cell / PZ) % PY) - 1, cz = (long)(cell % PZ) - 1;
            const double gc = g[cell];
            for (int k = 0; k < 26; k++) {
                int64_t nb = cell + offset[k];
                const uint8_t st = state[nb];
                if (st & (BLOCKED | CLOSED)) continue;
                double ng = gc + step[k];
                if (!(st & SEEN) || ng < g[nb]) {
                    state[nb] = st | SEEN;
                    g[nb] = ng;
                    parent[nb] = (uint8_t)k;
                    double h = heuristic(kind, gx - (cx + dxs[k]), gy - (cy + dys[k]), gz - (cz + dzs[k]));
                    if (open_push(&open, (Entry){ng + h, (float)h, (uint32_t)nb}) < 0) {
                        PyErr_NoMemory();
                        goto done;
                    }
                }
            }
        }
    }

    PyObject *cells = Py_None;
    Py_INCREF(Py_None);
    double cost = INFINITY;
    if (found) {
        Py_ssize_t length = 1;
        for (int64_t c = goal; parent[c] != NO_PARENT; c -= offset[parent[c]]) length++;
        Py_DECREF(cells);
        cells = PyList_New(3 * length);
        if (!cells) goto done;
        Py_ssize_t i = length - 1;
        for (int64_t c = goal;; c -= offset[parent[c]], i--) {
            long x = (long)(c / (PY * PZ)) - 1, y = (long)((c / PZ) % PY) - 1, z = (long)(c % PZ) - 1;
            PyList_SET_ITEM(cells, 3 * i, PyLong_FromLong(x));
            PyList_SET_ITEM(cells, 3 * i + 1, PyLong_FromLong(y));
            PyList_SET_ITEM(cells, 3 * i + 2, PyLong_FromLong(z));
            if (parent[c] == NO_PARENT) break;
        }
        cost = g[goal];
    }
    result = Py_BuildValue("NdL", cells, cost, expanded);

done:
    free(state);
    free(parent);
    free(g);
    open_free(&open);
    PyBuffer_Release(&occ);
    return result;
}

static PyMethodDef methods[] = {
    {"search", py_search, METH_VARARGS, "A* over a 26-connected voxel grid."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_astar", "Grid A* core.", -1, methods};

PyMODINIT_FUNC PyInit__astar(void) { return PyModule_Create(&module); }
